"""Thin wrapper of the ``nhh-transparency`` job (:mod:`nhh_pin.cli.transparency`); ``--help`` says what it does."""

from nhh_pin.cli.transparency import run

if __name__ == "__main__":
    run()
