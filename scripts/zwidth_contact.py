"""Thin wrapper of the ``nhh-zwidth-contact`` job (:mod:`nhh_pin.cli.zwidth_contact`); ``--help`` says what it does."""

from nhh_pin.cli.zwidth_contact import run

if __name__ == "__main__":
    run()
