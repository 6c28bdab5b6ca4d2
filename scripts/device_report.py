"""Thin wrapper of the ``nhh-device-report`` job (:mod:`nhh_pin.cli.device_report`); ``--help`` says what it does."""

from nhh_pin.cli.device_report import run

if __name__ == "__main__":
    run()
