"""Thin wrapper of the ``nhh-view`` job (:mod:`nhh_pin.cli.view`); ``--help`` says what it does."""

from nhh_pin.cli.view import run

if __name__ == "__main__":
    run()
