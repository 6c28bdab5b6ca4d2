"""Thin wrapper of the ``nhh-compare-spm`` job (:mod:`nhh_pin.cli.compare_spm`); ``--help`` says what it does."""

from nhh_pin.cli.compare_spm import run

if __name__ == "__main__":
    run()
