"""Play a recorded session (MCAP) back through the haptic loop, check its torques bit for bit, plot it.

The loop is rebuilt from the recording's metadata (the design, the safety and tracking settings, the start
configuration, the encoders and drives when it was deployed), fed the recorded samples (through a ReplayDriver
when the counts were recorded) and the recorded environment's requests; its torques are compared with the
recorded ones cycle for cycle. The versions of the library and its dependencies that differ from the recording's
are reported. Exit status 1 when a cycle differs.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from ..analysis.session_figures import plot_session
from ..hardware.recording import read_session, replay_session
from ._common import make_parser, run_main, wrote

PROG = "nhh-replay"


def build_parser() -> argparse.ArgumentParser:
    """The job's command-line arguments."""
    parser = make_parser(__doc__, PROG)
    parser.add_argument("recording", type=Path, nargs="?", default=None,
                        help="an MCAP file written by SessionRecorder (required)")
    parser.add_argument("--figure", type=Path, default=None, help="write a figure of the session to this PNG")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the job with the command-line arguments ``argv`` (default ``sys.argv[1:]``)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.recording is None:
        parser.error("the recording to replay is required")
    session = read_session(args.recording)
    kinds = sorted({e["name"] for e in session.events})
    print(f"{args.recording}: {len(session.cycles)} cycles, {session.poses} poses, {len(session.events)} events "
          f"({', '.join(kinds) or 'none'}), recorded with nhh_pin {session.versions.get('nhh_pin', '?')}")
    result = replay_session(args.recording)
    print(f"replayed: {result.equal} of {result.cycles} cycles with the recorded torques bit for bit (largest "
          f"difference {result.max_difference:.3g} N m), {result.status_mismatches} statuses differ")
    if result.version_mismatches:
        print("versions that differ from the recording's: " + ", ".join(
            f"{k} {a} (recorded) != {b} (now)" for k, a, b in
            ((k, *v) for k, v in sorted(result.version_mismatches.items()))))
    else:
        print("versions: as recorded")
    if args.figure is not None:
        args.figure.parent.mkdir(parents=True, exist_ok=True)
        print(wrote([plot_session(session, args.figure, f"Recorded session {args.recording.name}")]))
    return 0 if result.reproduced else 1


def run() -> None:
    """Entry point: :func:`main` with typed errors as one line and exit status 2."""
    run_main(main)


if __name__ == "__main__":
    run()
