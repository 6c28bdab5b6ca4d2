"""Thin wrapper of the ``nhh-teleoperate`` job (:mod:`nhh_pin.cli.teleoperate`); ``--help`` says what it does."""

from nhh_pin.cli.teleoperate import run

if __name__ == "__main__":
    run()
