"""Print a hash-pinned pip requirement for one package of ``uv.lock`` (the bootstrap of ``setup.sh``).

``python tools/locked_requirement.py uv`` prints ``uv==<locked version> --hash=sha256:...`` with the
hash of every wheel the lock records for it, so that ``pip install --require-hashes`` installs exactly
the locked file. Standard library only: it runs before anything is installed.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path


def requirement(lock: dict, name: str) -> str:
    """The requirement line of package ``name`` in the parsed lock ``lock``."""
    packages = [p for p in lock.get("package", []) if p.get("name") == name]
    if len(packages) != 1:
        raise SystemExit(f"locked_requirement: expected one locked version of {name!r} in uv.lock, "
                         f"found {len(packages)}")
    pkg = packages[0]
    hashes = [w["hash"] for w in pkg.get("wheels", []) if "hash" in w]
    if not hashes:
        raise SystemExit(f"locked_requirement: uv.lock records no wheel hash for {name}")
    return f"{name}=={pkg['version']} " + " ".join(f"--hash={h}" for h in hashes)


def main(argv: list[str] | None = None) -> int:
    """Print the requirement of the package named on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", help="package name as uv.lock spells it (e.g. uv)")
    parser.add_argument("--lock", type=Path, default=Path(__file__).resolve().parent.parent / "uv.lock",
                        help="the lock file (default: the repository's uv.lock)")
    args = parser.parse_args(argv)
    with args.lock.open("rb") as f:
        print(requirement(tomllib.load(f), args.name))
    return 0


if __name__ == "__main__":
    sys.exit(main())
