"""Offline comparisons of the wrench renderer.

The QP against the simple strategies it replaces, and against the same QP built from scratch through
``qpsolvers`` (the slow general path).
"""

from __future__ import annotations

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from ..control.wrench import WrenchRenderer, uniform_scaling
from ..errors import SingularConfigurationError
from ..model import HandleTerms

__all__ = ["alternatives", "reference_qp"]

Array = NDArray[np.float64]


def _terms(renderer: WrenchRenderer, q: Array, gravity: bool) -> HandleTerms:
    terms = renderer.terms(q, gravity)
    if terms is None:
        raise SingularConfigurationError("singular pose: no wrench can be rendered here")
    return terms


def alternatives(renderer: WrenchRenderer, q: Array, F: Array, gravity: bool = True) -> dict[str, float | str]:
    """Weighted task errors [N] at ``q`` of the QP and of per-motor clipping and uniform scaling.

    Clipping and scaling act on the unsaturated wrench torques after the same gravity
    compensation. Returns ``{"qp", "clipping", "scaling"}`` [N] and the QP's ``"status"``.
    """
    terms = _terms(renderer, q, gravity)
    b = renderer.budget(terms, np.asarray(F, dtype=float))
    Jt_inv = np.linalg.inv(terms.Jt)

    def error(x: Array) -> float:
        return float(np.linalg.norm(renderer.weights * (Jt_inv.T @ (x * renderer.ratios - b.tau_w))))

    res = renderer.result(terms, F)
    return {"qp": res.residual, "clipping": error(np.clip(b.x_u, b.lower, b.upper)),
            "scaling": error(uniform_scaling(b.x_u, b.lower, b.upper)), "status": res.status}


def reference_qp(renderer: WrenchRenderer, q: Array, F: Array, gravity: bool = True) -> Array:
    """Motor torques (4,) [N m] from the renderer's box QP solved from scratch by ``qpsolvers`` (OSQP)."""
    terms = _terms(renderer, q, gravity)
    b = renderer.budget(terms, np.asarray(F, dtype=float))
    Jt_inv = np.linalg.inv(terms.Jt)
    A = (renderer.weights[:, None] * Jt_inv.T) * renderer.ratios
    target = renderer.weights * (Jt_inv.T @ b.tau_w)
    x = qpsolvers.solve_qp(A.T @ A, -(A.T @ target), lb=b.lower, ub=b.upper, solver="osqp", eps_abs=1e-10,
                           eps_rel=1e-10, max_iter=20000, verbose=False)
    if x is None:
        x = uniform_scaling(b.x_u, b.lower, b.upper)
    return np.clip(b.gravity_motor + x, -renderer.limits, renderer.limits)
