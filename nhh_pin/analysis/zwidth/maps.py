"""Z-width maps over the task workspace: what wall the nHH renders passively, pose by pose.

:func:`zwidth_map` reduces the device to its four rendered directions (:func:`~nhh_pin.analysis.zwidth.reduction.
reduce_pose`) at every pose of a grid over the task workspace (tilt azimuth ``psi``, tilt ``theta``, torsion
``phi``, insertion ``T``), in parallel on a Dask client. The result, :class:`ZWidthMap`, keeps what depends on the
design only (the apparent masses, the tree rates of each direction, the encoder steps); a friction per tree joint
(a twin's draw, an identification) turns it into the limits:

* :meth:`ZWidthMap.passivity_caps`: the largest stiffness of a sampled wall, per direction and pose, at which the
  device's viscous friction absorbs what the hold and the delay generate: Colgate & Schenkel's condition with the
  delay (:func:`~nhh_pin.analysis.zwidth.theory.sampled_passivity_limit`; ``2 b / (T (2 d + 1))`` at ``B = 0``),
  with ``b`` the least friction a motion with a unit rate along the direction meets, the hand free to move the
  others (:meth:`ZWidthMap.least_viscous`). Below it the wall and the device are passive for every motion, so any
  passive hand is stable on them; the Coulomb friction is not counted (it absorbs little of a large motion);
* :meth:`ZWidthMap.translation_caps`: the same for a wall whose normal may point anywhere (the least over every
  translational direction);
* :meth:`ZWidthMap.stability_limits`: the exact z-domain stability limit of the linear contact with a hand
  (:func:`~nhh_pin.analysis.zwidth.theory.z_domain_stiffness_limit`), per grip, on the 1-DoF reduction (the other
  directions held still: :meth:`ZWidthMap.viscous`): what settles when held.

The maps are the device's own: the passivity cap is proportional to the friction the direction feels, which
differs from one prototype (one twin seed) to the next by up to 1.5x on the defaults, so they are made with the
friction of the device they run on. They are also too rough to interpolate (near the legs' folds the passive
joints move fast and the friction swings by factors of 10 over a few degrees): the safety layer's
:class:`~nhh_pin.control.stiffness.StiffnessCap` evaluates the same formulas at the handle's pose.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...control.stiffness import VELOCITY_CUTOFF, handle_damping
from ...errors import InputError, NhhError
from ...model import Device, load
from ...model.design import Design
from ...validation import as_positive
from .one_dof import Grip, OneDofDevice, SampledWall
from .reduction import DIRECTIONS, friction_arrays, reduce_pose
from .theory import sampled_passivity_limit, z_domain_stiffness_limit

__all__ = ["MapGrid", "ZWidthMap", "zwidth_map"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MapGrid:
    """A grid over the task workspace: the axes [rad, rad, rad, m].

    ``psi`` is periodic (``n_psi`` values over a turn, from 0); ``theta`` from 0 to the cone's half-angle, ``phi``
    over the self-rotation range and ``T`` over the stroke, their ends included.
    """

    psi: Array
    theta: Array
    phi: Array
    T: Array

    @classmethod
    def over(cls, device: Device, n_psi: int = 24, n_theta: int = 6, n_phi: int = 3, n_T: int = 3) -> MapGrid:
        """The grid over ``device``'s task workspace (at least 1 psi, 2 theta, 1 phi and 1 T: one is the middle)."""
        for name, n, least in (("n_psi", n_psi, 1), ("n_theta", n_theta, 2), ("n_phi", n_phi, 1), ("n_T", n_T, 1)):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < least:
                raise InputError(f"{name}: expected an integer >= {least}, got {n!r}")
        w = device.design.workspace

        def span(lo: float, hi: float, n: int) -> Array:
            return np.array([0.5 * (lo + hi)]) if n == 1 else np.linspace(lo, hi, n)

        return cls(np.linspace(0.0, 2 * math.pi, n_psi, endpoint=False), span(0.0, w.cone_half_angle, n_theta),
                   span(-w.self_rotation_max, w.self_rotation_max, n_phi), span(*w.stroke_range, n_T))

    @property
    def shape(self) -> tuple[int, int, int, int]:
        """``(n_phi, n_T, n_theta, n_psi)``: the order of the maps' pose axes."""
        return (self.phi.size, self.T.size, self.theta.size, self.psi.size)

    def poses(self) -> Array:
        """Every pose ``(psi, theta, phi, T)`` (n, 4), in the maps' order (C order over :attr:`shape`)."""
        PHI, TT, TH, PSI = np.meshgrid(self.phi, self.T, self.theta, self.psi, indexing="ij")
        return np.stack([PSI.ravel(), TH.ravel(), PHI.ravel(), TT.ravel()], axis=1)


@dataclass(frozen=True)
class ZWidthMap:
    """The rendered directions over a :class:`MapGrid` (module docstring).

    Attributes
    ----------
    design : Design
        The design it was made for.
    grid : MapGrid
        The poses.
    mass : numpy.ndarray
        Apparent mass (4, n_phi, n_T, n_theta, n_psi) [kg x 3, kg m^2]; directions in the order of
        :data:`~nhh_pin.analysis.zwidth.reduction.DIRECTIONS`.
    joint_rates : numpy.ndarray
        Tree velocities per unit rate of each direction (4, n_phi, n_T, n_theta, n_psi, nv).
    resolution : numpy.ndarray
        Encoder step of each direction's reading (4, ...) [m x 3, rad] (4096 counts per motor turn).
    """

    design: Design
    grid: MapGrid
    mass: Array
    joint_rates: Array
    resolution: Array

    def viscous(self, friction: object) -> Array:
        """The viscous friction each direction feels (4, ...) [N s/m x 3, N m s/rad] (``friction``: per tree joint)."""
        _, b = friction_arrays(friction, self.joint_rates.shape[-1])
        return np.einsum("...j,j->...", self.joint_rates ** 2, b)

    def least_viscous(self, friction: object) -> Array:
        """The least viscous friction a wall along each direction meets (4, ...) [N s/m x 3, N m s/rad].

        The hand free to move the other directions: ``1 / (D^-1)_ii``
        (:func:`~nhh_pin.control.stiffness.least_friction`), at most :meth:`viscous` (the others held still).
        """
        _, b = friction_arrays(friction, self.joint_rates.shape[-1])
        Dinv = np.linalg.inv(handle_damping(np.moveaxis(self.joint_rates, 0, -2), b))
        return np.moveaxis(1.0 / np.diagonal(Dinv, axis1=-2, axis2=-1), -1, 0)

    def coulomb(self, friction: object) -> Array:
        """The Coulomb friction each direction feels (4, ...) [N x 3, N m]."""
        c, _ = friction_arrays(friction, self.joint_rates.shape[-1])
        return np.einsum("...j,j->...", np.abs(self.joint_rates), c)

    def passivity_caps(self, friction: object, rate_hz: float, delay: int = 1, damping: float = 0.0,
                       velocity_cutoff: float | None = VELOCITY_CUTOFF) -> Array:
        """The passivity limit of a sampled wall (4, ...) [N/m x 3, N m/rad] per direction and pose.

        ``rate_hz`` [Hz], ``delay`` [cycles] from the reading to the command, the wall's ``damping`` B [N s/m, or
        N m s/rad for the torsion] (module docstring; ``2 b / (T (2 d + 1))`` at ``B = 0``), its velocity through
        the haptic loop's first-order filter at ``velocity_cutoff`` [Hz] (default the loop's; None: the backward
        difference alone, which overstates a damped wall's limit: 12-20 % at B = b/4 on the full twin).
        """
        T = 1.0 / as_positive(rate_hz, "rate_hz", "Hz")
        b = self.least_viscous(friction)
        if damping == 0.0:
            sampled_passivity_limit(1.0, T, 0.0, delay, velocity_cutoff=velocity_cutoff)   # validates the arguments
            return 2.0 * b / (T * (2 * delay + 1))
        return np.vectorize(lambda x: sampled_passivity_limit(float(x), T, damping, delay, 2001, velocity_cutoff))(b)

    def translation_caps(self, friction: object, rate_hz: float, delay: int = 1) -> Array:
        """The passivity limit (B = 0) of a wall whose normal may point anywhere (n_phi, n_T, n_theta, n_psi) [N/m].

        The least friction over every translational direction, the hand free to move the handle as it likes: one
        over the largest eigenvalue of the translational block of the inverse handle damping matrix
        (:func:`~nhh_pin.control.stiffness.least_friction`), what the safety layer's
        :class:`~nhh_pin.control.stiffness.StiffnessCap` computes at the handle's pose.
        """
        T = 1.0 / as_positive(rate_hz, "rate_hz", "Hz")
        sampled_passivity_limit(1.0, T, 0.0, delay)   # validates the delay
        _, b = friction_arrays(friction, self.joint_rates.shape[-1])
        Dinv = np.linalg.inv(handle_damping(np.moveaxis(self.joint_rates, 0, -2), b))
        return 2.0 / np.linalg.eigvalsh(Dinv[..., :3, :3])[..., -1] / (T * (2 * delay + 1))

    def stability_limits(self, friction: object, rate_hz: float, grip: Grip, direction: str, delay: int = 1,
                         client: Any = None) -> Array:
        """The z-domain stability limit of the linear contact (n_phi, n_T, n_theta, n_psi) [N/m] held by ``grip``.

        Along ``direction`` (a key of :data:`~nhh_pin.analysis.zwidth.reduction.DIRECTIONS`), bilateral wall
        without damping; on ``client`` (Dask) in one task per ``phi``, or here.
        """
        i = _direction(direction)
        wall = SampledWall(0.0, 0.0, float(rate_hz), delay)
        jobs = [(self.mass[i, k].ravel(), self.viscous(friction)[i, k].ravel(), grip, wall)
                for k in range(self.grid.phi.size)]
        out = _run(_stability_chunk, jobs, client)
        return np.stack(out).reshape(self.grid.shape)

    def one_dof(self, friction: object, direction: str, index: tuple[int, int, int, int]) -> OneDofDevice:
        """The 1-DoF device along ``direction`` at the grid pose ``index`` (into :attr:`MapGrid.shape`)."""
        i = _direction(direction)
        return OneDofDevice(float(self.mass[(i, *index)]), float(self.viscous(friction)[(i, *index)]),
                            float(self.coulomb(friction)[(i, *index)]), float(self.resolution[(i, *index)]))


def _direction(direction: str) -> int:
    if direction not in DIRECTIONS:
        raise InputError(f"direction: expected one of {sorted(DIRECTIONS)}, got {direction!r}")
    return DIRECTIONS[direction]


def _stability_chunk(job: tuple[Array, Array, Grip, SampledWall]) -> Array:
    mass, viscous, grip, wall = job
    return np.array([z_domain_stiffness_limit(OneDofDevice(float(m), float(b)), grip, wall, rel_tol=1e-4)
                     for m, b in zip(mass, viscous, strict=True)])


def _reduce_chunk(job: tuple[Device | Design, Array]) -> tuple[Array, Array, Array]:
    """The reductions of a chunk of poses (n, 4): on the device, or one loaded from the design (a Dask task)."""
    source, poses = job
    device = source if isinstance(source, Device) else load(source)
    mass, rates, res = [], [], []
    for psi, theta, phi, T in poses:
        try:
            r = reduce_pose(device, device.ik(psi, theta, phi, T))
        except NhhError as exc:
            raise InputError(f"the map's pose psi={psi:.4f}, theta={theta:.4f}, phi={phi:.4f} rad, T={T:.4f} m "
                             f"cannot be reduced: {exc}") from exc
        mass.append(r.mass)
        rates.append(r.joint_rates)
        res.append(r.resolution)
    return np.array(mass), np.array(rates), np.array(res)


def _run(fn: Callable[[Any], Any], jobs: Sequence[Any], client: Any,
         progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None) -> list[Any]:
    """``fn`` over ``jobs``: on the Dask ``client`` (results in order), or here; ``progress`` wraps the results."""
    if client is None:
        return [fn(j) for j in (progress(jobs) if progress else jobs)]
    from dask.distributed import as_completed  # noqa: PLC0415 - optional dependency (the analysis extra)

    futures = client.map(fn, list(jobs), pure=False)
    index = {f.key: k for k, f in enumerate(futures)}
    out: list[Any] = [None] * len(futures)
    done = as_completed(futures)
    for f in (progress(done) if progress else done):
        out[index[f.key]] = f.result()
    return out


def zwidth_map(device: Device, grid: MapGrid | None = None, client: Any = None,
               progress: Callable[[Iterable[Any]], Iterable[Any]] | None = None) -> ZWidthMap:
    """The :class:`ZWidthMap` of ``device`` over ``grid`` (default :meth:`MapGrid.over`), one task per ``(phi, T)``.

    ``client``: a ``dask.distributed`` client (each task loads the device from its design), ``None`` for here;
    ``progress`` wraps the tasks as they finish (a progress bar).

    Raises
    ------
    InputError
        A pose of the grid the device cannot reach or reduce (a singular one).
    """
    grid = MapGrid.over(device) if grid is None else grid
    poses = grid.poses().reshape(grid.phi.size * grid.T.size, grid.theta.size * grid.psi.size, 4)
    out = _run(_reduce_chunk, [(device if client is None else device.design, chunk) for chunk in poses], client, progress)
    mass = np.concatenate([o[0] for o in out])           # (n, 4)
    rates = np.concatenate([o[1] for o in out])          # (n, 4, nv)
    res = np.concatenate([o[2] for o in out])
    shape = grid.shape
    return ZWidthMap(device.design, grid, np.moveaxis(mass, 1, 0).reshape(4, *shape),
                     np.moveaxis(rates, 1, 0).reshape(4, *shape, rates.shape[-1]),
                     np.moveaxis(res, 1, 0).reshape(4, *shape))
