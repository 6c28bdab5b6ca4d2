"""Model files shipped by ``example-robot-data`` (6.x ships files only, under the cmeel prefix)."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from .errors import NhhError


def example_robot_file(relative: str) -> Path:
    """Absolute path of ``relative`` (e.g. ``"ur_description/urdf/ur5_robot.urdf"``) inside the
    ``robots`` folder of the installed ``example-robot-data`` distribution."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise NhhError("example-robot-data is not installed (pip install example-robot-data)") from exc
    suffix = "share/example-robot-data/robots/" + relative.strip("/")
    for f in files:
        if str(f).endswith(suffix):
            return Path(f.locate())
    raise NhhError(f"example-robot-data has no file {relative!r}")
