"""Write the URDF tree of a design (default: the paper's optimum into robots/nhh.urdf)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from ..model import write_urdf
from ..resources import urdf_path
from ._common import load_design, make_parser, run_main

PROG = "nhh-make-urdf"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--design", type=Path, help="design TOML file (SI units); default: the paper's optimum")
    parser.add_argument("--out", type=Path, default=None,
                        help="output URDF path (default: the shipped nhh_pin/data/nhh.urdf, also robots/nhh.urdf)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    design = load_design(args.design)
    path = write_urdf(args.out or urdf_path(), design)
    print(f"wrote {path}")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
