"""Thin wrapper of the ``nhh-simulate-haptics`` job (:mod:`nhh_pin.cli.simulate_haptics`); ``--help`` says what it does."""

from nhh_pin.cli.simulate_haptics import run

if __name__ == "__main__":
    run()
