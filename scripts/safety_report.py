"""Thin wrapper of the ``nhh-safety-report`` job (:mod:`nhh_pin.cli.safety_report`); ``--help`` says what it does."""

from nhh_pin.cli.safety_report import run

if __name__ == "__main__":
    run()
