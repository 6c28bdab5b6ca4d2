"""Thin wrapper of the ``nhh-bench-dask`` job (:mod:`nhh_pin.cli.bench_dask`); ``--help`` says what it does."""

from nhh_pin.cli.bench_dask import run

if __name__ == "__main__":
    run()
