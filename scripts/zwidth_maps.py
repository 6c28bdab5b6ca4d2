"""Thin wrapper of the ``nhh-zwidth-maps`` job (:mod:`nhh_pin.cli.zwidth_maps`); ``--help`` says what it does."""

from nhh_pin.cli.zwidth_maps import run

if __name__ == "__main__":
    run()
