"""Thin wrapper of the ``nhh-make-gesture`` job (:mod:`nhh_pin.cli.make_gesture`); ``--help`` says what it does."""

from nhh_pin.cli.make_gesture import run

if __name__ == "__main__":
    run()
