"""Shared command-line plumbing: argument parsing with defaults shown, typed errors as one line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from ..errors import InputError, NhhError
from ..model import Design

__all__ = ["load_design", "make_parser", "positive_float", "positive_int", "run_main", "wrote"]

#: Exit status of a run stopped by an :class:`~nhh_pin.NhhError` (bad input, unreachable, ...).
EXIT_NHH_ERROR = 2


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Show defaults and keep the description's line breaks."""


def make_parser(doc: str | None, prog: str | None = None) -> argparse.ArgumentParser:
    """An argument parser whose ``--help`` shows the module docstring and every default."""
    return argparse.ArgumentParser(prog=prog, description=doc, formatter_class=_Formatter)


def positive_float(text: str) -> float:
    """An ``argparse`` type: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return x


def positive_int(text: str) -> int:
    """An ``argparse`` type: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {n}")
    return n


def load_design(path: Path | None) -> Design:
    """The design in the TOML file ``path``, or the paper's optimum when ``path`` is None."""
    return Design.load(path) if path is not None else Design.paper()


def wrote(paths: Sequence[Path]) -> str:
    """The final "wrote ..." line: only the files that exist.

    Raises
    ------
    InputError
        None of them exists (nothing was written).
    """
    existing = [str(p) for p in paths if Path(p).is_file()]
    if not existing:
        raise InputError(f"expected output files, none was written: {[str(p) for p in paths]}")
    return "wrote " + ", ".join(existing)


def run_main(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> NoReturn:
    """Run a job's ``main``: an :class:`~nhh_pin.NhhError` becomes one line on stderr and exit status 2."""
    try:
        code = main(argv)
    except NhhError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        raise SystemExit(EXIT_NHH_ERROR) from None
    raise SystemExit(code or 0)
