"""Wrench rendering: the motor torques that make the handle apply a wanted wrench on the hand.

Sign convention: ``F = [fx, fy, fz, mx, my, mz]`` [N, N m] is the wrench the **device applies on
the surgeon's hand** at the ``handle`` frame origin, in ``LOCAL_WORLD_ALIGNED`` axes (base-frame
directions). By virtual work the actuated efforts are ``tau = J_h^T F`` with ``J_h`` the 6 x 4
handle Jacobian; gravity compensation ``tau_g`` is added so the device does not weigh on the hand.

Rendered subspace: the device has 4 DOF about a pivot, so only 4 components of ``F`` are felt:
the forces along the handle frame's ``x`` and ``y`` (perpendicular to the shaft) and along the
shaft [N], and the torque about the shaft [N m] (``F_task = Jt^-T J_h^T F``, see
:mod:`nhh_pin.model.handle`). The other two are taken by the pivot (a lateral force at the
handle and a moment about O are indistinguishable). Errors are measured there, weighted
``W = diag(1, 1, 1, 1 / torque_length)`` so 1 N m of torsion error counts as
``1 / torque_length`` N (default ``torque_length = 0.02 m``: 0.02 N m ~ 1 N).

Saturation: gravity compensation comes first (clipped to the limits if it alone exceeds them:
status ``"gravity_clipped"``); the wrench uses what remains of each motor's budget. If the
unsaturated torques fit, they are returned exactly (``"exact"``); otherwise the box-constrained
least-squares QP ``min |W (F_task(x) - F_task)|^2`` subject to the remaining budget is solved by a
persistent, warm-started OSQP (:class:`~nhh_pin.control.qp.BoxLeastSquares`; ``"qp"``). If OSQP
does not report success, the better of uniform scaling and OSQP's last iterate is returned
(``"fallback"``). A request far beyond the motors is aimed at along its own direction, shrunk to
``1e6`` times the largest task wrench the budget can produce (:func:`capped_target`): the box QP is
then solved in newtons with its box resolved, and the answer, the budget's vertex most aligned with
the request, no longer depends on how far beyond the request is. At a singular pose nothing is
rendered (``"singular"``, zero torques): where the passive closure Jacobian cannot be inverted, or
its singularity index is below :data:`SINGULAR_INDEX` (1e-12: the terms have fewer than four correct
digits there).
Whatever happens the returned torques are finite and within the limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closed_chain import ChainState
from ..errors import DeviceChangedError, InputError, SingularConfigurationError
from ..model import Device, HandleTerms, handle_terms
from ..model.closure_check import input_dtype, verify_closure
from ..model.compiled_terms import O_INDEX, O_RES, O_SIZE, CompiledTerms, kernel_array, pack_terms
from ..validation import as_vector
from .cache import default_device, per_device
from .exact_qp import ExactBoxQP
from .laws import COMPILED, PYTHON, LawSet
from .osqp_embedded import EmbeddedBoxQP, box_qp
from .qp import BoxLeastSquares, QPResult
from .wrench_laws import (
    HUGE,
    Q_A,
    Q_L,
    Q_LO,
    Q_PX,
    Q_Q,
    Q_SIZE,
    Q_T,
    Q_U,
    TARGET_CAP,
    TIE_BREAK,
    qp_finish,
    qp_prepare,
    render_exact,
)

__all__ = [
    "RenderCommand", "RenderStatus", "WrenchBudget", "WrenchRenderer", "WrenchResult", "SINGULAR_INDEX", "capped_target",
    "solve_wrench", "torques_for_wrench", "uniform_scaling",
]

Vector = NDArray[np.float64]
#: Below this singularity index (the estimate of :class:`~nhh_pin.model.HandleTerms`) the pose is singular: the
#: velocity map through the inverse of the passive closure Jacobian has fewer than 4 correct digits (round-off / index).
SINGULAR_INDEX = 1e-12
#: Solvers whose ``solve_normal`` takes the box QP formed in compiled code (exactly these types).
_NORMAL_FORM_SOLVERS = (BoxLeastSquares, EmbeddedBoxQP, ExactBoxQP)
RenderStatus = Literal["exact", "qp", "fallback", "gravity_clipped", "singular"]


class RenderCommand(NamedTuple):
    """The fast result of one rendering: ``motor_torques`` (4,) [N m] within the limits and ``status``."""

    motor_torques: Vector
    status: RenderStatus


class WrenchBudget(NamedTuple):
    """What the wrench may use at one pose, after gravity compensation (motor torques [N m]).

    Requests so large that ``J_h^T F`` could overflow are handled in units of ``scale``: the
    wrench terms are those of ``F / scale`` (``scale = 1`` for every request below 1e150).

    Attributes
    ----------
    tau_w : numpy.ndarray
        Joint efforts ``J_h^T F / scale`` of the wanted wrench (4,) [N m, N].
    x_u : numpy.ndarray
        Their unsaturated motor torques (4,) [N m per ``scale``].
    gravity_motor : numpy.ndarray
        The gravity compensation share (4,), clipped to the limits.
    lower, upper : numpy.ndarray
        Bounds left for the wrench (4,).
    gravity_clipped : bool
        Gravity alone exceeds a limit.
    scale : float
        The unit of ``tau_w`` and ``x_u`` (1 unless the request is huge).
    """

    tau_w: Vector
    x_u: Vector
    gravity_motor: Vector
    lower: Vector
    upper: Vector
    gravity_clipped: bool
    scale: float = 1.0

    def fits(self) -> bool:
        """Whether the unsaturated wrench torques fit in the budget (the exact path)."""
        with np.errstate(over="ignore", invalid="ignore"):
            x = self.x_u * self.scale
        return bool((x >= self.lower).all() and (x <= self.upper).all())


@dataclass(frozen=True)
class WrenchResult:
    """Outcome of :meth:`WrenchRenderer.solve`.

    Attributes
    ----------
    motor_torques : numpy.ndarray
        (4,) [N m], within the limits.
    joint_efforts : numpy.ndarray
        (4,) [N m, N m, N m, N] that the motors apply through the capstans.
    wanted_task, rendered_task : numpy.ndarray
        (4,) the wanted and rendered wrench in the rendered subspace [N, N, N, N m].
    rendered : numpy.ndarray
        (6,) a wrench [N, N m] (LWA at the handle) equal to the wanted one outside the rendered
        subspace and producing the applied efforts.
    gravity_motor : numpy.ndarray
        (4,) the gravity compensation share [N m].
    saturated : numpy.ndarray
        (4,) bool, motors at their limit.
    residual : float
        The weighted task error [N] (``inf`` at a singular pose).
    status : {"exact", "qp", "fallback", "gravity_clipped", "singular"}
        How the torques were found (module docstring).
    """

    motor_torques: Vector
    joint_efforts: Vector
    wanted_task: Vector
    rendered_task: Vector
    rendered: Vector
    gravity_motor: Vector
    saturated: NDArray[np.bool_]
    residual: float
    status: RenderStatus

    def __repr__(self) -> str:
        tau = np.array2string(self.motor_torques, precision=4, suppress_small=True)
        task = np.array2string(self.rendered_task, precision=3, suppress_small=True)
        return (f"WrenchResult(status={self.status!r}, motor_torques={tau} N m, rendered_task={task} [N, N, N, N m], "
                f"residual={self.residual:.3g} N, saturated={self.saturated.tolist()})")


def capped_target(A: NDArray[Any], target: Vector, scale: float, lower: Vector, upper: Vector) -> Vector:
    """The box-QP target ``target scale`` in natural units, shrunk along itself when beyond reach.

    ``A`` (4, 4) maps motor torques [N m] to the weighted task wrench; ``lower <= x <= upper`` the
    budget [N m]; ``target`` the weighted task wrench in units of ``scale`` (1 unless the request is
    huge). When ``|target scale|`` (max norm) exceeds ``TARGET_CAP`` times the budget's reach (a
    bound on ``|A x|`` over the box: the sum of ``A``'s column norms times the largest bound of each
    motor), the target is shrunk to that size in its own direction: OSQP's tolerance stays far
    below the box, and for such a target the solution is the box's vertex most aligned with it.
    """
    return _capped_target(A, target, scale, lower, upper)[0]


def _capped_target(A: NDArray[Any], target: Vector, scale: float, lower: Vector, upper: Vector
                   ) -> tuple[Vector, bool]:
    """:func:`capped_target` and whether it shrank the target."""
    reach = float(np.sum(np.sqrt(np.sum(A * A, axis=0)) * np.maximum(np.abs(lower), np.abs(upper))))
    cap = TARGET_CAP * reach
    big = float(np.abs(target).max())
    if big > cap / scale:
        return target * (cap / big), True
    return target * scale, False


def uniform_scaling(x: Vector, lb: Vector, ub: Vector) -> Vector:
    """``s x`` with the largest ``s`` in [0, 1] that keeps ``lb <= s x <= ub`` (needs ``lb <= 0 <= ub``)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s_hi = np.where(x > 0, ub / x, np.inf)
        s_lo = np.where(x < 0, lb / x, np.inf)
    s = max(0.0, min(float(s_hi.min()), float(s_lo.min()), 1.0))  # 0 if a caller's box excludes 0
    return s * x


class WrenchRenderer:
    """Persistent wrench renderer for a :class:`~nhh_pin.Device` (build once, call every cycle).

    Parameters
    ----------
    device : Device
        The device.
    limit : {"nominal", "peak"} or array_like
        Motor torque limits: the design's nominal or peak torque, or 4 values [N m].
    torque_length : float
        Length [m] of the error weight on the torsion (module docstring).
    eps, max_iter : float, int
        OSQP tolerance and iteration limit.
    qp : BoxLeastSquares, optional
        The box QP solver (default: a new persistent OSQP one, OSQP's embedded code where it is built:
        :func:`~nhh_pin.control.osqp_embedded.box_qp`); anything with its ``solve``.
    compiled : bool
        Compute the handle terms, the closure residual and the rendering laws in compiled code
        (:class:`~nhh_pin.model.compiled_terms.CompiledTerms`, :mod:`~nhh_pin.control.wrench_laws`;
        the default). ``False``, or a model the compiled code does not support, keeps the Python
        path (one Pinocchio pass through :class:`~nhh_pin.closed_chain.ChainState`); the tests
        compare the two.

    Attributes
    ----------
    limits : numpy.ndarray
        (4,) motor torque limits [N m] (read-only: copied when the renderer is built).
    ratios : numpy.ndarray
        (4,) transmission ratios (joint effort per motor torque; read-only copy).
    weights : numpy.ndarray
        (4,) error weights of the rendered subspace.
    compiled : CompiledTerms or None
        The compiled terms, or None on the Python path.

    Notes
    -----
    A renderer copies the motor limits and the transmission ratios when it is built, and reads
    the model's kinematic and inertial constants then (the compiled path; gravity is read at each
    call). If the device's transmission is replaced afterwards (the way to change its limits),
    :meth:`terms`, :meth:`torques`, :meth:`solve` and :meth:`command` raise
    :class:`~nhh_pin.errors.DeviceChangedError` instead of rendering with stale limits. A renderer
    is not for concurrent use: give each thread its own (the convenience calls
    :func:`torques_for_wrench` and :func:`solve_wrench` do).
    """

    def __init__(self, device: Device, limit: str | ArrayLike = "nominal", torque_length: float = 0.02,
                 eps: float = 1e-9, max_iter: int = 4000, qp: BoxLeastSquares | None = None,
                 compiled: bool = True) -> None:
        self.device = device
        tr = device.transmission
        if isinstance(limit, str):
            if limit not in ("nominal", "peak"):
                raise InputError(f"limit: expected 'nominal', 'peak' or 4 torques [N m], got {limit!r}")
            self.limits = (tr.nominal if limit == "nominal" else tr.peak).copy()
        else:
            self.limits = as_vector(limit, 4, "limit").copy()
            if np.any(self.limits <= 0):
                raise InputError(f"limit: expected positive motor torques [N m], got {self.limits.tolist()}")
        if not (isinstance(torque_length, (int, float)) and np.isfinite(torque_length) and torque_length > 0):
            raise InputError(f"torque_length: expected a positive length [m], got {torque_length!r}")
        self.ratios = tr.ratios.copy()
        self.weights = np.array([1.0, 1.0, 1.0, 1.0 / torque_length])
        for a in (self.limits, self.ratios, self.weights):
            a.flags.writeable = False
        self.qp = qp if qp is not None else box_qp(4, eps=eps, max_iter=max_iter)
        self._transmission = tr
        self._nq = int(device.model.nq)
        self._handle = device.handle_frame
        self._chain = device.chain
        self._state = ChainState(device.chain)
        self.compiled: CompiledTerms | None = None
        if compiled:
            try:
                self.compiled = CompiledTerms(device.chain, device.handle_frame)
            except InputError:
                self.compiled = None
        #: the rendering laws: compiled with the compiled terms, else the same functions uncompiled
        self.laws: LawSet = COMPILED if self.compiled is not None else PYTHON
        if self.compiled is not None:  # compile (or load the cache) the laws now, not in a cycle
            packed, F0, tau, buf = np.zeros(O_SIZE), np.zeros(6), np.zeros(4), np.zeros(Q_SIZE)
            render_exact(packed, F0, self.ratios, self.limits, tau)
            qp_prepare(packed, F0, self.ratios, self.limits, self.weights, TIE_BREAK, TARGET_CAP, buf)
            qp_finish(tau, buf, self.limits, tau)

    # ------------------------------------------------------------------ the device
    def device_changed(self) -> str | None:
        """What changed in the device since this renderer was built (``None`` if nothing it depends on)."""
        dev = self.device
        if dev.transmission is not self._transmission:
            tr = dev.transmission
            return (f"its transmission was replaced (this renderer's limits {self.limits.tolist()} N m and ratios "
                    f"{self.ratios.tolist()}; the device's now: nominal {np.asarray(tr.nominal).tolist()}, peak "
                    f"{np.asarray(tr.peak).tolist()} N m, ratios {np.asarray(tr.ratios).tolist()})")
        return None

    def check_device(self) -> None:
        """Raise :class:`~nhh_pin.errors.DeviceChangedError` if the device changed (:meth:`device_changed`)."""
        what = self.device_changed()
        if what is not None:
            raise DeviceChangedError(f"the device changed since this WrenchRenderer was built: {what}; build a new "
                                     "WrenchRenderer for it (torques_for_wrench and solve_wrench rebuild theirs)")

    # ------------------------------------------------------------------ terms
    def terms(self, q: ArrayLike, gravity: bool = True, check_closure: bool = False) -> HandleTerms | None:
        """The handle's terms at ``q`` (one kinematics pass), or ``None`` at a singular pose.

        Raises
        ------
        InputError
            ``q`` of the wrong shape or type, or not finite.
        ClosureViolation
            ``check_closure`` and ``q`` does not close the loops within its own precision
            (:mod:`nhh_pin.model.closure_check`).
        DeviceChangedError
            The device changed since the renderer was built.
        """
        self.check_device()
        dtype = input_dtype(q) if check_closure else None
        qv = as_vector(q, self._nq, "q")
        ct = self.compiled
        if ct is not None:
            code, out = ct.evaluate(qv, gravity)
            if dtype is not None:
                verify_closure(self._chain, qv, dtype, float(out[O_RES]))
            if code or not out[O_INDEX] >= SINGULAR_INDEX or not np.isfinite(out[:O_RES]).all():
                return None
            return ct.unpack(out)
        state = self._state.update(qv)
        if dtype is not None:
            verify_closure(self._chain, qv, dtype, state.residual_norm)
        try:
            terms = handle_terms(state, self._handle, gravity)
        except SingularConfigurationError:
            return None
        if not (terms.singularity_index >= SINGULAR_INDEX and np.isfinite(terms.J_h).all()
                and np.isfinite(terms.tau_g).all()):
            return None
        return terms

    def budget(self, terms: HandleTerms, F: Vector) -> WrenchBudget:
        """The motor budget left for the wrench ``F`` (6,) [N, N m] after gravity compensation."""
        lim = self.limits
        g_raw = terms.tau_g / self.ratios
        g_m = np.minimum(np.maximum(g_raw, -lim), lim)
        big = float(np.abs(F).max())
        scale = big if big > HUGE else 1.0
        tau_w = terms.J_h.T @ (F / scale if scale != 1.0 else F)
        return WrenchBudget(tau_w, tau_w / self.ratios, g_m, -lim - g_m, lim - g_m, bool(np.any(g_m != g_raw)),
                            scale)

    # ------------------------------------------------------------------ rendering
    def command(self, terms: HandleTerms | None, F: ArrayLike) -> RenderCommand:
        """Motor torques and status for the wanted wrench ``F`` (6,) [N, N m] given the pose's terms.

        Raises
        ------
        InputError
            ``F`` of the wrong shape, type, or not finite (checked first).
        DeviceChangedError
            The device's transmission was replaced since the renderer was built.
        """
        F = as_vector(F, 6, "F")
        self.check_device()
        if terms is None:
            return RenderCommand(np.zeros(4), "singular")
        return self.command_packed(pack_terms(terms), F, terms)

    def command_packed(self, packed: Vector, F: Vector, terms: HandleTerms | None = None) -> RenderCommand:
        """:meth:`command` for packed terms (``packed``, layout of :mod:`~nhh_pin.model.compiled_terms`).

        ``F`` (6,) [N, N m] finite (not checked); ``terms`` the same terms as
        :class:`~nhh_pin.model.HandleTerms`, if at hand (built from ``packed`` when a rare path needs
        them). The rendering laws (:attr:`laws`): the exact path, or the box QP formed from the packed
        terms (:meth:`render_saturated`); a request above 1e150 N takes the general path in units of
        its size (:meth:`command_general`). The torques are finite and within the limits.
        """
        tau = np.empty(4)
        rc = self.laws.render_exact(packed, F, self.ratios, self.limits, tau)
        if rc == 0:
            return RenderCommand(tau, "exact")
        if rc == 1:
            return RenderCommand(tau, "gravity_clipped")
        if rc == 4:  # non-finite terms: nothing can be rendered
            return RenderCommand(np.zeros(4), "singular")
        if terms is None:
            terms = CompiledTerms.unpack(packed)
        if rc == 2:
            return RenderCommand(*self.render_saturated(packed, F, terms))
        return self.command_general(terms, F)

    def command_general(self, terms: HandleTerms, F: Vector) -> RenderCommand:
        """The rendering in numpy, in units of the request's size (:class:`WrenchBudget`): for what the laws leave.

        A request above 1e150 N, a box QP the laws cannot form (a ``Jt`` that cannot be inverted, a
        target beyond :func:`capped_target`'s cap) or a solver whose ``solve`` is not the normal form
        (:meth:`render_saturated`). ``F`` (6,) finite [N, N m].
        """
        lim = self.limits
        b = self.budget(terms, F)
        if b.gravity_clipped:  # gravity alone exceeds a limit: nothing else can be rendered right
            return RenderCommand(b.gravity_motor, "gravity_clipped")
        if b.fits():  # within the limits up to round-off: clipped so that not even an ulp exceeds them
            return RenderCommand(np.minimum(np.maximum(b.gravity_motor + b.x_u * b.scale, -lim), lim), "exact")
        status: RenderStatus
        try:
            Jt_inv = np.linalg.inv(terms.Jt)
        except np.linalg.LinAlgError:
            Jt_inv = None
        if Jt_inv is None or not np.isfinite(Jt_inv).all():
            x, status = self._scaled_fallback(b), "fallback"
        else:
            x, status = self._box_qp(Jt_inv, b)
        return RenderCommand(np.minimum(np.maximum(b.gravity_motor + x, -lim), lim), status)

    @staticmethod
    def _scaled_fallback(b: WrenchBudget) -> Vector:
        """The unsaturated wrench torques scaled uniformly into the budget (zero if they are not finite)."""
        if not np.isfinite(b.x_u).all():
            return np.zeros(4)
        return uniform_scaling(b.x_u, b.lower / b.scale, b.upper / b.scale) * b.scale

    def _box_qp(self, Jt_inv: NDArray[Any], b: WrenchBudget) -> tuple[Vector, RenderStatus]:
        """``min |W Jt^-T R x - W wanted|^2`` s.t. ``lower <= x <= upper`` (OSQP), else the better fallback.

        In newtons and newton-metres, the target shrunk to the budget's reach when far beyond it
        (:func:`capped_target`); a ridge of ``(1e-7 max column norm)^2`` breaks ties towards the
        gravity share (``x = 0``) for a motor the objective barely sees.
        """
        A = (self.weights[:, None] * Jt_inv.T) * self.ratios
        target = self.weights * (Jt_inv.T @ b.tau_w)  # in units of b.scale
        if not (np.isfinite(A).all() and np.isfinite(target).all()):
            return self._scaled_fallback(b), "fallback"
        target, capped = _capped_target(A, target, b.scale, b.lower, b.upper)
        ridge = (TIE_BREAK * float(np.max(np.sum(A * A, axis=0)) ** 0.5)) ** 2
        res = self.qp.solve(A, target, b.lower, b.upper, ridge)
        if capped:  # its duals are of the capped target's size: they must not warm-start the next request
            self.qp.reset()
        return self.qp_outcome(res, A, target, b)

    def qp_outcome(self, res: QPResult, A: NDArray[Any], target: Vector, b: WrenchBudget
                   ) -> tuple[Vector, RenderStatus]:
        """The wrench torques from the box QP's result: OSQP's solution, else the better fallback.

        The problem solved was ``A x = target`` within ``b.lower <= x <= b.upper`` [N m] (as in
        :meth:`_box_qp`); :meth:`render_saturated` forms it with the laws and calls this for the outcome.
        """
        if res.solved and np.isfinite(res.x).all():
            return np.minimum(np.maximum(res.x, b.lower), b.upper), "qp"
        fallback = self._scaled_fallback(b)
        if np.isfinite(res.x).all():  # OSQP stopped early: keep its iterate if it does better
            xs = np.minimum(np.maximum(res.x, b.lower), b.upper)
            if np.linalg.norm(A @ xs - target) < np.linalg.norm(A @ fallback - target):
                return xs, "fallback"
        return fallback, "fallback"

    def render_saturated(self, packed: Vector, F: Vector, terms: HandleTerms) -> tuple[Vector, RenderStatus]:
        """:meth:`command` for a request that saturates a motor: the box QP formed by the laws from the packed terms.

        ``packed`` the packed form of ``terms``, ``F`` (6,) [N, N m] finite. The problem of
        :meth:`command_general`, solved by the same persistent OSQP workspace through its public API;
        when OSQP does not succeed, the same fallbacks (:meth:`qp_outcome`). A request far beyond the
        motors (or a ``Jt`` that cannot be inverted), or a ``qp`` other than
        :class:`~nhh_pin.control.qp.BoxLeastSquares` and :class:`~nhh_pin.control.exact_qp.ExactBoxQP`
        (whose ``solve_normal`` takes the problem formed here), takes :meth:`command_general`.
        Returns the motor torques (4,) [N m] within the limits and the status.
        """
        if type(self.qp) not in _NORMAL_FORM_SOLVERS:  # another solver (a subclass may override solve): its own path
            cmd = self.command_general(terms, F)
            return cmd.motor_torques, cmd.status
        laws = self.laws
        buf = np.empty(Q_SIZE)
        lim = self.limits
        if laws.qp_prepare(packed, F, self.ratios, lim, self.weights, TIE_BREAK, TARGET_CAP, buf):
            cmd = self.command_general(terms, F)
            return cmd.motor_torques, cmd.status
        res = self.qp.solve_normal(buf[Q_PX:Q_Q], buf[Q_Q:Q_L], buf[Q_L:Q_U], buf[Q_U:Q_LO])
        return self.saturated_outcome(res, buf, terms, F)

    def saturated_outcome(self, res: QPResult, buf: Vector, terms: HandleTerms, F: Vector
                          ) -> tuple[Vector, RenderStatus]:
        """The motor torques (4,) [N m] and status of :meth:`render_saturated` once its box QP (``buf``) was solved.

        ``res`` the solver's result for the problem :func:`~nhh_pin.control.wrench_laws.qp_prepare`
        formed in ``buf``; OSQP's solution if it solved, else the better fallback (:meth:`qp_outcome`).
        """
        tau = np.empty(4)
        lim = self.limits
        if res.solved and self.laws.qp_finish(res.x, buf, lim, tau):
            return tau, "qp"
        b = self.budget(terms, F)
        x, status = self.qp_outcome(res, buf[Q_A:Q_T].reshape(4, 4), buf[Q_T:Q_SIZE].copy(), b)
        return np.minimum(np.maximum(b.gravity_motor + x, -lim), lim), status

    def _render_compiled(self, ct: CompiledTerms, q: ArrayLike, F: Vector, gravity: bool, check_closure: bool
                         ) -> tuple[RenderCommand, Vector | None]:
        """:meth:`command` of :meth:`terms` on the compiled path: the command and the packed terms (None if singular)."""
        self.check_device()
        dtype = input_dtype(q) if check_closure else None
        qv = as_vector(q, self._nq, "q")
        code, out = ct.evaluate(qv, gravity)
        if dtype is not None:
            verify_closure(self._chain, qv, dtype, float(out[O_RES]))
        if code or not out[O_INDEX] >= SINGULAR_INDEX:
            return RenderCommand(np.zeros(4), "singular"), None
        cmd = self.command_packed(out, kernel_array(F))  # HandleTerms built only on the rare paths that need them
        return cmd, (None if cmd.status == "singular" else out)

    def result(self, terms: HandleTerms | None, F: ArrayLike, command: RenderCommand | None = None) -> WrenchResult:
        """The full :class:`WrenchResult` for ``F`` (6,) [N, N m] given the pose's terms.

        ``command``, if given, is the rendering already computed for them (:meth:`command`'s result).
        """
        F = as_vector(F, 6, "F")
        cmd = self.command(terms, F) if command is None else command
        if terms is None:
            return self._singular_result()
        try:
            Jt_inv = np.linalg.inv(terms.Jt)
        except np.linalg.LinAlgError:
            return self._singular_result()
        b = self.budget(terms, F)
        tau_m = cmd.motor_torques
        efforts = tau_m * self.ratios
        with np.errstate(over="ignore", invalid="ignore"):
            tau_w = b.tau_w * b.scale
            wanted_task = Jt_inv.T @ tau_w
            applied = efforts - terms.tau_g  # what reaches the hand
            rendered_task = Jt_inv.T @ applied
            err = self.weights * (rendered_task - wanted_task)
            J_h = terms.J_h
            try:
                rendered = F + J_h @ np.linalg.lstsq(J_h.T @ J_h, applied - tau_w, rcond=None)[0]
            except np.linalg.LinAlgError as exc:  # only at a q far from any assembly (check_closure=False)
                raise SingularConfigurationError(f"the rendering report cannot be formed at this q ({exc}): is q "
                                                 "assembled? (check_closure=True checks it)") from exc
            residual = float(np.sqrt(np.sum(err * err)))
        return WrenchResult(motor_torques=tau_m, joint_efforts=efforts, wanted_task=wanted_task,
                            rendered_task=rendered_task, rendered=rendered, gravity_motor=b.gravity_motor,
                            saturated=np.abs(tau_m) >= self.limits * (1 - 1e-9), residual=residual,
                            status=cmd.status)

    @staticmethod
    def _singular_result() -> WrenchResult:
        z = np.zeros(4)
        return WrenchResult(motor_torques=z, joint_efforts=z.copy(), wanted_task=z.copy(), rendered_task=z.copy(),
                            rendered=np.zeros(6), gravity_motor=z.copy(), saturated=np.zeros(4, bool),
                            residual=float("inf"), status="singular")

    def torques(self, q: ArrayLike, F: ArrayLike, gravity: bool = True, check_closure: bool = False) -> Vector:
        """Motor torques (4,) [N m] applying ``F`` (6,) [N, N m] at the assembled ``q`` (fast path).

        Raises
        ------
        InputError
            Bad ``q`` or ``F``.
        ClosureViolation
            ``check_closure`` and ``q`` does not close the loops within its own precision.
        DeviceChangedError
            The device changed since the renderer was built.
        """
        F = as_vector(F, 6, "F")
        ct = self.compiled
        if ct is None:
            return self.command(self.terms(q, gravity, check_closure), F).motor_torques
        return self._render_compiled(ct, q, F, gravity, check_closure)[0].motor_torques

    def solve(self, q: ArrayLike, F: ArrayLike, gravity: bool = True, check_closure: bool = False) -> WrenchResult:
        """Motor torques and the rendering report (:class:`WrenchResult`) for ``F`` at ``q``.

        The same motor torques as :meth:`torques` (same arguments, same errors).
        """
        F = as_vector(F, 6, "F")
        ct = self.compiled
        if ct is None:
            return self.result(self.terms(q, gravity, check_closure), F)
        cmd, out = self._render_compiled(ct, q, F, gravity, check_closure)
        return self.result(None if out is None else ct.unpack(out), F, cmd)


def _convenience_renderer(device: Device) -> WrenchRenderer:
    """The calling thread's renderer of ``device`` in the per-process cache (:mod:`nhh_pin.control.cache`).

    Built on first use (``limit="nominal"``), rebuilt when the device changed
    (:meth:`WrenchRenderer.device_changed`). It sees the device through a weak proxy: the caller
    must hold the device for as long as it uses the renderer (the convenience calls do).
    """
    return per_device(device, "wrench_renderer", WrenchRenderer, lambda r: r.device_changed() is not None)


def torques_for_wrench(q: ArrayLike, F: ArrayLike, device: Device | None = None, gravity: bool = True,
                       check_closure: bool = True) -> Vector:
    """Motor torques (4,) [N m] that apply the wrench ``F`` on the hand at the assembled ``q``.

    Parameters
    ----------
    q : numpy.ndarray
        Assembled configuration (14,) of ``device`` (checked against its closures by default).
    F : array_like
        Wrench (6,) ``[fx, fy, fz, mx, my, mz]`` [N, N m] on the hand, at the handle centre in
        base-frame axes (``LOCAL_WORLD_ALIGNED``).
    device : Device, optional
        The device; default the paper-design :class:`~nhh_pin.Device`, built once per process.
    gravity : bool
        Add the gravity compensation.
    check_closure : bool
        Check that ``q`` closes the loops of ``device`` within its own precision (a ``q`` of
        another design fails; one rounded to float32 and passed as float32 is accepted:
        :mod:`nhh_pin.model.closure_check`).

    Raises
    ------
    InputError
        Bad ``q``, ``F`` or ``device``.
    ClosureViolation
        ``check_closure`` and ``q`` is misassembled.

    Notes
    -----
    Fast enough for a haptic loop: the renderer (its persistent OSQP workspace and compiled
    terms) is kept in a per-process cache, one per device and thread, holding the devices weakly
    (:mod:`nhh_pin.control.cache`; :func:`nhh_pin.clear_caches` empties it). If the device's
    transmission is replaced, the next call builds a new renderer with its new limits. The model's
    constants other than gravity are read when the renderer is built (:attr:`~nhh_pin.Device.model`).
    """
    dev = default_device() if device is None else device  # held for the call: the cache holds it weakly
    return _convenience_renderer(dev).torques(q, F, gravity, check_closure)


def solve_wrench(q: ArrayLike, F: ArrayLike, device: Device | None = None, gravity: bool = True,
                 check_closure: bool = True) -> WrenchResult:
    """Like :func:`torques_for_wrench`, returning the full :class:`WrenchResult` (the same motor torques)."""
    dev = default_device() if device is None else device
    return _convenience_renderer(dev).solve(q, F, gravity, check_closure)
