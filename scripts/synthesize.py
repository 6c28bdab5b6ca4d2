"""Thin wrapper of the ``nhh-synthesize`` job (:mod:`nhh_pin.cli.synthesize`); ``--help`` says what it does."""

from nhh_pin.cli.synthesize import run

if __name__ == "__main__":
    run()
