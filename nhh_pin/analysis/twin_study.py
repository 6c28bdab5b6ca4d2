"""The realistic twin's effect on a design, over seeds and poses: released drift, holding torque, fixture force.

:func:`twin_study` runs :mod:`~nhh_pin.analysis.twin_effect`'s three measurements for one design over
``seeds`` twins and ``poses`` random poses (the same poses for every seed, their parallel-singularity
index at least :data:`MIN_INDEX`), with the exact twin as
the control experiment, in ``workers`` processes (one task per seed); :func:`plot_twin_study` draws
them. Runs that fail (a pose the loop faults at, a plant that leaves its workspace) are counted,
not hidden.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._progress import progress
from ..errors import InputError, NhhError
from ..hardware import SimulatedDevice
from ..hardware.twin_errors import TwinErrors
from ..model import Design, Device
from .twin_effect import fixture_force, holding_torque_error, released_drift

__all__ = ["TwinStudy", "plot_twin_study", "twin_study"]

Array = NDArray[np.float64]
#: The fixture's requests: 2 N along each base axis.
REQUESTS = 2.0 * np.eye(3)


@dataclass
class TwinStudy:
    """The measurements of one design (every length in m, torque in N m, force in N).

    Attributes
    ----------
    name : str
        The design's label.
    seeds : list of int
        The twins.
    poses : numpy.ndarray
        (P, 4) task poses ``(psi, theta, phi, T)`` [rad, rad, rad, m].
    drift_exact : numpy.ndarray
        (P,) the exact twin's released-handle drift after ``duration``.
    drift : numpy.ndarray
        (S, P) the twin's (Coulomb friction zero), NaN where the run failed.
    holding_error : numpy.ndarray
        (S, P, 4) per motor, delivered minus needed holding torque.
    holding_torque : numpy.ndarray
        (P, 4) the CAD model's holding torque per motor (the scale of the error).
    fixture_exact, fixture_viscous, fixture_friction : numpy.ndarray
        (S, F, 3, 3) the force read on the fixture for each request (F poses, 3 requests) on the exact twin
        (the same for every seed), the twin with its Coulomb friction zero, and the full twin.
    torque_viscous : numpy.ndarray
        (S, F, 3, 3) the torque [N m] read on the fixture by the twin with its Coulomb friction zero (the
        requests have none).
    duration : float
        Released-handle time [s].
    failures : list of str
        The runs that raised, with their error.
    """

    name: str
    seeds: list[int]
    poses: Array
    drift_exact: Array
    drift: Array
    holding_error: Array
    holding_torque: Array
    fixture_exact: Array
    fixture_viscous: Array
    fixture_friction: Array
    torque_viscous: Array
    duration: float
    failures: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """The figures the README quotes, in mm, mN m and N."""
        mm = 1e3
        rms = np.sqrt(np.nanmean(self.holding_error**2, axis=(0, 1)))
        scale = np.sqrt(np.mean(self.holding_torque**2, axis=0))
        err_visc = np.linalg.norm(self.fixture_viscous - REQUESTS, axis=-1)
        err_exact = np.linalg.norm(self.fixture_exact - REQUESTS, axis=-1)
        along = np.einsum("sfrk,rk->sfr", self.fixture_friction, REQUESTS) / 2.0  # the read force along the request
        return {
            "design": self.name, "seeds": len(self.seeds), "poses": int(self.poses.shape[0]),
            "duration_s": self.duration,
            "drift_exact_mm_max": float(np.nanmax(self.drift_exact) * mm),
            "drift_mm_median": float(np.nanmedian(self.drift) * mm),
            "drift_mm_p90": float(np.nanpercentile(self.drift, 90) * mm),
            "drift_mm_max": float(np.nanmax(self.drift) * mm),
            "holding_error_rms_mNm": (rms * 1e3).tolist(),
            "holding_error_max_mNm": (np.nanmax(np.abs(self.holding_error), axis=(0, 1)) * 1e3).tolist(),
            "holding_error_relative_rms_pct": (100 * rms / scale).tolist(),
            "fixture_exact_error_N_max": float(np.nanmax(err_exact)),
            "fixture_viscous_error_N_mean": float(np.nanmean(err_visc)),
            "fixture_viscous_error_N_max": float(np.nanmax(err_visc)),
            "fixture_viscous_torque_mNm_max": float(np.nanmax(np.linalg.norm(self.torque_viscous, axis=-1)) * 1e3),
            "fixture_friction_along_N_mean": float(np.nanmean(along)),
            "fixture_friction_along_N_min": float(np.nanmin(along)),
            "fixture_friction_along_N_max": float(np.nanmax(along)),
            "failures": len(self.failures),
        }


#: Smallest parallel-singularity index of the study's poses (5x the loop's full-rendering threshold): near a
#: singular surface a fixture holding the handle's position only lets the platform flip its assembly mode.
MIN_INDEX = 0.01


def _poses(device: Device, n: int, seed: int) -> Array:
    """``n`` random task poses (``Device.random_pose``) whose singularity index is at least :data:`MIN_INDEX`."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float, float]] = []
    while len(out) < n:
        pose = device.random_pose(rng)
        try:
            if device.parallel_singularity_index(device.ik(*pose)) >= MIN_INDEX:
                out.append(pose)
        except NhhError:
            continue
    return np.array(out)


@dataclass
class _SeedResult:
    drift: Array
    holding: Array
    viscous: Array
    friction: Array
    torque: Array
    failures: list[str]


def _seed_task(args: tuple[Design, int, Array, int, float, TwinErrors]) -> _SeedResult:
    """One twin (seed) over every pose: drift, holding torque, fixture forces (a worker's task)."""
    design, seed, poses, n_fixture, duration, errors = args
    device = Device(design)
    P = poses.shape[0]
    out = _SeedResult(np.full(P, np.nan), np.full((P, 4), np.nan), np.full((n_fixture, 3, 3), np.nan),
                      np.full((n_fixture, 3, 3), np.nan), np.full((n_fixture, 3, 3), np.nan), [])
    for k, pose in enumerate(poses):
        try:
            q0 = device.ik(*pose)
            out.holding[k] = holding_torque_error(device, SimulatedDevice(device, q0, errors=errors, seed=seed))
            out.drift[k] = np.linalg.norm(released_drift(device, q0, errors.without_coulomb(), seed, duration)[-1])
        except NhhError as exc:
            out.failures.append(f"seed {seed}, pose {k}: {type(exc).__name__}: {exc}")
    for k in range(n_fixture):
        q0 = device.ik(*poses[k])
        for r, F in enumerate(REQUESTS):
            for read, e, what in ((out.viscous, errors.without_coulomb(), "Coulomb zero"), (out.friction, errors, "full")):
                try:
                    res = fixture_force(device, q0, F, e, seed)
                    read[k, r] = res.read
                    if read is out.viscous:
                        out.torque[k, r] = res.torque_read
                except NhhError as exc:
                    out.failures.append(f"seed {seed}, fixture pose {k}, request {r} ({what}): {type(exc).__name__}: {exc}")
    return out


def _exact_task(args: tuple[Design, Array, int, float]) -> tuple[Array, Array, Array]:
    """The exact twin (the control experiment): drift (P,), fixture reads (F, 3, 3), CAD holding torques (P, 4)."""
    design, poses, n_fixture, duration = args
    device = Device(design)
    drift = np.full(poses.shape[0], np.nan)
    fixture = np.full((n_fixture, 3, 3), np.nan)
    hold = np.array([device.gravity_motor_torques(device.ik(*p)) for p in poses])
    for k, pose in enumerate(poses):
        drift[k] = np.linalg.norm(released_drift(device, device.ik(*pose), None, None, duration)[-1])
    for k in range(n_fixture):
        for r, F in enumerate(REQUESTS):
            fixture[k, r] = fixture_force(device, device.ik(*poses[k]), F, None).read
    return drift, fixture, hold


def twin_study(design: Design, name: str, seeds: Sequence[int] = range(5), n_poses: int = 20, n_fixture: int = 3,
               duration: float = 0.5, errors: TwinErrors | None = None, pose_seed: int = 0, workers: int = 1,
               show_progress: bool = False) -> TwinStudy:
    """Measure the twin's effect on ``design`` (module docstring); ``errors`` default :class:`TwinErrors`."""
    if not (isinstance(n_poses, int) and n_poses >= 1 and isinstance(n_fixture, int) and 0 <= n_fixture <= n_poses):
        raise InputError(f"n_poses, n_fixture: expected 1 <= n_poses and 0 <= n_fixture <= n_poses, "
                         f"got {n_poses}, {n_fixture}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InputError(f"duration: expected a positive time [s], got {duration!r}")
    seeds = list(seeds)
    errors = errors or TwinErrors()
    poses = _poses(Device(design), n_poses, pose_seed)
    tasks = [(design, s, poses, n_fixture, duration, errors) for s in seeds]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            exact_future = pool.submit(_exact_task, (design, poses, n_fixture, duration))
            results = list(progress(pool.map(_seed_task, tasks), show_progress, f"twin study, {name}", len(tasks)))
            drift_exact, fixture_exact, holding_torque = exact_future.result()
    else:
        drift_exact, fixture_exact, holding_torque = _exact_task((design, poses, n_fixture, duration))
        results = [_seed_task(t) for t in progress(tasks, show_progress, f"twin study, {name}")]
    return TwinStudy(name=name, seeds=seeds, poses=poses, drift_exact=drift_exact,
                     drift=np.array([r.drift for r in results]), holding_error=np.array([r.holding for r in results]),
                     holding_torque=holding_torque,
                     fixture_exact=np.broadcast_to(fixture_exact, (len(seeds), n_fixture, 3, 3)).copy(),
                     fixture_viscous=np.array([r.viscous for r in results]),
                     fixture_friction=np.array([r.friction for r in results]),
                     torque_viscous=np.array([r.torque for r in results]), duration=duration,
                     failures=[f for r in results for f in r.failures])


def plot_twin_study(studies: Sequence[TwinStudy], path: Path) -> None:
    """Three panels per design row: drift per pose, holding-torque error per motor, force read on the fixture."""
    import matplotlib  # noqa: PLC0415 - plotting is optional at import time

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415

    fig, axes = plt.subplots(len(studies), 3, figsize=(15, 4.2 * len(studies)), squeeze=False)
    for row, st in zip(axes, studies, strict=True):
        ax = row[0]
        P = st.poses.shape[0]
        for s, d in zip(st.seeds, st.drift, strict=True):
            ax.plot(np.arange(P), d * 1e3, "o", ms=4, alpha=0.7, label=f"twin, seed {s}")
        ax.plot(np.arange(P), st.drift_exact * 1e3, "k_", ms=12, mew=2,
                label=f"exact twin (max {np.nanmax(st.drift_exact) * 1e3:.0e} mm)")
        ax.set_ylim(-1.0, 1.45 * max(float(np.nanmax(st.drift, initial=0.0)) * 1e3, 1e-3))  # room for the legend
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("pose (random, the same for every seed)")
        ax.set_ylabel(f"handle drift after {st.duration:g} s [mm]")
        ax.set_title(f"{st.name}: released handle, CAD gravity comp.\n(twin's Coulomb friction zero)", fontsize=10)
        ax.legend(fontsize=7, ncol=2)
        ax = row[1]
        err = st.holding_error.reshape(-1, 4) * 1e3
        ax.boxplot([e[np.isfinite(e)] for e in err.T], tick_labels=["motor 1", "motor 2", "motor 3", "motor 4 (T)"])
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("delivered - needed holding torque [mN m]")
        ax.set_title(f"{st.name}: holding-torque error of the CAD model\n({len(st.seeds)} seeds x {P} poses)", fontsize=10)
        ax = row[2]
        along_v = np.einsum("sfrk,rk->sfr", st.fixture_viscous, REQUESTS) / 2.0
        along_f = np.einsum("sfrk,rk->sfr", st.fixture_friction, REQUESTS) / 2.0
        along_e = np.einsum("sfrk,rk->sfr", st.fixture_exact, REQUESTS) / 2.0
        labels = ["x", "y", "z"]
        for r in range(3):
            for j, (vals, c) in enumerate(((along_e, "k"), (along_v, "tab:blue"), (along_f, "tab:red"))):
                v = vals[:, :, r].ravel()
                ax.plot(np.full(v.size, r + 0.25 * (j - 1)), v, "o", color=c, ms=4, alpha=0.6)
        for c, lab in (("k", "exact twin"), ("tab:blue", "twin, Coulomb zero"), ("tab:red", "twin, full friction")):
            ax.plot([], [], "o", color=c, label=lab)
        ax.axhline(2.0, color="gray", ls="--", lw=1, label="request 2 N")
        ax.set_xticks(range(3), [f"2 N along {a}" for a in labels])
        ax.set_ylabel("force read on the fixture, along the request [N]")
        ax.set_ylim(-0.2, 2.4)
        ax.set_title(f"{st.name}: handle in a stiff fixture (2e4 N/m)\n({len(st.seeds)} seeds x "
                     f"{st.fixture_viscous.shape[1]} poses)", fontsize=10)
        ax.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
