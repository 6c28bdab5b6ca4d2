"""Thin wrapper of the ``nhh-gravity-comp`` job (:mod:`nhh_pin.cli.gravity_comp`); ``--help`` says what it does."""

from nhh_pin.cli.gravity_comp import run

if __name__ == "__main__":
    run()
