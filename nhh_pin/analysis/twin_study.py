"""The realistic twin's effect on a design, over seeds and poses: released drift, holding torque, fixture force.

:func:`twin_study` runs :mod:`~nhh_pin.analysis.twin_effect`'s three measurements for one design over
``seeds`` twins and ``poses`` random poses (the same poses for every seed, their parallel-singularity
index at least :data:`MIN_INDEX`), with the exact twin as
the control experiment, in ``workers`` processes (one task per seed); :func:`plot_twin_study` draws
them. Runs that fail (a pose the loop faults at, a plant that leaves its workspace) are counted,
not hidden.
"""

from __future__ import annotations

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
from ..validation import as_positive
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
class _TaskResult:
    drift: Array  # (P,) [m]
    holding: Array  # (P, 4) [N m]: the twin's holding-torque error, or the exact twin's CAD holding torque
    reads: list[Array]  # per fixture condition, (F, 3, 3) [N]
    torques: list[Array]  # the same, the torque read [N m]
    failures: list[str]


def _task(args: tuple[Design, int | None, Array, int, float, TwinErrors | None]) -> _TaskResult:
    """One twin (``errors``, ``seed``; None: the exact twin) over every pose: drift, holding torque, fixture reads.

    The fixture's conditions: the exact twin; or the twin with its Coulomb friction zero, then in full. The
    drift is measured in the first condition. A worker's task.
    """
    design, seed, poses, n_fixture, duration, errors = args
    device = Device(design)
    P = poses.shape[0]
    conditions = [("exact twin", None)] if errors is None else [("Coulomb zero", errors.without_coulomb()),
                                                                 ("full", errors)]
    out = _TaskResult(np.full(P, np.nan), np.full((P, 4), np.nan),
                      [np.full((n_fixture, 3, 3), np.nan) for _ in conditions],
                      [np.full((n_fixture, 3, 3), np.nan) for _ in conditions], [])
    label = "exact twin" if errors is None else f"seed {seed}"
    for k, pose in enumerate(poses):
        try:
            q0 = device.ik(*pose)
            out.holding[k] = (device.gravity_motor_torques(q0) if errors is None else
                              holding_torque_error(device, SimulatedDevice(device, q0, errors=errors, seed=seed)))
            out.drift[k] = np.linalg.norm(released_drift(device, q0, conditions[0][1], seed, duration)[-1])
        except NhhError as exc:
            out.failures.append(f"{label}, pose {k}: {type(exc).__name__}: {exc}")
    for k in range(n_fixture):
        q0 = device.ik(*poses[k])
        for r, F in enumerate(REQUESTS):
            for c, (what, e) in enumerate(conditions):
                try:
                    res = fixture_force(device, q0, F, e, seed)
                    out.reads[c][k, r], out.torques[c][k, r] = res.read, res.torque_read
                except NhhError as exc:
                    out.failures.append(f"{label}, fixture pose {k}, request {r} ({what}): {type(exc).__name__}: {exc}")
    return out


def twin_study(design: Design, name: str, seeds: Sequence[int] = range(5), n_poses: int = 20, n_fixture: int = 3,
               duration: float = 0.5, errors: TwinErrors | None = None, pose_seed: int = 0, workers: int = 1,
               show_progress: bool = False) -> TwinStudy:
    """Measure the twin's effect on ``design`` (module docstring); ``errors`` default :class:`TwinErrors`."""
    if not (isinstance(n_poses, int) and n_poses >= 1 and isinstance(n_fixture, int) and 0 <= n_fixture <= n_poses):
        raise InputError(f"n_poses, n_fixture: expected 1 <= n_poses and 0 <= n_fixture <= n_poses, "
                         f"got {n_poses}, {n_fixture}")
    duration = as_positive(duration, "duration", "s")
    seeds = list(seeds)
    errors = errors or TwinErrors()
    poses = _poses(Device(design), n_poses, pose_seed)
    tasks = [(design, s, poses, n_fixture, duration, errors) for s in seeds]
    control = (design, None, poses, n_fixture, duration, None)
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            exact_future = pool.submit(_task, control)
            results = list(progress(pool.map(_task, tasks), show_progress, f"twin study, {name}", len(tasks)))
            exact = exact_future.result()
    else:
        exact = _task(control)
        results = [_task(t) for t in progress(tasks, show_progress, f"twin study, {name}")]
    return TwinStudy(name=name, seeds=seeds, poses=poses, drift_exact=exact.drift,
                     drift=np.array([r.drift for r in results]), holding_error=np.array([r.holding for r in results]),
                     holding_torque=exact.holding,
                     fixture_exact=np.broadcast_to(exact.reads[0], (len(seeds), n_fixture, 3, 3)).copy(),
                     fixture_viscous=np.array([r.reads[0] for r in results]),
                     fixture_friction=np.array([r.reads[1] for r in results]),
                     torque_viscous=np.array([r.torques[0] for r in results]), duration=duration,
                     failures=exact.failures + [f for r in results for f in r.failures])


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
