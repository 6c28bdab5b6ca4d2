"""Thin wrapper of the ``nhh-track-position`` job (:mod:`nhh_pin.cli.track_position`); ``--help`` says what it does."""

from nhh_pin.cli.track_position import run

if __name__ == "__main__":
    run()
