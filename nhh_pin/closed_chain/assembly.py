"""Assembly of a closed chain: the passive joints for given actuated ones, by Newton with continuation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import AssemblyError, SingularConfigurationError
from .closures import ClosedChain
from .state import ChainState

__all__ = ["Assembler"]

Vector = NDArray[np.float64]


@dataclass
class _InverseCache:
    """A passive-Jacobian inverse and the configuration it was computed at (Newton's chord steps)."""

    q: Vector
    inverse: Vector
    passive_rate: Vector  # inverse @ J_actuated: dv_passive = -passive_rate dqa


class Assembler:
    """Newton assembly of a :class:`ClosedChain` (build once, call :meth:`assemble` often).

    It owns a :class:`ChainState` as its work space and the last Jacobian inverse, reused as a
    predictor and for chord steps by the next solve when the configuration is within
    :attr:`jacobian_reuse` of it.

    Parameters
    ----------
    chain : ClosedChain
        The chain to assemble.
    jacobian_reuse : float
        Largest configuration change [rad, m] over which a cached Jacobian inverse is reused.
    """

    def __init__(self, chain: ClosedChain, jacobian_reuse: float = 0.02) -> None:
        self.chain = chain
        self.jacobian_reuse = float(jacobian_reuse)
        self._state = ChainState(chain)
        self._cache: _InverseCache | None = None

    def _newton(self, q: Vector, qa: Vector, tol: float, max_iter: int) -> tuple[Vector, float, bool]:
        """Newton on the passive joints from ``q`` with the actuated joints set to ``qa``.

        Returns ``(q, residual 2-norm, converged)``; ``q`` is a new array.
        """
        chain = self.chain
        model, pas = chain.model, chain.passive_v
        q = np.array(q, dtype=float)
        dqa = qa - q[chain.actuated_q]
        inverse = None
        cache = self._cache
        if cache is not None and np.abs(cache.q - q).max() < self.jacobian_reuse:
            inverse = cache.inverse
            dv = np.zeros(model.nv)
            dv[pas] = -(cache.passive_rate @ dqa)
            q = pin.integrate(model, q, dv)
        q[chain.actuated_q] = qa
        tol2 = tol * tol
        prev2 = math.inf
        fresh = False
        err2 = math.inf
        state = self._state
        for it in range(max_iter + 1):
            state.update(q)
            r = state.closure_residual
            err2 = float(r @ r)
            if err2 < tol2:
                return q, math.sqrt(err2), True
            if it == max_iter or (fresh and err2 > 4.0 * prev2):
                break
            if inverse is None or err2 > 2.5e-3 * prev2:  # first step, or contracting slowly: refresh
                try:
                    inverse = state.passive_inverse
                except SingularConfigurationError:
                    break
                self._cache = _InverseCache(q.copy(), inverse, inverse @ state.actuated_jacobian)
                fresh = True
            prev2 = err2
            dv = np.zeros(model.nv)
            dv[pas] = -(inverse @ r)
            q = pin.integrate(model, q, dv)
            chain.counters.newton_iterations += 1
        return q, math.sqrt(err2), False

    def assemble(self, qa: Vector, q_guess: Vector, tol: float = 1e-11, max_iter: int = 15,
                 max_actuated_step: float = 0.1, max_depth: int = 12, limit_tol: float = 1e-9) -> Vector:
        """A configuration with actuated joints ``qa`` that satisfies the closures.

        Newton on the passive joints from ``q_guess`` (2-norm of the residual below ``tol``
        [m, rad]). If the actuated change from ``q_guess`` exceeds ``max_actuated_step``
        [rad or m], or Newton fails, the change is split and followed by continuation from
        ``q_guess``, so that the solution stays on the branch (assembly mode) of the guess.

        Parameters
        ----------
        qa : numpy.ndarray
            Actuated values (na,) [rad or m], in the chain's actuated order.
        q_guess : numpy.ndarray
            A nearby configuration (nq,) on the wanted assembly mode.
        tol : float
            Newton tolerance on the residual's 2-norm [m, rad].
        max_iter : int
            Newton iterations per solve.
        max_actuated_step : float
            Continuation step [rad or m].
        max_depth : int
            How often the continuation may refine its steps.
        limit_tol : float
            Tolerance on the joint limits [rad or m]; ``numpy.inf`` disables the check.

        Returns
        -------
        numpy.ndarray
            The assembled configuration (nq,), a new array.

        Raises
        ------
        AssemblyError
            No assembly (out of reach or singular), or the result leaves the joint limits,
            which means another assembly mode was reached; carries the residual.
        """
        chain = self.chain
        qa = np.asarray(qa, dtype=float)
        q = np.asarray(q_guess, dtype=float)
        delta = qa - q[chain.actuated_q]
        span = float(np.abs(delta).max()) if delta.size else 0.0
        ok = False
        sol, err = q, math.inf
        if span <= max_actuated_step:
            sol, err, ok = self._newton(q, qa, tol, max_iter)
        if not ok:
            sol, err = self._continuation(q, qa, tol, max_iter, max_actuated_step, max_depth)
        out = (sol < chain.lower - limit_tol) | (sol > chain.upper + limit_tol)
        if out.any():
            names = sorted({chain.joint_name_of_q(int(i)) for i in np.flatnonzero(out)})
            raise AssemblyError(f"assembled configuration leaves the joint limits of {names}: another assembly "
                                "mode was reached or the pose is outside the modelled range", residual=err)
        return sol

    def _continuation(self, q: Vector, qa: Vector, tol: float, max_iter: int, max_actuated_step: float,
                      max_depth: int) -> tuple[Vector, float]:
        """Follow the straight actuated path from ``q`` to ``qa`` in steps, halving them on failure."""
        act = self.chain.actuated_q
        qa0 = q[act].copy()
        delta = qa - qa0
        n = max(2, int(np.ceil(np.abs(delta).max() / max_actuated_step))) if delta.size else 1
        depth, s, err = 0, 0, math.inf
        while s < n:
            target = qa if s + 1 == n else qa0 + delta * ((s + 1) / n)
            sol, err, ok = self._newton(q, target, tol, max_iter)
            if ok:
                q, s = sol, s + 1
                continue
            depth += 1
            if depth > max_depth:
                raise AssemblyError(f"closed chain does not assemble at qa = {np.round(qa, 6).tolist()}: "
                                    f"closure residual {err:.3e} after continuation (out of reach or singular)",
                                    residual=err)
            qa0 = q[act].copy()  # refine the remaining path: twice as many steps
            delta = qa - qa0
            n, s = 2 * max(1, n - s), 0
        return q, err
