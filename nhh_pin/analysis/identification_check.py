"""The gravity identification on the realistic twin, end to end, and what it changes: CAD model versus identified.

Per design and twin seed (:func:`check_identification`):

1. **identify** (:func:`identify_on_twin`): a static plan (:func:`~nhh_pin.identification.static_plan`) run on the
   twin without, then with, a known payload on the handle (:class:`~nhh_pin.hardware.Payload`, default
   :data:`PAYLOAD_MASS` at the handle centre; the controller of that run knows it); the torque-constant factors and
   gravity base parameters by
   :func:`~nhh_pin.identification.fit_with_payload`; the consistent completion into an
   :class:`~nhh_pin.model.IdentifiedModel`;
2. **compare with the truth**: the twin's own gravity base parameters (``BaseParameters.of`` of the standard
   parameters of :meth:`TwinDraw.plant_model <nhh_pin.hardware.TwinDraw.plant_model>`, the drawn inertias), its
   torque-constant factors;
3. **evaluate** at ``n_eval`` random poses (parallel-singularity index >= 0.01), for the CAD model (nominal
   drives) and the identified one (its torque constants in the drives), with
   :mod:`~nhh_pin.analysis.twin_effect`: the released handle's drift over ``duration`` with the twin's Coulomb
   friction zero; the holding-torque error per motor (the full twin), in % of the motor's nominal torque; the force
   a 2 N request renders against a stiff fixture (read from the plant; the request along x, y, z in turn), on the
   twin with Coulomb friction zero (with it, stiction holds part of the push whatever the model).

:func:`identification_study` runs it over designs and seeds in worker processes; :func:`study_designs` gives the
paper design and the knee design (``docs/synthesis_knee.toml``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, NhhError
from ..hardware import MotorDrive, SimulatedDevice
from ..hardware.payload import Payload
from ..hardware.twin_errors import TwinErrors
from ..identification.gravity import GravityFit
from ..identification.payload import payload_device
from ..identification.pipeline import identify_static
from ..identification.static import StaticLog, run_on_twin, static_plan
from ..model import Design, Device, IdentifiedModel
from ..resources import knee_design_path
from .twin_effect import fixture_force, holding_torque_error, released_drift

__all__ = ["IdentificationCheck", "Identified", "check_identification", "identification_study", "identify_on_twin",
           "study_designs", "study_summary"]

Array = NDArray[np.float64]
#: The known payload's mass [kg] at the handle centre: 0.5 kg moved motors 1-3 by only 6-18 mN m RMS on the paper
#: design (the residual of a pose's two sides is ~1 mN m: the factors came out 2-8 % off); 2 kg moves them 4x.
PAYLOAD_MASS = 2.0
#: Smallest parallel-singularity index of the evaluation's poses.
EVAL_MIN_INDEX = 0.01


@dataclass(frozen=True, eq=False)
class Identified:
    """What :func:`identify_on_twin` found, with the twin's truth.

    Attributes
    ----------
    fit : GravityFit
        Base parameters, torque-constant factors, intervals.
    model : IdentifiedModel
        The consistent completion (factors included).
    logs : tuple of StaticLog
        Without and with the payload.
    beta_true : numpy.ndarray
        (rank,) the twin's gravity base parameters.
    factor_true : numpy.ndarray
        (4,) its torque-constant factors.
    """

    fit: GravityFit
    model: IdentifiedModel
    logs: tuple[StaticLog, StaticLog]
    beta_true: Array
    factor_true: Array


def identify_on_twin(device: Device, seed: int, n_poses: int = 14, payload: Payload | None = None,
                     errors: TwinErrors | None = None, plan_seed: int | None = None, prior: bool = True) -> Identified:
    """Identify the gravity and torque constants of the twin ``seed`` of ``device`` (module docstring, steps 1-2).

    :func:`~nhh_pin.identification.pipeline.identify_static`: with the CAD's prior unless ``prior`` is False.
    """
    payload = payload or Payload(PAYLOAD_MASS)
    plan = static_plan(device, n_poses, seed=seed + 1000 if plan_seed is None else plan_seed)
    log0, sim = run_on_twin(device, plan, seed, errors)
    log1, _ = run_on_twin(device, plan, seed, errors, payload, payload_device(device, payload))
    ident = identify_static(device, log0, log1, f"static poses ({n_poses}) with and without a {payload.mass} kg "
                            f"payload, twin seed {seed}", plan.configurations, prior=prior)
    fit, model, reg, base = ident.fit, ident.model, ident.regressor, ident.base
    assert sim.twin is not None
    beta_true = base.of(reg.parameters_of(sim.twin.plant_model(device)).vector())
    return Identified(fit, model, (log0, log1), beta_true, sim.twin.torque_constant_factor.copy())


@dataclass
class IdentificationCheck:
    """The figures of one design and twin seed (module docstring); lengths in m, torques in N m, forces in N.

    Attributes
    ----------
    design : str
        The design's label.
    seed : int
        The twin.
    beta_error : float
        ``|beta_hat - beta| / |beta|``.
    covered : numpy.ndarray
        (rank,) whether each true base parameter lies in its 95 % interval.
    factor_error : numpy.ndarray
        (4,) estimated / true torque-constant factor - 1.
    drift_cad, drift_identified : numpy.ndarray
        (P,) the released handle's displacement after ``duration`` (Coulomb friction zero).
    holding_cad, holding_identified : numpy.ndarray
        (P, 4) per motor, delivered minus needed holding torque.
    rating : numpy.ndarray
        (4,) the motors' nominal torques.
    fixture_cad, fixture_identified : numpy.ndarray
        (P,) ``|read - requested|`` of the 2 N request.
    experiment_time : float
        Simulated time of both identification runs [s].
    experiment_compute : float
        Their wall-clock time [s] (fit and completion included).
    evaluation_compute : float
        Wall-clock time of the evaluation [s].
    duration : float
        The drift's time [s].
    failures : list of str
        Evaluation runs that raised.
    """

    design: str
    seed: int
    beta_error: float
    covered: NDArray[np.bool_]
    factor_error: Array
    drift_cad: Array
    drift_identified: Array
    holding_cad: Array
    holding_identified: Array
    rating: Array
    fixture_cad: Array
    fixture_identified: Array
    experiment_time: float
    experiment_compute: float
    evaluation_compute: float
    duration: float
    failures: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        """The figures in mm, % of rating, % of the 2 N request (NaN where every run of a figure failed)."""
        def pct_rating(h: Array) -> list[float]:
            return [_nan(np.nanmax, np.abs(h[:, i])) * 100 / float(self.rating[i]) for i in range(4)]
        return {
            "design": self.design, "seed": self.seed, "beta_error_pct": round(100 * self.beta_error, 3),
            "coverage": float(np.mean(self.covered)),
            "factor_error_pct": (100 * self.factor_error).round(3).tolist(),
            "drift_cad_mm_max": (_nan(np.nanmax, self.drift_cad) * 1e3),
            "drift_identified_mm_max": (_nan(np.nanmax, self.drift_identified) * 1e3),
            "drift_identified_mm_median": (_nan(np.nanmedian, self.drift_identified) * 1e3),
            "holding_cad_pct_max": pct_rating(self.holding_cad),
            "holding_identified_pct_max": pct_rating(self.holding_identified),
            "fixture_cad_pct_max": (_nan(np.nanmax, self.fixture_cad) / 2.0 * 100),
            "fixture_identified_pct_max": (_nan(np.nanmax, self.fixture_identified) / 2.0 * 100),
            "fixture_identified_pct_mean": (_nan(np.nanmean, self.fixture_identified) / 2.0 * 100),
            "experiment_time_s": round(self.experiment_time, 3), "experiment_compute_s": round(self.experiment_compute, 1),
            "evaluation_compute_s": round(self.evaluation_compute, 1), "failures": len(self.failures),
        }


def _nan(reduce: Callable[[Array], object], a: Array) -> float:
    """``reduce(a)`` of the finite entries, NaN if there are none (no warning)."""
    a = np.asarray(a, dtype=float)
    return float(reduce(a[np.isfinite(a)])) if np.isfinite(a).any() else float("nan")  # type: ignore[arg-type]


def _eval_poses(device: Device, n: int, seed: int) -> list[Array]:
    rng = np.random.default_rng(seed)
    out: list[Array] = []
    while len(out) < n:
        try:
            q = device.ik(*device.random_pose(rng))
            if device.parallel_singularity_index(q) >= EVAL_MIN_INDEX:
                out.append(q)
        except NhhError:
            continue
    return out


def check_identification(design: Design, name: str, seed: int, n_poses: int = 14, n_eval: int = 20,
                         duration: float = 2.0, errors: TwinErrors | None = None, payload: Payload | None = None,
                         eval_seed: int = 7) -> IdentificationCheck:
    """Identify twin ``seed`` of ``design`` and evaluate the CAD and the identified model on it (module docstring)."""
    errors = errors or TwinErrors()
    device = Device(design)
    wall = time.perf_counter()
    ident = identify_on_twin(device, seed, n_poses, payload, errors)
    experiment_compute = time.perf_counter() - wall
    fit = ident.fit
    idev = Device(design, ident.model)
    nominal = MotorDrive()
    idrive = nominal.with_identified(ident.model)
    poses = _eval_poses(device, n_eval, eval_seed)
    P = len(poses)
    drift = {k: np.full(P, np.nan) for k in ("cad", "id")}
    hold = {k: np.full((P, 4), np.nan) for k in ("cad", "id")}
    fixture = {k: np.full(P, np.nan) for k in ("cad", "id")}
    failures: list[str] = []
    wall = time.perf_counter()
    free = errors.without_coulomb()
    for k, q0 in enumerate(poses):
        sim = SimulatedDevice(device, q0, errors=errors, seed=seed)
        F = 2.0 * np.eye(3)[k % 3]
        for key, model, drive in (("cad", None, None), ("id", idev, idrive)):
            ctrl = model or device
            try:
                hold[key][k] = holding_torque_error(ctrl, sim, drive)
                d = released_drift(device, q0, free, seed, duration, model=model, drive=drive)
                drift[key][k] = float(np.linalg.norm(d[-1]))
                fixture[key][k] = fixture_force(device, q0, F, free, seed, model=model, drive=drive).error
            except NhhError as exc:
                failures.append(f"{name}, seed {seed}, pose {k}, {key}: {type(exc).__name__}: {exc}")
    return IdentificationCheck(
        design=name, seed=seed, beta_error=fit.relative_error(ident.beta_true), covered=fit.covers(ident.beta_true),
        factor_error=fit.torque_constant_factor / ident.factor_true - 1.0, drift_cad=drift["cad"],
        drift_identified=drift["id"], holding_cad=hold["cad"], holding_identified=hold["id"],
        rating=device.transmission.nominal.copy(), fixture_cad=fixture["cad"], fixture_identified=fixture["id"],
        experiment_time=ident.logs[0].duration + ident.logs[1].duration, experiment_compute=experiment_compute,
        evaluation_compute=time.perf_counter() - wall, duration=duration, failures=failures)


def study_designs() -> dict[str, Design]:
    """The paper design and the knee design (``docs/synthesis_knee.toml``, when the repository is there)."""
    out = {"paper": Design.paper()}
    knee = knee_design_path()
    if knee.is_file():
        out["knee"] = Design.load(knee)
    return out


def _task(args: tuple[Design, str, int, int, int, float]) -> IdentificationCheck:
    design, name, seed, n_poses, n_eval, duration = args
    return check_identification(design, name, seed, n_poses, n_eval, duration)


def identification_study(designs: Mapping[str, Design] | None = None, seeds: Sequence[int] = range(5),
                         n_poses: int = 14, n_eval: int = 20, duration: float = 2.0, workers: int = 1,
                         on_result: Callable[[IdentificationCheck | str], None] | None = None,
                         ) -> tuple[list[IdentificationCheck], list[str]]:
    """:func:`check_identification` for every design (default :func:`study_designs`) and seed, in ``workers`` processes.

    Returns the checks (in completion order) and the tasks that raised (design, seed, the error): a twin whose
    simulation fails (e.g. the plant's friction step not converging) is counted, not hidden. ``on_result`` is called
    with each check, or failure message, as it arrives (to keep what a long study measured so far).
    """
    designs = dict(study_designs() if designs is None else designs)
    seeds = list(seeds)
    if not designs or not seeds:
        raise InputError("identification_study: expected at least one design and one seed")
    tasks = [(d, name, s, n_poses, n_eval, duration) for name, d in designs.items() for s in seeds]
    checks: list[IdentificationCheck] = []
    failed: list[str] = []

    def record(task: tuple[Design, str, int, int, int, float], get: Callable[[], IdentificationCheck]) -> None:
        try:
            item: IdentificationCheck | str = get()
        except NhhError as exc:
            item = f"{task[1]}, seed {task[2]}: {type(exc).__name__}: {exc}"
        (checks if isinstance(item, IdentificationCheck) else failed).append(item)  # type: ignore[arg-type]
        if on_result is not None:
            on_result(item)

    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            futures = {pool.submit(_task, t): t for t in tasks}
            for fut in as_completed(futures):
                record(futures[fut], fut.result)
    else:
        for t in tasks:
            record(t, lambda t=t: _task(t))  # type: ignore[misc]
    return checks, failed


def study_summary(checks: Sequence[IdentificationCheck]) -> dict[str, dict[str, object]]:
    """Per design, over its seeds: the worst and median figures, the coverage of every interval pooled.

    Keys per design: ``seeds``, ``beta_error_pct`` (per seed), ``coverage`` (the fraction of all base parameters of
    all seeds inside their interval), ``factor_error_pct_max`` (the largest ``|f_hat / f - 1|``), the drift, holding
    and fixture maxima as in :meth:`IdentificationCheck.summary`, the largest simulated and compute times.
    """
    out: dict[str, dict[str, object]] = {}
    for name in dict.fromkeys(c.design for c in checks):
        cs = [c for c in checks if c.design == name]
        sm = [c.summary() for c in cs]
        out[name] = {
            "seeds": [c.seed for c in cs],
            "beta_error_pct": [s["beta_error_pct"] for s in sm],
            "coverage": float(np.mean(np.concatenate([c.covered for c in cs]))),
            "factor_error_pct_max": float(max(np.abs(c.factor_error).max() for c in cs) * 100),
            "drift_cad_mm_max": _nan(np.nanmax, np.array([s["drift_cad_mm_max"] for s in sm], dtype=float)),
            "drift_identified_mm_max": _nan(np.nanmax, np.array([s["drift_identified_mm_max"] for s in sm], dtype=float)),
            "holding_cad_pct_max": np.nanmax(np.array([s["holding_cad_pct_max"] for s in sm], dtype=float), 0).tolist(),
            "holding_identified_pct_max": np.nanmax(np.array([s["holding_identified_pct_max"] for s in sm], dtype=float),
                                                    0).tolist(),
            "fixture_cad_pct_max": _nan(np.nanmax, np.array([s["fixture_cad_pct_max"] for s in sm], dtype=float)),
            "fixture_identified_pct_max": _nan(np.nanmax, np.array([s["fixture_identified_pct_max"] for s in sm],
                                                                   dtype=float)),
            "experiment_time_s_max": max(c.experiment_time for c in cs),
            "experiment_compute_s_max": max(c.experiment_compute for c in cs),
            "failures": sum(len(c.failures) for c in cs),
        }
    return out
