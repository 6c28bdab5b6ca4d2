"""Build OSQP's embedded solver of the renderer's box QP into the cache (the set-up runs this job).

Generates OSQP's C code for the box QP with n variables and compiles it into the cache
(``$NHH_PIN_CACHE_DIR``, else ``~/.cache/nhh_pin``; :mod:`nhh_pin.control.osqp_embedded`). Without a C
compiler, or when the build fails, it says why and exits 0: the library then uses OSQP's Python API.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from ..control.osqp_embedded import SolverBuildError, build_library
from ..errors import InputError
from ._common import make_parser, positive_int, run_main

PROG = "nhh-build-solver"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("--n", type=positive_int, nargs="+", default=[4],
                        help="numbers of variables (motors) to build the solver for")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    args = build_parser().parse_args(argv)
    for n in args.n:
        try:
            path = build_library(n)
        except (SolverBuildError, InputError) as exc:
            print(f"embedded OSQP solver (n={n}) not built: {exc}")
            continue
        print(f"embedded OSQP solver (n={n}): {path}")
    return 0


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
