"""Thin wrapper of the ``nhh-zwidth-twin`` job (:mod:`nhh_pin.cli.zwidth_twin`); ``--help`` says what it does."""

from nhh_pin.cli.zwidth_twin import run

if __name__ == "__main__":
    run()
