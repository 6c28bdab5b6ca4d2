"""Wrench rendering: the motor torques that make the handle apply a wanted wrench on the hand.

Sign convention: ``F = [fx, fy, fz, mx, my, mz]`` [N, N m] is the wrench the **device applies on
the surgeon's hand** at the ``handle`` frame origin, in ``LOCAL_WORLD_ALIGNED`` axes (base-frame
directions). By virtual work the actuated efforts are ``tau = J_h^T F`` with ``J_h`` the 6 x 4
handle Jacobian; gravity compensation ``tau_g`` is added so the device does not weigh on the hand.

Rendered subspace: the device has 4 DOF about a pivot, so only 4 components of ``F`` are felt:
the forces along the handle frame's ``x`` and ``y`` (perpendicular to the shaft) and along the
shaft [N], and the torque about the shaft [N m] (``F_task = Jt^-T J_h^T F`` with ``Jt`` the
4 x 4 map from ``qa_dot`` to those handle velocities). The other two are taken by the pivot (a
lateral force at the handle and a moment about O are indistinguishable). Errors are measured
there, weighted ``W = diag(1, 1, 1, 1 / torque_length)`` so 1 N m of torsion error counts as
``1 / torque_length`` N (default ``torque_length = 0.02 m``: 0.02 N m ~ 1 N).

Saturation: gravity compensation comes first (clipped to the limits if it alone exceeds them);
the wrench uses what remains of each motor's budget. If the unsaturated torques fit, they are
returned exactly; otherwise a box-constrained least-squares QP, ``min |W (F_task(x) - F_task)|^2``
subject to the remaining budget, is solved by a persistent, warm-started OSQP solver. If OSQP
does not report success, the unsaturated wrench torques are scaled uniformly into the budget and
the result is flagged. Whatever happens the returned torques are finite and within the limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp

from .errors import InputError
from .validation import as_vector

_TRIU = np.triu_indices(4)


@dataclass(frozen=True)
class WrenchResult:
    """Outcome of one :meth:`WrenchRenderer.solve`.

    ``motor_torques`` (4,) [N m] within limits; ``joint_efforts`` (4,) [N m, N m, N m, N];
    ``wanted_task`` / ``rendered_task`` (4,): the wanted and rendered wrench in the rendered
    subspace [N, N, N, N m]; ``rendered`` (6,): a wrench [N, N m] (LWA at the handle) equal to the
    wanted one outside the rendered subspace and producing the applied efforts; ``gravity_motor``
    (4,) the compensation share [N m]; ``saturated`` (4,) bool, motors at their limit;
    ``residual`` the weighted task error [N]; ``status`` ``"exact"``, ``"qp"``, ``"fallback"``
    (OSQP failed: the better of uniform scaling and OSQP's last iterate), ``"gravity_clipped"``
    (gravity compensation alone exceeds a limit, near a parallel singularity: the clipped
    compensation only, nothing else rendered) or ``"singular"`` (the handle Jacobian is singular
    here: all motors at zero torque, nothing is rendered).
    """

    motor_torques: np.ndarray
    joint_efforts: np.ndarray
    wanted_task: np.ndarray
    rendered_task: np.ndarray
    rendered: np.ndarray
    gravity_motor: np.ndarray
    saturated: np.ndarray
    residual: float
    status: str


def uniform_scaling(x: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """``s x`` with the largest ``s`` in [0, 1] that keeps ``lb <= s x <= ub`` (needs lb <= 0 <= ub)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s_hi = np.where(x > 0, ub / x, np.inf)
        s_lo = np.where(x < 0, lb / x, np.inf)
    s = float(np.clip(min(s_hi.min(), s_lo.min(), 1.0), 0.0, 1.0))
    return s * x


class WrenchRenderer:
    """Persistent wrench renderer for a :class:`~nhh_pin.Device` (build once, call every cycle).

    Parameters: ``limit`` ``"nominal"`` or ``"peak"`` motor torque, or an array (4,) [N m];
    ``torque_length`` [m] of the error weight; OSQP tolerances.
    """

    def __init__(self, device, limit="nominal", torque_length: float = 0.02, eps: float = 1e-9,
                 max_iter: int = 4000):
        self.device = device
        tr = device.transmission
        if isinstance(limit, str):
            if limit not in ("nominal", "peak"):
                raise InputError(f"limit: expected 'nominal', 'peak' or 4 torques [N m], got {limit!r}")
            self.limits = (tr.nominal if limit == "nominal" else tr.peak).copy()
        else:
            self.limits = as_vector(limit, 4, "limit")
            if np.any(self.limits <= 0):
                raise InputError(f"limit: expected positive motor torques [N m], got {self.limits.tolist()}")
        if not torque_length > 0:
            raise InputError(f"torque_length: expected a positive length [m], got {torque_length!r}")
        self.ratios = tr.ratios
        self.weights = np.array([1.0, 1.0, 1.0, 1.0 / torque_length])
        self._chain = device.chain
        #: when True, :meth:`prepare` also estimates the parallel-singularity index of its pose
        #: into :attr:`singularity_index` (the haptic loop's watchdog uses it)
        self.track_singularity = False
        self.singularity_index = float("nan")
        self._act, self._pas = device.chain.actuated_idx, device.chain.passive_idx
        self._qp = osqp.OSQP()
        P0 = sp.csc_matrix(np.triu(np.ones((4, 4))))
        self._qp.setup(P=P0, q=np.zeros(4), A=sp.eye(4, format="csc"), l=-np.ones(4), u=np.ones(4),
                       verbose=False, warm_starting=True, polishing=True, eps_abs=eps, eps_rel=eps,
                       max_iter=max_iter, check_termination=5)
        # csc data of an upper-triangular dense pattern, column by column
        self._p_order = np.array([[i, j] for j in range(4) for i in range(j + 1)])

    # ------------------------------------------------------------------ kinematics of one cycle
    def _cycle_terms(self, q: np.ndarray, gravity: bool):
        """Handle Jacobian J_h (6x4), task map Jt (4x4) and gravity efforts at ``q``."""
        chain, model, data = self._chain, self._chain.model, self._chain.data
        chain._kinematics(q)
        J = chain._jacobian_now()
        Jp, Ja = J[:, self._pas], J[:, self._act]
        inv = np.linalg.inv(Jp)
        if self.track_singularity:  # estimate of 1/cond(Jp) by Frobenius norms: between index/10 and index
            self.singularity_index = 1.0 / float(np.linalg.norm(Jp) * np.linalg.norm(inv))
        Sp = -(inv @ Ja)
        Jtree = pin.getFrameJacobian(model, data, self.device.handle_frame, pin.LOCAL_WORLD_ALIGNED)
        Jh = Jtree[:, self._act] + Jtree[:, self._pas] @ Sp
        R = data.oMf[self.device.handle_frame].rotation
        Jt = np.empty((4, 4))
        Jt[:3] = R.T @ Jh[:3]
        Jt[3] = R[:, 2] @ Jh[3:]
        if gravity:
            g = pin.computeGeneralizedGravity(model, data, q)
            tau_g = g[self._act] + Sp.T @ g[self._pas]
        else:
            tau_g = np.zeros(4)
        return Jh, Jt, tau_g

    # ------------------------------------------------------------------ solve
    def prepare(self, q, gravity: bool = True, check_closure: bool = False):
        """The pose-dependent terms of one cycle at ``q``: ``(J_h, Jt, tau_g)``, or ``None`` at
        a singular pose. The haptic loop computes them once and uses ``J_h`` for the handle twist."""
        q = self.device.check_q(q, check_closure)
        try:
            Jh, Jt, tau_g = self._cycle_terms(q, gravity)
        except np.linalg.LinAlgError:
            return None
        if not (np.isfinite(Jh).all() and np.isfinite(tau_g).all()):
            return None
        return Jh, Jt, tau_g

    def torques_from_terms(self, terms, F):
        """``(tau_m, status, detail)`` for the wanted wrench ``F`` given :meth:`prepare`'s terms."""
        if terms is None:
            return np.zeros(4), "singular", None
        F = as_vector(F, 6, "F")
        Jh, Jt, tau_g = terms
        lim = self.limits
        g_raw = tau_g / self.ratios
        g_m = np.minimum(np.maximum(g_raw, -lim), lim)
        if not (g_m == g_raw).all():  # gravity alone exceeds a limit: nothing else can be rendered right
            return g_m, "gravity_clipped", (F, Jh, Jt, tau_g, g_m, Jh.T @ F)
        lb, ub = -lim - g_m, lim - g_m
        tau_w = Jh.T @ F
        x_u = tau_w / self.ratios
        detail = (F, Jh, Jt, tau_g, g_m, tau_w)
        if (x_u >= lb).all() and (x_u <= ub).all():
            return g_m + x_u, "exact", detail
        try:
            Jt_inv = np.linalg.inv(Jt)
            x, status = self._box_qp(Jt_inv, x_u, Jt_inv.T @ tau_w, lb, ub)
        except np.linalg.LinAlgError:
            x, status = (uniform_scaling(x_u, lb, ub) if np.isfinite(x_u).all() else np.zeros(4)), "fallback"
        return np.minimum(np.maximum(g_m + x, -lim), lim), status, detail

    def _core(self, q, F, gravity: bool, check_closure: bool):
        """Shared part of :meth:`solve` and :meth:`torques`: ``(tau_m, status, detail)``."""
        F = as_vector(F, 6, "F")
        return self.torques_from_terms(self.prepare(q, gravity, check_closure), F)

    def torques(self, q, F, gravity: bool = True, check_closure: bool = False) -> np.ndarray:
        """Motor torques [N m] only: the fast path of :meth:`solve` for the haptic loop."""
        return self._core(q, F, gravity, check_closure)[0]

    def solve(self, q, F, gravity: bool = True, check_closure: bool = False) -> WrenchResult:
        """Motor torques and the rendering report for the wanted wrench ``F`` (6,) [N, N m] at
        the assembled ``q``.

        Non-finite ``F`` or ``q`` raise :class:`InputError`; ``check_closure=True`` also checks
        that ``q`` closes the loops (:class:`ClosureViolation`).
        """
        tau_m, status, terms = self._core(q, F, gravity, check_closure)
        if terms is None:
            return self._singular_result()
        F, Jh, Jt, tau_g, g_m, tau_w = terms
        try:
            Jt_inv = np.linalg.inv(Jt)
        except np.linalg.LinAlgError:
            return self._singular_result()
        lim = self.limits
        efforts = tau_m * self.ratios
        wanted_task = Jt_inv.T @ tau_w
        applied = efforts - tau_g  # what reaches the hand
        rendered_task = Jt_inv.T @ applied
        err = self.weights * (rendered_task - wanted_task)
        rendered = F + Jh @ np.linalg.solve(Jh.T @ Jh, applied - tau_w)
        return WrenchResult(motor_torques=tau_m, joint_efforts=efforts, wanted_task=wanted_task,
                            rendered_task=rendered_task, rendered=rendered, gravity_motor=g_m,
                            saturated=np.abs(tau_m) >= lim * (1 - 1e-9), residual=float(np.linalg.norm(err)),
                            status=status)

    def _osqp_solve(self, Px, qv, lb, ub):
        """Update and solve the persistent OSQP problem; returns ``(x, solved)``.

        Goes through the OSQP solver object directly when the wrapper exposes it (osqp >= 1.0):
        the Python wrapper's ``update``/``solve`` add ~40 us of bookkeeping per call."""
        solver = getattr(self._qp, "_solver", None)
        if solver is not None and hasattr(solver, "update_data_vec"):
            solver.update_data_vec(q=qv, l=lb, u=ub)
            solver.update_data_mat(P_x=Px, P_i=None, A_x=None, A_i=None)
            solver.solve()
            return np.array(solver.solution.x), solver.info.status_val == 1
        self._qp.update(Px=Px, q=qv, l=lb, u=ub)
        res = self._qp.solve(raise_error=False)
        return np.array(res.x), res.info.status_val == 1

    def _box_qp(self, Jt_inv, x_u, wanted_task, lb, ub):
        """min |W Jt^-T R x - W wanted|^2 s.t. lb <= x <= ub (OSQP), or uniform scaling on failure."""
        A = (self.weights[:, None] * Jt_inv.T) * self.ratios
        b = self.weights * wanted_task
        scale = max(1.0, float(np.abs(b).max()))  # keep OSQP's numbers O(1) for huge requests
        P = A.T @ A
        qv = -(A.T @ (b / scale))
        x = None
        try:
            x, solved = self._osqp_solve(P[self._p_order[:, 0], self._p_order[:, 1]], qv, lb / scale, ub / scale)
            x = x * scale
            if solved and np.isfinite(x).all():
                return np.minimum(np.maximum(x, lb), ub), "qp"
        except (ValueError, RuntimeError):
            x = None
        if not np.isfinite(x_u).all():
            return np.zeros(4), "fallback"
        fallback = uniform_scaling(x_u, lb, ub)
        if x is not None and np.isfinite(x).all():  # OSQP stopped early: keep its iterate if it does better
            x = np.minimum(np.maximum(x, lb), ub)
            if np.linalg.norm(A @ x - b) < np.linalg.norm(A @ fallback - b):
                return x, "fallback"
        return fallback, "fallback"

    @staticmethod
    def _singular_result():
        z = np.zeros(4)
        return WrenchResult(motor_torques=z, joint_efforts=z.copy(), wanted_task=z.copy(), rendered_task=z.copy(),
                            rendered=np.zeros(6), gravity_motor=z.copy(), saturated=np.zeros(4, bool),
                            residual=float("inf"), status="singular")

    def _budget(self, q, F, gravity: bool):
        """``(Jt_inv, tau_w, x_u, g_m, lb, ub)`` of the box QP at ``q`` (for the comparisons)."""
        q = self.device.check_q(q, False)
        F = as_vector(F, 6, "F")
        Jh, Jt, tau_g = self._cycle_terms(q, gravity)
        lim = self.limits
        g_m = np.clip(tau_g / self.ratios, -lim, lim)
        tau_w = Jh.T @ F
        return np.linalg.inv(Jt), tau_w, tau_w / self.ratios, g_m, -lim - g_m, lim - g_m

    def alternatives(self, q, F, gravity: bool = True) -> dict:
        """Weighted task errors [N] at ``q`` of the QP solution and of the two simple strategies
        it replaces: per-motor clipping of the unsaturated torques and their uniform scaling
        (both after the same gravity compensation)."""
        Jt_inv, tau_w, x_u, _, lb, ub = self._budget(q, F, gravity)

        def error(x):
            return float(np.linalg.norm(self.weights * (Jt_inv.T @ (x * self.ratios - tau_w))))

        res = self.solve(q, F, gravity)
        return {"qp": res.residual, "clipping": error(np.clip(x_u, lb, ub)),
                "scaling": error(uniform_scaling(x_u, lb, ub)), "status": res.status}

    def reference_qp(self, q, F, gravity: bool = True) -> np.ndarray:
        """Motor torques [N m] from the same box QP built and solved from scratch by
        ``qpsolvers.solve_qp(..., solver="osqp")`` (the slow general path, for comparison)."""
        import qpsolvers

        Jt_inv, tau_w, x_u, g_m, lb, ub = self._budget(q, F, gravity)
        A = (self.weights[:, None] * Jt_inv.T) * self.ratios
        b = self.weights * (Jt_inv.T @ tau_w)
        x = qpsolvers.solve_qp(A.T @ A, -(A.T @ b), lb=lb, ub=ub, solver="osqp",
                               eps_abs=1e-10, eps_rel=1e-10, max_iter=20000, verbose=False)
        if x is None:
            x = uniform_scaling(x_u, lb, ub)
        return np.clip(g_m + x, -self.limits, self.limits)

    def __call__(self, q, F, gravity: bool = True) -> np.ndarray:
        """Motor torques [N m] only (see :meth:`torques`)."""
        return self.torques(q, F, gravity)


@lru_cache(maxsize=1)
def _default_renderer() -> WrenchRenderer:
    from .device import load

    return WrenchRenderer(load())


def torques_for_wrench(q, F, device=None, gravity: bool = True, full_output: bool = False):
    """Motor torques [N m] that apply the wrench ``F`` (6,) [N, N m; LWA at the handle, on the
    hand] at the assembled configuration ``q``, gravity compensation included unless
    ``gravity=False``. ``device`` defaults to the paper's design; ``full_output=True`` returns the
    :class:`WrenchResult`. For the haptic loop keep a :class:`WrenchRenderer` (or use
    ``Device.torques_for_wrench``), which holds the persistent solver."""
    renderer = _default_renderer() if device is None else device.wrench_renderer
    return renderer.solve(q, F, gravity) if full_output else renderer.torques(q, F, gravity)
