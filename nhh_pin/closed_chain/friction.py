"""Sub-stepped simulation of a closed chain with joint friction and locked joints.

**Friction model.** Each tree joint ``j`` (velocity ``w_j`` [rad/s or m/s]) carries viscous friction
``-b_j w_j`` and a *regularised* Coulomb friction ``-c_j tanh(w_j / v_j)`` [N m or N]. There is no
separate break-away level (static = kinetic = ``c_j``): below ``c_j`` a joint does not stand exactly
still but creeps at ``v_j atanh(load / c_j)``, at most ~ ``2 v_j`` up to 96 % of ``c_j`` (the default
``v_j`` of the twin, 1e-4 rad/s, is a quarter of an encoder count per second at a revolute motor).

**Integration.** In actuated coordinates ``u = qa_dot`` (``v = S u``), each sub-step ``h`` is a
semi-implicit Euler step whose friction is implicit (backward Euler), so that the sign change of the
friction does not chatter whatever its slope ``c / v``:

1. the smooth part: the tree acceleration ``a`` under the held efforts, gravity and inertia, without
   friction (``constraintDynamics``), gives ``u_free = u + h a_act``;
2. the friction: ``u+`` minimises the strictly convex, smooth function
   ``1/2 (u - u_free)^T M_a (u - u_free) + h sum_j [c_j v_j log cosh(w_j / v_j) + b_j w_j^2 / 2]``
   with ``w = S u`` and ``M_a = S^T M S``: its stationarity is exactly
   ``M_a (u+ - u_free) = h S^T f_friction(S u+)``. Newton's method with a backtracking line search
   (quadratic convergence, checked);
3. locked joints (a jammed joint) keep ``u_k = 0``: the minimisation runs on the other coordinates
   (the impulse the lock needs is what the inertia metric gives: an inelastic stop);
4. the configuration advances by ``h S u+`` (``pinocchio.integrate``), the passive joints are
   re-assembled and the velocity projected (``v = S(q) u+``), as in :mod:`~nhh_pin.closed_chain.simulation`;
5. **end stops** (``stops``: each actuated coordinate's range, infinite for none): an actuated joint whose
   sub-step would carry it past its stop, moving outwards, is locked for the sub-step (3.: the impulse of
   an inelastic stop, the other joints' rates through the inertia metric) and put on the stop (a position
   correction of at most ``h |u|``, re-assembled); a joint on its stop stays locked while the sub-step would
   carry it outwards, and leaves it as soon as it would move inwards. Repeated (at most ``na`` times) while
   a lock makes another joint cross its stop.

First order in ``h``: the tests halve ``h`` and check that a released trajectory changes by < 1 %.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..errors import ConvergenceError, InputError
from ..validation import as_positive, as_vector
from .assembly import Assembler
from .dynamics import ClosedChainDynamics
from .state import ChainState

__all__ = ["FrictionIntegrator", "JointFriction", "friction_arrays", "implicit_friction"]

Vector = NDArray[np.float64]
#: ``external(s, q, v) -> actuated efforts (na,)``, ``s`` [s] the sub-step's start after the step's: efforts
#: re-evaluated at every sub-step (a hand, a fixture)
ExternalEfforts = Callable[[float, Vector, Vector], Vector]
_LOG2 = float(np.log(2.0))
#: compiled (cached) like the loop's laws; NUMBA_DISABLE_JIT=1 leaves the functions as they are
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@dataclass(frozen=True, eq=False)
class JointFriction:
    """Friction of every tree joint, per velocity index (nv,).

    Attributes
    ----------
    coulomb : numpy.ndarray
        Coulomb level ``c`` [N m or N] (>= 0).
    viscous : numpy.ndarray
        Viscous coefficient ``b`` [N m s/rad or N s/m] (>= 0).
    stiction_velocity : numpy.ndarray
        Regularisation velocity ``v`` [rad/s or m/s] (> 0).
    """

    coulomb: Vector
    viscous: Vector
    stiction_velocity: Vector

    @classmethod
    def none(cls, nv: int) -> JointFriction:
        """No friction on ``nv`` velocities."""
        return cls(np.zeros(nv), np.zeros(nv), np.ones(nv))

    def check(self, nv: int) -> None:
        """Raise :class:`~nhh_pin.errors.InputError` unless the arrays are (nv,), finite, levels >= 0, velocities > 0."""
        for name in ("coulomb", "viscous", "stiction_velocity"):
            a = as_vector(getattr(self, name), nv, f"JointFriction.{name}")
            if np.any(a < 0) or (name == "stiction_velocity" and np.any(a <= 0)):
                bound = "> 0" if name == "stiction_velocity" else ">= 0"
                raise InputError(f"JointFriction.{name}: expected values {bound}, got {a.tolist()}")

    def efforts(self, w: Vector) -> Vector:
        """Friction efforts (nv,) [N m or N] on the joints at joint velocities ``w`` (nv,)."""
        return -(self.coulomb * np.tanh(w / self.stiction_velocity) + self.viscous * w)


def friction_arrays(friction: object, nv: int, names: tuple[str, ...] = ("coulomb", "viscous")
                    ) -> tuple[Vector, ...]:
    """The per-joint arrays ``names`` (nv,) of a friction, checked finite and >= 0.

    Any object that has them: a :class:`JointFriction`, a twin's draw, an identified model. By default
    ``(coulomb, viscous)`` [N m or N, N m s/rad or N s/m].

    Raises
    ------
    InputError
        An array missing, of another size, negative or not finite.
    """
    values = [getattr(friction, name, None) for name in names]
    try:
        if any(v is None for v in values):
            raise TypeError("missing")
        arrays = tuple(np.asarray(v, dtype=np.float64) for v in values)
    except (TypeError, ValueError) as exc:
        raise InputError(f"friction: expected {' and '.join(names)} arrays per tree joint, got {friction!r}") from exc
    for name, a in zip(names, arrays, strict=True):
        if a.shape != (nv,) or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise InputError(f"friction.{name}: expected {nv} finite values >= 0 per tree joint, got {a.tolist()}")
    return arrays


class FrictionIntegrator:
    """One cycle at a time in ``substeps`` sub-steps, with friction and locks (module docstring).

    Parameters
    ----------
    dyn : ClosedChainDynamics
        The (plant's) dynamics.
    friction : JointFriction
        Per tree velocity index.
    substeps : int
        Sub-steps per :meth:`step`.
    stops : tuple of two array_like, optional
        The end stops ``(lower, upper)`` (na,) of the actuated coordinates [rad, m] (``-inf``/``inf``: none;
        None: no stops).
    """

    def __init__(self, dyn: ClosedChainDynamics, friction: JointFriction, substeps: int = 4,
                 stops: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise InputError(f"substeps: expected an integer >= 1, got {substeps!r}")
        friction.check(dyn.model.nv)
        na = dyn.chain.actuated_v.size
        self._stops: tuple[Vector, Vector] | None = None
        if stops is not None:
            if not (isinstance(stops, tuple) and len(stops) == 2):
                raise InputError(f"stops: expected (lower, upper), each {na} values [rad, m], got {stops!r}")
            lo, hi = (np.array(x, dtype=float).reshape(-1) for x in stops)
            if lo.shape != (na,) or hi.shape != (na,) or np.isnan(lo).any() or np.isnan(hi).any() or not (lo < hi).all():
                raise InputError(f"stops: expected lower < upper, each {na} values (infinite: no stop), got "
                                 f"{lo.tolist()}, {hi.tolist()}")
            self._stops = (lo, hi)
        self.dyn = dyn
        self.friction = friction
        self.substeps = int(substeps)
        self._assembler = Assembler(dyn.chain)
        self._state = ChainState(dyn.chain)
        self._act = dyn.chain.actuated_v
        #: the most Newton iterations a friction solve of the last :meth:`step` took
        self.iterations = 0
        self._last: tuple[Vector | None, Vector] = (None, np.zeros((0, 0)))  # the velocity map at the last step's end

    def step(self, q: Vector, v: Vector, tau_a: ArrayLike, dt: float, external: ExternalEfforts | None = None,
             locked: tuple[int, ...] = ()) -> tuple[Vector, Vector]:
        """``(q, v)`` after ``dt`` [s] under the actuated efforts ``tau_a`` (na,) [N m, N] held, plus ``external``.

        ``locked``: actuated coordinates (indices into ``qa``, 0 to na - 1) held still (a jammed joint).
        ``external(s, q, v)`` is called at the start of every sub-step, ``s`` [s] after the step's start.

        Raises
        ------
        ConvergenceError
            The constrained dynamics or the friction's Newton iterations did not converge.
        InputError
            A bad ``tau_a``, ``dt`` or ``locked``.
        """
        tau_a = as_vector(tau_a, self._act.size, "tau_a")
        dt = as_positive(dt, "dt", "s")
        na = self._act.size
        if not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) and 0 <= k < na for k in locked):
            raise InputError(f"locked: expected actuated indices in [0, {na - 1}], got {locked!r}")
        free = np.ones(na, dtype=bool)
        free[np.asarray(locked, dtype=int)] = False
        h = float(dt) / self.substeps
        self.iterations = 0
        for k in range(self.substeps):
            q, v = self._substep(q, v, tau_a if external is None else tau_a + external(k * h, q, v), h, free)
        return q, v

    def _substep(self, q: Vector, v: Vector, tau_a: Vector, h: float, free: NDArray[np.bool_]) -> tuple[Vector, Vector]:
        dyn, act = self.dyn, self._act
        a = dyn.forward(q, v, tau_a)
        last_q, last_S = self._last
        S = last_S if last_q is not None and np.array_equal(last_q, q) else self._state.update(q).velocity_map.copy()
        M_a = S.T @ dyn.mass_matrix(q) @ S
        u_free = v[act] + h * a[act]
        u_new = self._implicit_friction(M_a, S, u_free, v[act] * free, h, free)
        on_stop = None
        if self._stops is not None:
            u_new, on_stop = self._end_stops(q[dyn.chain.actuated_q], M_a, S, u_free, u_new, h, free)
        q = pin.integrate(dyn.model, q, h * (S @ u_new))
        if on_stop is not None:
            qa = q[dyn.chain.actuated_q]
            q[dyn.chain.actuated_q] = np.where(np.isnan(on_stop), qa, on_stop)
        if dyn.chain.rows.size:
            q = self._assembler.assemble(q[dyn.chain.actuated_q], q, limit_tol=np.inf)
        S = self._state.update(q).velocity_map.copy()
        self._last = (q.copy(), S)  # the next sub-step starts here
        return q, S @ u_new

    def _end_stops(self, qa: Vector, M_a: Vector, S: Vector, u_free: Vector, u_new: Vector, h: float,
                   free: NDArray[np.bool_]) -> tuple[Vector, Vector | None]:
        """The sub-step's rates with the joints that would cross their stop locked, and where each stopped joint goes.

        Returns ``(u, on_stop)``: ``on_stop`` (na,) the stop a locked joint is put on (NaN for the others), or
        None when no joint reaches a stop.
        """
        assert self._stops is not None
        lo, hi = self._stops
        stopped = np.zeros(free.size, dtype=bool)
        on_stop = np.full(free.size, np.nan)
        for _ in range(free.size):
            ahead = qa + h * u_new
            up, down = (ahead >= hi) & (u_new > 0), (ahead <= lo) & (u_new < 0)
            hit = free & ~stopped & (up | down)
            if not hit.any():
                break
            stopped |= hit
            on_stop[hit & up], on_stop[hit & down] = hi[hit & up], lo[hit & down]
            u_new = self._implicit_friction(M_a, S, u_free, u_new * ~stopped, h, free & ~stopped)
        return u_new, (on_stop if stopped.any() else None)

    def _implicit_friction(self, M_a: Vector, S: Vector, u_free: Vector, u0: Vector, h: float,
                           free: NDArray[np.bool_]) -> Vector:
        """The minimiser of the sub-step's function (module docstring) over the free coordinates (compiled Newton)."""
        fr = self.friction
        u, it = implicit_friction(M_a, S, u_free, u0, free, h * fr.coulomb, h * fr.viscous, fr.stiction_velocity)
        if it < 0 or not np.all(np.isfinite(u)):
            raise ConvergenceError(f"the implicit friction step did not converge (Newton, {-it} iterations, "
                                   f"u_free = {u_free.tolist()})")
        self.iterations = max(self.iterations, it)
        return u


def _log_cosh_sum(w: Vector, c: Vector, b: Vector, vs: Vector) -> float:
    """``sum_j c_j v_j log cosh(w_j / v_j) + b_j w_j^2 / 2`` (overflow-free)."""
    total = 0.0
    for j in range(w.size):
        a = abs(w[j] / vs[j])
        total += c[j] * vs[j] * (a + math.log1p(math.exp(-2.0 * a)) - _LOG2) + 0.5 * b[j] * w[j] * w[j]
    return total


def _cholesky_solve(H: Vector, g: Vector) -> Vector:
    """``H^-1 g`` for a small symmetric positive definite ``H`` (in place of LAPACK, for the compiled code)."""
    n = g.size
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            acc = H[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = math.sqrt(acc) if i == j else acc / L[j, j]
    y = np.zeros(n)
    for i in range(n):
        acc = g[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * x[k]
        x[i] = acc / L[i, i]
    return x


#: Newton iterations of a friction solve at most (the crossing of a friction kink is slow: ~60 iterations seen).
_MAX_NEWTON = 200


def implicit_friction(M_a: Vector, S: Vector, u_free: Vector, u0: Vector, free: NDArray[np.bool_], c: Vector,
                      b: Vector, vs: Vector) -> tuple[Vector, int]:
    """``(u+, iterations)``: the minimiser over the free coordinates of the sub-step's function (module docstring).

    ``c = h coulomb``, ``b = h viscous`` (nv,) [N m s, N m s^2/rad], ``vs`` (nv,), ``S`` (nv, na), ``M_a``
    (na, na); the locked coordinates (``free`` False) stay 0. Newton's method with a backtracking line
    search from ``u0``, converged when the full Newton step is below the tolerance (a step the line search
    shortened is never taken for convergence), or, without that step, when the gradient is within its own
    round-off (64 eps of its terms' magnitudes) and the step is below 1e3 times the tolerance: near a singularity
    the metric's condition reaches ~1e8 and the step's round-off ~1e-9, above the step tolerance (recorded without
    friction; with friction on such a metric the line search's slack, the function value's round-off, can still
    stall it, and the solve then fails as before, a ConvergenceError); the iterations negated if it did not
    converge in ``_MAX_NEWTON`` (200: a step that carries several joints across their friction's kink can take
    ~60, knee design, twin seed 3).
    """
    idx = np.nonzero(free)[0]
    k = idx.size
    u = np.zeros(u_free.size)
    if k == 0:
        return u, 1
    A = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            A[i, j] = M_a[idx[i], idx[j]]
    G = np.empty((S.shape[0], k))
    for j in range(k):
        G[:, j] = S[:, idx[j]]
    r = M_a @ u_free  # the gradient of the quadratic part is A x - P^T M_a u_free
    rhs = np.empty(k)
    for i in range(k):
        rhs[i] = r[idx[i]]
    const = 0.5 * (u_free @ r)
    x = np.empty(k)
    for i in range(k):
        x[i] = u0[idx[i]]
    w = G @ x
    phi = 0.5 * (x @ (A @ x)) - x @ rhs + const + _log_cosh_sum(w, c, b, vs)
    scale = 1e-12 + 1e-9 * np.max(np.abs(u_free)) if u_free.size else 1e-12
    for it in range(1, _MAX_NEWTON + 1):
        t = np.tanh(w / vs)
        f = c * t + b * w
        grad = A @ x - rhs + G.T @ f
        H = A + (G.T * (c / vs * (1.0 - t * t) + b)) @ G
        dx = -_cholesky_solve(H, grad)
        step_size = np.max(np.abs(dx))
        if step_size <= scale:  # the full Newton step is below the tolerance: converged
            x = x + dx
            for i in range(k):
                u[idx[i]] = x[i]
            return u, it
        # the gradient within its round-off and the step small: the step is noise (an ill-conditioned metric near
        # a singularity), x is as good as the arithmetic allows
        if step_size <= 1e3 * scale:  # (the floor costs three products: only for a small step)
            floor = 64.0 * 2.220446049250313e-16 * (np.abs(A) @ np.abs(x) + np.abs(rhs) + np.abs(G.T) @ np.abs(f))
            if np.all(np.abs(grad) <= floor):
                for i in range(k):
                    u[idx[i]] = x[i]
                return u, it
        slope = grad @ dx
        slack = 1e-13 * (abs(phi) + abs(const))  # the round-off of the function's value
        step = 1.0
        for _ in range(40):  # backtracking (Armijo): the function is strictly convex
            xn = x + step * dx
            wn = G @ xn
            phin = 0.5 * (xn @ (A @ xn)) - xn @ rhs + const + _log_cosh_sum(wn, c, b, vs)
            if phin <= phi + 1e-4 * step * slope + slack:
                break
            step *= 0.5
        x, w, phi = xn, wn, phin
    for i in range(k):
        u[idx[i]] = x[i]
    return u, -_MAX_NEWTON


_log_cosh_sum = _jit(_log_cosh_sum)
_cholesky_solve = _jit(_cholesky_solve)
implicit_friction = _jit(implicit_friction)
