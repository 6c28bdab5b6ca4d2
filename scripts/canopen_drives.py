"""Thin wrapper of the ``nhh-canopen-drives`` job (:mod:`nhh_pin.cli.canopen_drives`); ``--help`` says what it does."""

from nhh_pin.cli.canopen_drives import run

if __name__ == "__main__":
    run()
