"""Thin wrapper of the ``nhh-pose-sensing`` job (:mod:`nhh_pin.cli.pose_sensing`); ``--help`` says what it does."""

from nhh_pin.cli.pose_sensing import run

if __name__ == "__main__":
    run()
