"""Thin wrapper of the ``nhh-wrench-rendering`` job (:mod:`nhh_pin.cli.wrench_rendering`); ``--help`` says what it does."""

from nhh_pin.cli.wrench_rendering import run

if __name__ == "__main__":
    run()
