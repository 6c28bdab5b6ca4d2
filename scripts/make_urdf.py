"""Thin wrapper of the ``nhh-make-urdf`` job (:mod:`nhh_pin.cli.make_urdf`); ``--help`` says what it does."""

from nhh_pin.cli.make_urdf import run

if __name__ == "__main__":
    run()
