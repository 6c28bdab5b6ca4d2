"""Files shipped with nhh_pin (package data) and model files of ``example-robot-data``.

Package data is located through :mod:`importlib.resources`, so it works from a wheel as well as
from a source checkout: the paper design's URDF (also at ``robots/nhh.urdf`` in the repository)
and the synthetic surgical gesture.
"""

from __future__ import annotations

import importlib.metadata
from importlib.resources import as_file, files
from pathlib import Path

from .errors import NhhError

__all__ = ["example_robot_file", "gesture_path", "knee_design_path", "read_data", "urdf_path"]


def _data(name: str) -> Path:
    with as_file(files("nhh_pin") / "data" / name) as path:
        return Path(path)


def urdf_path() -> Path:
    """Path of the shipped URDF of the paper design (``nhh_pin/data/nhh.urdf``)."""
    return _data("nhh.urdf")


def gesture_path() -> Path:
    """Path of the shipped synthetic surgical gesture (``nhh_pin/data/gesture.csv``)."""
    return _data("gesture.csv")


def knee_design_path() -> Path:
    """Path of the synthesis knee design, the studies' second design (``docs/synthesis_knee.toml`` of the checkout).

    It is a file of the source repository, not package data: from a wheel the path does not exist, and the
    studies that compare the two designs then run the paper's only (or say the file is missing).
    """
    return Path(__file__).resolve().parents[1] / "docs" / "synthesis_knee.toml"


def read_data(name: str) -> str:
    """Text of the shipped data file ``name`` (UTF-8)."""
    return (files("nhh_pin") / "data" / name).read_text(encoding="utf-8")


def example_robot_file(relative: str) -> Path:
    """Absolute path of ``relative`` inside the ``robots`` folder of ``example-robot-data``.

    ``relative`` is e.g. ``"ur_description/urdf/ur5_robot.urdf"``. ``example-robot-data`` 6.x ships
    model files only (under the cmeel prefix's ``share/example-robot-data/robots``).

    Raises
    ------
    NhhError
        The package is not installed, or has no such file.
    """
    try:
        dist_files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise NhhError("example-robot-data is not installed (pip install example-robot-data)") from exc
    suffix = "share/example-robot-data/robots/" + relative.strip("/")
    for f in dist_files:
        if str(f).endswith(suffix):
            return Path(str(f.locate()))
    raise NhhError(f"example-robot-data has no file {relative!r}")
