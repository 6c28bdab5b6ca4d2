"""Thin wrapper of the ``nhh-bench-loop`` job (:mod:`nhh_pin.cli.bench_loop`); ``--help`` says what it does."""

from nhh_pin.cli.bench_loop import run

if __name__ == "__main__":
    run()
