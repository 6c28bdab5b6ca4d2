"""Thin wrapper of the ``nhh-twin-report`` job (:mod:`nhh_pin.cli.twin_report`); ``--help`` says what it does."""

from nhh_pin.cli.twin_report import run

if __name__ == "__main__":
    run()
