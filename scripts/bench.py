"""Thin wrapper of the ``nhh-bench`` job (:mod:`nhh_pin.cli.bench`); ``--help`` says what it does."""

from nhh_pin.cli.bench import run

if __name__ == "__main__":
    run()
