"""Shared command-line plumbing: argument parsing with defaults shown, typed errors as one line."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import numpy as np
from tqdm import tqdm

from ..errors import InputError, NhhError
from ..model import Design, Device
from ..resources import knee_design_path

__all__ = ["add_design_pair_arguments", "design_pair", "finite_float", "float_in", "int_at_least", "load_design",
           "make_parser", "nonnegative_float",
           "nonnegative_int", "positive_float", "positive_int", "run_main", "wrote"]

#: Exit status of a run stopped by an :class:`~nhh_pin.NhhError` (bad input, unreachable, ...).
EXIT_NHH_ERROR = 2


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Show defaults (except None and off switches, whose help says what happens) and keep the description's line breaks."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def make_parser(doc: str | None, prog: str | None = None) -> argparse.ArgumentParser:
    """An argument parser whose ``--help`` shows the module docstring and every default."""
    return argparse.ArgumentParser(prog=prog, description=doc, formatter_class=_Formatter)


def positive_float(text: str) -> float:
    """An ``argparse`` type: a finite number > 0."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (x > 0 and math.isfinite(x)):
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


def _number(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text}")
    return x


def finite_float(text: str) -> float:
    """An ``argparse`` type: a finite number (no NaN, no infinity)."""
    return _number(text)


def nonnegative_float(text: str) -> float:
    """An ``argparse`` type: a finite number >= 0."""
    x = _number(text)
    if x < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text}")
    return x


def float_in(lo: float, hi: float) -> Callable[[str], float]:
    """An ``argparse`` type: a finite number in ``[lo, hi]``."""

    def parse(text: str) -> float:
        x = _number(text)
        if not lo <= x <= hi:
            raise argparse.ArgumentTypeError(f"expected a number in [{lo:g}, {hi:g}], got {text}")
        return x

    parse.__name__ = f"number in [{lo:g}, {hi:g}]"
    return parse


def int_at_least(n: int) -> Callable[[str], int]:
    """An ``argparse`` type: an integer >= ``n``."""

    def parse(text: str) -> int:
        try:
            k = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if k < n:
            raise argparse.ArgumentTypeError(f"expected an integer >= {n}, got {k}")
        return k

    parse.__name__ = f"integer >= {n}"
    return parse


def nonnegative_int(text: str) -> int:
    """An ``argparse`` type: an integer >= 0."""
    return int_at_least(0)(text)


def load_design(path: Path | None) -> Design:
    """The design in the TOML file ``path``, or the paper's optimum when ``path`` is None."""
    return Design.load(path) if path is not None else Design.paper()


def add_design_pair_arguments(parser: argparse.ArgumentParser) -> None:
    """The studies' ``--knee PATH`` (the second design, default ``docs/synthesis_knee.toml``) and ``--no-knee``."""
    parser.add_argument("--knee", type=Path, default=knee_design_path(), help="the second design's TOML file")
    parser.add_argument("--no-knee", action="store_true", help="the paper's design only")


def design_pair(args: argparse.Namespace, paper: str = "paper", knee: str = "knee") -> list[tuple[str, Design]]:
    """The designs a study runs, as (label, design): the paper's, then the ``--knee`` file's unless ``--no-knee``."""
    designs = [(paper, Design.paper())]
    if not args.no_knee:
        designs.append((knee, load_design(args.knee)))
    return designs


def random_poses(device: Device, n: int, seed: int) -> list[np.ndarray]:
    """``n`` configurations of ``device`` at task poses drawn from ``seed`` (the Z-width maps' generalisation test's).

    :meth:`Device.random_pose <nhh_pin.Device.random_pose>`, then the inverse kinematics.
    """
    rng = np.random.default_rng(seed)
    return [device.ik(*device.random_pose(rng)) for _ in range(n)]


_T = TypeVar("_T")


def in_parallel(fn: Callable[[Any], _T], jobs: Sequence[Any], workers: int, desc: str, unit: str) -> list[_T]:
    """``fn`` of each job in ``workers`` processes, in order, with a progress bar (``desc``, per ``unit``)."""
    with ProcessPoolExecutor(workers) as pool:
        return list(tqdm(pool.map(fn, jobs), total=len(jobs), desc=desc, unit=unit))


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
