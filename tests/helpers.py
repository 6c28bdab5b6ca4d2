"""Helpers shared by the tests: sampling poses away from singularities, finite differences."""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

import nhh_pin

#: Scope of the fixtures built on the device: per test under mutation testing (mutmut sets
#: MUTANT_UNDER_TEST), so that it maps the construction code to every test using it.
DEVICE_SCOPE = "function" if os.environ.get("MUTANT_UNDER_TEST") else "session"
MODULE_SCOPE = "function" if os.environ.get("MUTANT_UNDER_TEST") else "module"


def still_environment() -> nhh_pin.Spring:
    """An environment that renders nothing (a spring of zero stiffness and damping)."""
    return nhh_pin.Spring(target_position=np.zeros(3), stiffness=0.0, damping=0.0)


def regular_poses(device: nhh_pin.Device, rng: np.random.Generator, n: int, min_index: float = 1e-3
                  ) -> list[tuple[float, float, float, float]]:
    """``n`` random task poses whose parallel-singularity index exceeds ``min_index``."""
    out: list[tuple[float, float, float, float]] = []
    while len(out) < n:
        pose = device.random_pose(rng)
        if device.parallel_singularity_index(device.ik(*pose), check_closure=False) > min_index:
            out.append(pose)
    return out


def regular_configurations(device: nhh_pin.Device, rng: np.random.Generator, n: int, min_index: float = 1e-3
                           ) -> list[np.ndarray]:
    """``n`` random assembled configurations away from parallel singularities."""
    return [device.ik(*p) for p in regular_poses(device, rng, n, min_index)]


def central_differences(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """Jacobian of ``f`` at ``x`` by central differences of step ``h`` (one column per entry of ``x``)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = h
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * h))
    return np.stack(cols, axis=-1)
