"""Thin wrapper of the ``nhh-replay`` job (:mod:`nhh_pin.cli.replay`); ``--help`` says what it does."""

from nhh_pin.cli.replay import run

if __name__ == "__main__":
    run()
