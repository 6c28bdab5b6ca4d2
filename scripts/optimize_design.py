"""Thin wrapper of the ``nhh-optimize-design`` job (:mod:`nhh_pin.cli.optimize_design`); ``--help`` says what it does."""

from nhh_pin.cli.optimize_design import run

if __name__ == "__main__":
    run()
