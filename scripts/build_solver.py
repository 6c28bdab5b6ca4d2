"""Thin wrapper of the ``nhh-build-solver`` job (:mod:`nhh_pin.cli.build_solver`); ``--help`` says what it does."""

from nhh_pin.cli.build_solver import run

if __name__ == "__main__":
    run()
