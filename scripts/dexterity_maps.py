"""Thin wrapper of the ``nhh-dexterity-maps`` job (:mod:`nhh_pin.cli.dexterity_maps`); ``--help`` says what it does."""

from nhh_pin.cli.dexterity_maps import run

if __name__ == "__main__":
    run()
