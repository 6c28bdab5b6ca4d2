"""The command-line jobs of nhh_pin, one module per job (entry points ``nhh-<job>``).

Each module has ``build_parser()``, ``main(argv) -> int`` and ``run()`` (the entry point: an
:class:`~nhh_pin.NhhError` prints one line naming the problem and exits with status 2; other
errors keep their traceback). ``scripts/<job>.py`` in the repository are thin wrappers.
"""
