"""Physical performance of a design over its task workspace, vectorised over poses.

Per pose (:func:`pose_metrics`), from the analytic model (:mod:`~nhh_pin.analysis.chain_kinematics`,
:mod:`~nhh_pin.analysis.mass_model`, :mod:`~nhh_pin.analysis.zonotope`):

* ``force`` [N]: guaranteed handle force (every force of that magnitude, lateral and axial, zero
  torsion, reachable with the motor budget left after gravity compensation), exact;
* ``torsion`` [N m]: torque about the shaft reachable in both senses, same budget;
* ``gravity_load`` [-]: largest gravity-compensation motor torque over the rating;
* ``apparent_mass`` [kg]: largest eigenvalue of the lateral 2 x 2 block of the handle's apparent
  inertia ``Jt^-T (S^T M S) Jt^-1`` (rotor inertia included);
* ``mu_p`` [-]: the 3-RRR dexterity ``1 / cond(J_P diag(1, 1, 1/Lc))`` (``Lc = L3`` unless given,
  as :mod:`nhh_pin.analysis.dexterity`), the parallel-singularity margin.

Poses that are not reachable or where the velocity map does not exist (a leg stretched or folded,
a parallel singularity) are flagged, never NaN: their force and torsion are 0, gravity load and
apparent mass ``inf`` and ``mu_p`` 0 (the worst values), so a design with one is infeasible.

Per design (:func:`evaluate`): the worst case of each over a set of poses, the footprint (base
circumradius), the moving mass and the reach violation. The task workspace is the design's own:
cone half-angle, full stroke, ``|phi| <= self_rotation_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..kinematics import leg_ik, parallel_jacobian, platform_from_rotation, rotation_tilt_torsion
from ..model import Design, Transmission
from .chain_kinematics import chain_kinematics
from .mass_model import MassModel, actuated_gravity, actuated_inertia, body_jacobians, mass_model
from .zonotope import capability

__all__ = ["CHUNK", "EXACT_BELOW", "METRIC_SENSE", "METRIC_UNITS", "DexterityScan", "Performance", "PoseMetrics", "Poses",
           "WorkspaceGrid", "dexterity_scan", "evaluate", "inverse_condition3", "pose_metrics", "random_poses",
           "summarize", "worst_index"]

Array = NDArray[np.float64]
#: Task poses ``(psi, theta, phi [rad], T [m])``, four flat arrays of one length.
Poses = tuple[Array, Array, Array, Array]

#: worst-case sense of each pose metric: +1 larger is better (worst = min), -1 smaller is better
METRIC_SENSE = {"force": 1, "torsion": 1, "gravity_load": -1, "apparent_mass": -1, "mu_p": 1}
#: units of the metrics (SI)
METRIC_UNITS = {"force": "N", "torsion": "N m", "gravity_load": "-", "apparent_mass": "kg", "mu_p": "-"}
CHUNK = 4096  # poses evaluated at once (bounds the memory of the body Jacobians)


@dataclass(frozen=True)
class WorkspaceGrid:
    """A regular grid over the task workspace.

    ``n_psi`` azimuths in [0, 2 pi), ``n_theta`` tilts in [0, cone half-angle], ``n_phi``
    self-rotations in [-max, max] and ``n_T`` translations over the stroke (both ends included for all but ``psi``); the axis
    ``theta = 0`` is taken once (not once per azimuth).
    """

    n_psi: int = 12
    n_theta: int = 4
    n_phi: int = 5
    n_T: int = 2

    def __post_init__(self) -> None:
        if self.n_psi < 1 or min(self.n_theta, self.n_phi, self.n_T) < 2:
            raise InputError(f"grid: expected n_psi >= 1 and n_theta, n_phi, n_T >= 2, got {self}")

    @property
    def size(self) -> int:
        """Number of distinct poses (at ``theta = 0`` the azimuth is void: one ``psi`` only)."""
        return (self.n_psi * (self.n_theta - 1) + 1) * self.n_phi * self.n_T

    def refined(self, factor: int) -> WorkspaceGrid:
        """The grid with every spacing divided by ``factor`` (nested: it contains this grid)."""
        if int(factor) != factor or factor < 1:
            raise InputError(f"factor: expected an integer >= 1, got {factor!r}")
        f = int(factor)
        return WorkspaceGrid(self.n_psi * f, (self.n_theta - 1) * f + 1, (self.n_phi - 1) * f + 1, (self.n_T - 1) * f + 1)

    def poses(self, design: Design) -> Poses:
        """Flattened ``(psi, theta, phi [rad], T [m])`` of the grid for ``design``'s workspace."""
        psi = np.linspace(0.0, 2 * math.pi, self.n_psi, endpoint=False)
        theta = np.linspace(0.0, design.cone_half_angle, self.n_theta)
        phi = np.linspace(-design.self_rotation_max, design.self_rotation_max, self.n_phi)
        T = np.linspace(*design.stroke_range, self.n_T)
        grids = [x.ravel() for x in np.meshgrid(psi, theta, phi, T, indexing="ij")]
        keep = (grids[1] > 0) | (grids[0] == 0)  # theta = 0: every psi is the same pose
        return grids[0][keep], grids[1][keep], grids[2][keep], grids[3][keep]

    def label(self) -> str:
        """``"n_psi x n_theta x n_phi x n_T"``."""
        return f"{self.n_psi} x {self.n_theta} x {self.n_phi} x {self.n_T}"

    def contains(self, other: WorkspaceGrid) -> bool:
        """Every node of ``other`` is a node of this grid (for any design's workspace)."""
        return (self.n_psi % other.n_psi == 0 and (self.n_theta - 1) % (other.n_theta - 1) == 0
                and (self.n_phi - 1) % (other.n_phi - 1) == 0 and (self.n_T - 1) % (other.n_T - 1) == 0)


def random_poses(design: Design, n: int, rng: np.random.Generator) -> Poses:
    """``n`` task poses drawn uniformly over the cone's solid angle, the self-rotation range and the stroke.

    The distribution of :meth:`nhh_pin.Device.random_pose`.
    """
    cos_t = rng.uniform(math.cos(design.cone_half_angle), 1.0, n)
    psi = rng.uniform(-math.pi, math.pi, n)
    phi = rng.uniform(-design.self_rotation_max, design.self_rotation_max, n)
    T = rng.uniform(*design.stroke_range, n)
    return psi, np.arccos(cos_t), phi, T


@dataclass(frozen=True)
class PoseMetrics:
    """Metrics at ``N`` poses (see the module docstring).

    The poses ``psi, theta, phi`` [rad], ``T`` [m]; masks ``reachable``, ``regular``; ``force``
    [N], ``torsion`` [N m], ``gravity_motor`` (N, 4) [N m], ``gravity_load`` [-],
    ``apparent_mass`` [kg], ``mu_p`` [-] and ``reach_violation`` [m] (how far the farthest leg is
    from closing, 0 when it closes).
    """

    psi: Array
    theta: Array
    phi: Array
    T: Array
    reachable: NDArray[np.bool_]
    regular: NDArray[np.bool_]
    force: Array
    torsion: Array
    gravity_motor: Array
    gravity_load: Array
    apparent_mass: Array
    mu_p: Array
    reach_violation: Array

    @staticmethod
    def concatenate(parts: list[PoseMetrics]) -> PoseMetrics:
        """One :class:`PoseMetrics` of all ``parts``' poses."""
        return PoseMetrics(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(PoseMetrics)})


#: below this value the closed form of :func:`inverse_condition3` is replaced by an SVD (its round-off, about
#: 1e-13 absolute, would matter relative to the value)
EXACT_BELOW = 1e-3


def inverse_condition3(J: Any) -> Array:
    """``sigma_min / sigma_max`` of each 3 x 3 matrix of ``J`` (N, 3, 3).

    The value of :func:`~nhh_pin.analysis.dexterity.inverse_condition`, computed faster.
    About 20 times faster than its SVD: the squared singular values are the eigenvalues of the
    symmetric ``J^T J``, in closed form (the trigonometric method for symmetric 3 x 3 matrices).
    Where the result is below :data:`EXACT_BELOW` the SVD is used, so every value agrees with
    :func:`~nhh_pin.analysis.dexterity.inverse_condition` to round-off. 0 for a matrix with
    non-finite entries (a stretched or folded leg) or a zero matrix.
    """
    J = np.asarray(J, dtype=float)
    finite = np.all(np.isfinite(J), axis=(-2, -1))
    J = np.where(finite[..., None, None], J, 0.0)
    A = np.einsum("nki,nkj->nij", J, J)
    a00, a11, a22, a01, a02, a12 = A[:, 0, 0], A[:, 1, 1], A[:, 2, 2], A[:, 0, 1], A[:, 0, 2], A[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0)
    det_b = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02)
    ps = np.where(p > 0, p, 1.0)
    angle = np.arccos(np.clip(det_b / (2.0 * ps ** 3), -1.0, 1.0)) / 3.0
    top = q + 2.0 * p * np.cos(angle)
    low = q + 2.0 * p * np.cos(angle + 2.0 * math.pi / 3.0)
    mu = np.sqrt(np.maximum(low, 0.0) / np.where(top > 0, top, 1.0))
    mu = np.where(finite & (top > 0), mu, 0.0)
    redo = finite & (top > 0) & (mu < EXACT_BELOW)
    if redo.any():
        sv = np.linalg.svd(J[redo], compute_uv=False)
        with np.errstate(invalid="ignore", divide="ignore"):
            mu[redo] = np.where(sv[:, 0] > 0, sv[:, -1] / sv[:, 0], 0.0)
    return mu


def _lateral_max_eig(L: Array) -> Array:
    a, b, c = L[:, 0, 0], 0.5 * (L[:, 0, 1] + L[:, 1, 0]), L[:, 1, 1]
    return 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + b * b)


def _chunk_metrics(design: Design, model: MassModel, psi: Array, theta: Array, phi: Array, T: Array, limits: Array,
                   char_length: float | None) -> PoseMetrics:
    kin = chain_kinematics(design, psi, theta, phi, T)
    ok = kin.regular
    jac = body_jacobians(model, kin)
    ratios = Transmission.from_design(design).ratios
    g_motor = np.where(ok[:, None], actuated_gravity(model, jac, design.gravity) / ratios, 0.0)
    eye = np.broadcast_to(np.eye(4), kin.Jt.shape)
    Jt = np.where(ok[:, None, None], kin.Jt, eye)
    cap = capability(Jt, ratios, limits, g_motor)
    Ma = actuated_inertia(model, jac)
    Jinv = np.linalg.inv(Jt)
    Lam = np.swapaxes(Jinv, -1, -2) @ Ma @ Jinv
    Lc = design.L3 if char_length is None else char_length
    mu = inverse_condition3(kin.JP * np.array([1.0, 1.0, 1.0 / Lc]))
    # how far each leg is from closing [m]: |C - A| outside [|L1 - L2|, L1 + L2]
    d = kin.leg_distance
    viol = np.maximum(d - (design.L1 + design.L2), abs(design.L1 - design.L2) - d).max(axis=-1)
    inf = np.inf
    return PoseMetrics(
        psi=psi, theta=theta, phi=phi, T=T, reachable=kin.reachable, regular=ok,
        force=np.where(ok, cap.force, 0.0), torsion=np.where(ok, cap.torsion, 0.0), gravity_motor=g_motor,
        gravity_load=np.where(ok, (np.abs(g_motor) / np.asarray(limits)).max(axis=-1), inf),
        apparent_mass=np.where(ok, _lateral_max_eig(Lam), inf), mu_p=np.where(ok, mu, 0.0),
        reach_violation=np.maximum(viol, 0.0))


def _check_poses(psi: Any, theta: Any, phi: Any, T: Any) -> Poses:
    try:
        arrs = [np.ravel(np.asarray(x, dtype=float)) for x in np.broadcast_arrays(psi, theta, phi, T)]
    except (TypeError, ValueError) as exc:
        raise InputError(f"poses: expected numbers psi, theta, phi [rad] and T [m] of one shape: {exc}") from None
    for name, a in zip(("psi", "theta", "phi", "T"), arrs):
        if not np.isfinite(a).all():
            raise InputError(f"{name}: expected finite values (poses psi, theta, phi [rad] and T [m])")
    th = arrs[1]
    if np.any((th < 0) | (th >= math.pi / 2)):
        raise InputError(f"theta: expected tilts in [0, 90 deg) [rad], got range [{th.min():.6g}, {th.max():.6g}]")
    return arrs[0], arrs[1], arrs[2], arrs[3]


def pose_metrics(design: Design, psi: Any, theta: Any, phi: Any, T: Any, limits: ArrayLike | None = None,
                 char_length: float | None = None, model: MassModel | None = None) -> PoseMetrics:
    """:class:`PoseMetrics` of ``design`` at the task poses ``(psi, theta, phi)`` [rad], ``T`` [m].

    ``design`` is a :class:`~nhh_pin.Design` or a :class:`~nhh_pin.analysis.candidate.Candidate`;
    the poses are broadcast and flattened. ``limits`` (4,) [N m] defaults to the motors' nominal
    torque; ``char_length`` [m] of ``mu_p`` defaults to ``L3``; ``model`` reuses a
    :func:`~nhh_pin.analysis.mass_model.mass_model`.

    Raises
    ------
    InputError
        Non-finite poses, tilts outside [0, 90 deg), or limits that are not 4 positive torques.
    """
    psi, theta, phi, T = _check_poses(psi, theta, phi, T)
    lim = (np.full(4, design.motor_nominal_torque) if limits is None else np.asarray(limits, dtype=float))
    if lim.shape != (4,) or not np.all(np.isfinite(lim) & (lim > 0)):
        raise InputError(f"limits: expected 4 positive motor torques [N m], got {limits!r}")
    model = model or mass_model(design)
    parts = [_chunk_metrics(design, model, psi[i:i + CHUNK], theta[i:i + CHUNK], phi[i:i + CHUNK], T[i:i + CHUNK],
                            lim, char_length) for i in range(0, psi.size, CHUNK)]
    return parts[0] if len(parts) == 1 else PoseMetrics.concatenate(parts)


@dataclass(frozen=True)
class Performance:
    """Worst cases of a design over a set of poses.

    ``force`` [N] (min), ``torsion`` [N m] (min), ``gravity_load`` [-] (max), ``apparent_mass``
    [kg] (max), ``mu_p`` [-] (min), over all poses (unreachable and singular ones count with the
    worst values); ``footprint`` [m] the base circumradius; ``moving_mass`` [kg];
    ``n_poses``, ``n_unreachable``, ``n_singular`` (reachable, no velocity map);
    ``reach_violation`` [m] (0 when every pose is reachable); ``worst_pose`` maps each metric to
    the pose ``(psi, theta, phi [rad], T [m])`` of its worst case.
    """

    force: float
    torsion: float
    gravity_load: float
    apparent_mass: float
    mu_p: float
    footprint: float
    moving_mass: float
    n_poses: int
    n_unreachable: int
    n_singular: int
    reach_violation: float
    worst_pose: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)

    @property
    def reachable(self) -> bool:
        """Every pose reachable and regular."""
        return self.n_unreachable == 0 and self.n_singular == 0

    def as_dict(self) -> dict[str, Any]:
        """The fields as plain floats / ints (poses as lists)."""
        out = {k: getattr(self, k) for k in ("force", "torsion", "gravity_load", "apparent_mass", "mu_p", "footprint",
                                            "moving_mass", "n_poses", "n_unreachable", "n_singular",
                                            "reach_violation")}
        out["worst_pose"] = {k: [float(x) for x in v] for k, v in self.worst_pose.items()}
        return out


def worst_index(metrics: PoseMetrics, name: str) -> int:
    """Index of the pose with the worst value of metric ``name`` (a key of :data:`METRIC_SENSE`)."""
    if name not in METRIC_SENSE:
        raise InputError(f"metric: expected one of {sorted(METRIC_SENSE)}, got {name!r}")
    v = getattr(metrics, name)
    return int(np.argmin(v) if METRIC_SENSE[name] > 0 else np.argmax(v))


def summarize(design: Design, metrics: PoseMetrics, model: MassModel | None = None) -> Performance:
    """:class:`Performance` of ``design`` from its :class:`PoseMetrics`."""
    model = model or mass_model(design)
    worst: dict[str, float] = {}
    where: dict[str, tuple[float, float, float, float]] = {}
    for name in METRIC_SENSE:
        k = worst_index(metrics, name)
        worst[name] = float(getattr(metrics, name)[k])
        where[name] = (float(metrics.psi[k]), float(metrics.theta[k]), float(metrics.phi[k]), float(metrics.T[k]))
    return Performance(**worst, footprint=float(design.base_radius), moving_mass=model.moving_mass,
                       n_poses=int(metrics.psi.size), n_unreachable=int((~metrics.reachable).sum()),
                       n_singular=int((metrics.reachable & ~metrics.regular).sum()),
                       reach_violation=float(metrics.reach_violation.max()), worst_pose=where)


@dataclass(frozen=True)
class DexterityScan:
    """The 3-RRR alone over poses ``(psi, theta, phi)`` (it does not depend on ``T``).

    Smallest ``mu_p`` [-] and its pose, largest reach violation [m], number of poses and of
    unreachable ones.
    """

    mu_p: float
    worst_pose: tuple[float, float, float, float]
    reach_violation: float
    n_poses: int
    n_unreachable: int


def dexterity_scan(design: Design, grid: WorkspaceGrid, char_length: float | None = None) -> DexterityScan:
    """:class:`DexterityScan` on the ``(psi, theta, phi)`` nodes of ``grid`` (its ``T`` axis is ignored).

    About 0.7 us a pose against 15 us for :func:`pose_metrics`, so the singularity margin can
    be sampled much more densely than the dynamic metrics.
    """
    psi, theta, phi, T = replace(grid, n_T=2).poses(design)
    one = T == T.min()
    psi, theta, phi = psi[one], theta[one], phi[one]
    geometry = design.geometry
    R = rotation_tilt_torsion(psi, theta, phi)
    P, phi_p, _ = platform_from_rotation(geometry.H, R)
    legs = leg_ik(geometry, P, phi_p)
    reachable = np.all(legs.reachable, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        JP = parallel_jacobian(geometry, P, phi_p, legs)
    Lc = design.L3 if char_length is None else char_length
    mu = np.where(reachable, inverse_condition3(np.where(reachable[:, None, None], JP, 0.0)
                                                * np.array([1.0, 1.0, 1.0 / Lc])), 0.0)
    d = legs.distance
    viol = np.maximum(d - (design.L1 + design.L2), abs(design.L1 - design.L2) - d).max(axis=-1)
    k = int(np.argmin(mu))
    return DexterityScan(mu_p=float(mu[k]), worst_pose=(float(psi[k]), float(theta[k]), float(phi[k]), float(T.min())),
                         reach_violation=float(max(viol.max(), 0.0)), n_poses=int(psi.size),
                         n_unreachable=int((~reachable).sum()))


def evaluate(design: Design, poses: Poses | None = None, grid: WorkspaceGrid | None = None,
             mu_grid: WorkspaceGrid | None = None, limits: ArrayLike | None = None,
             char_length: float | None = None, scan: DexterityScan | None = None) -> Performance:
    """Worst-case :class:`Performance` of ``design`` over ``poses`` or, by default, over ``grid``.

    ``poses`` is a tuple ``(psi, theta, phi, T)``; ``grid`` defaults to :class:`WorkspaceGrid`.
    With ``mu_grid`` the singularity margin and reachability are also scanned on that (denser)
    grid (:func:`dexterity_scan`) and the worst of both is reported; ``scan`` is that scan when
    the caller already has it (it must be ``dexterity_scan(design, mu_grid, char_length)``).
    """
    model = mass_model(design)
    if poses is None:
        poses = (grid or WorkspaceGrid()).poses(design)
    perf = summarize(design, pose_metrics(design, *poses, limits=limits, char_length=char_length, model=model), model)
    if mu_grid is None:
        return perf
    if scan is None:
        scan = dexterity_scan(design, mu_grid, char_length)
    where = dict(perf.worst_pose)
    if scan.mu_p < perf.mu_p:
        where["mu_p"] = scan.worst_pose
    return replace(perf, mu_p=min(perf.mu_p, scan.mu_p), reach_violation=max(perf.reach_violation, scan.reach_violation),
                   n_unreachable=perf.n_unreachable + scan.n_unreachable, n_poses=perf.n_poses + scan.n_poses,
                   worst_pose=where)
