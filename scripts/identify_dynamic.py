"""Thin wrapper of the ``nhh-identify-dynamic`` job (:mod:`nhh_pin.cli.identify_dynamic`); ``--help`` says what it does."""

from nhh_pin.cli.identify_dynamic import run

if __name__ == "__main__":
    run()
