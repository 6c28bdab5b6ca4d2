"""The closure check of a configuration handed to the public API, with a tolerance that fits its input.

A configuration ``q`` computed by this library (``ik``, ``fk``) closes the loops to about 1e-12. One
that has been stored or sent at a lower precision does not: rounded to float32 (24-bit mantissa), an
assembled ``q`` has a closure residual of a few 1e-8 m. Such an input is still the assembled pose to
its own precision, and is accepted; a residual that rounding cannot explain is a misassembly (a ``q``
of another design, a joint value lost or mistyped) and is refused.

The tolerance: :data:`CLOSURE_TOL` (1e-9 [m or rad]) plus a worst-case bound of the first-order
effect of rounding every entry of ``q`` to the input's precision, ``eps * max_i sum_j |J_ij| |q_j|``
with ``J`` the closure Jacobian and ``eps`` the machine epsilon of the input's dtype (twice the unit
round-off, and every rounding error taken with the same sign: typical rounding residuals are a tenth of
it or less). For float64 input that is 1e-9; for float32 input a few 1e-7 at the nHH's poses, so a
float32 ``q`` with a joint a few 1e-6 rad off is accepted too: that is its precision. Residuals of
:data:`MISASSEMBLY` (1e-5) and more are refused whatever the input's dtype. Inputs of less than
float32's precision (float16) are refused as an :class:`~nhh_pin.errors.InputError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..closed_chain import ChainState, ClosedChain
from ..errors import ClosureViolation, InputError

__all__ = ["CLOSURE_TOL", "MISASSEMBLY", "closure_tolerance", "input_dtype", "verify_closure"]

Vector = NDArray[np.float64]

#: Largest closure residual [m, rad] accepted for a float64 ``q``.
CLOSURE_TOL = 1e-9
#: A closure residual [m, rad] from which ``q`` is refused whatever its precision.
MISASSEMBLY = 1e-5
_FLOAT32_EPS = float(np.finfo(np.float32).eps)


def input_dtype(value: Any) -> np.dtype[Any]:
    """The precision ``value`` arrived in: its dtype if it is a floating-point array, float64 otherwise.

    Python floats, lists of them and integer arrays carry float64 precision (or are exact).

    Raises
    ------
    InputError
        A floating-point array of less precision than float32.
    """
    dtype = getattr(value, "dtype", None)
    if dtype is None or not isinstance(dtype, np.dtype) or dtype.kind != "f":
        return np.dtype(np.float64)
    if float(np.finfo(dtype).eps) > _FLOAT32_EPS:
        raise InputError(f"q: expected float32 or float64 values, got {dtype.name} (machine epsilon "
                         f"{float(np.finfo(dtype).eps):.1e}: too coarse for a configuration)")
    return dtype


def closure_tolerance(state: ChainState, dtype: np.dtype[Any]) -> float:
    """The largest closure residual [m or rad] that rounding ``state.q`` to ``dtype`` can explain.

    ``state`` is the chain's state at the configuration; see the module docstring for the bound.
    """
    eps = float(np.finfo(dtype).eps)
    if eps <= float(np.finfo(np.float64).eps):
        return CLOSURE_TOL
    J = state.closure_jacobian
    if not J.size:
        return CLOSURE_TOL
    q = np.abs(state.q)
    spread = float(np.max(np.abs(J) @ q[:J.shape[1]])) if J.shape[1] == q.size else float(np.abs(J).sum(axis=1).max()
                                                                                        * q.max())
    return CLOSURE_TOL + eps * spread


def verify_closure(chain: ClosedChain, q: Vector, dtype: np.dtype[Any], residual: float) -> None:
    """Accept ``q`` (nq,) whose largest closure residual is ``residual`` [m or rad], or raise.

    Below :data:`CLOSURE_TOL` it is accepted at once; otherwise a new state of ``chain`` at ``q``
    (never a shared one: this runs in any thread) bounds what rounding to ``dtype`` (the precision
    ``q`` arrived in, :func:`input_dtype`) can explain.

    Raises
    ------
    ClosureViolation
        A residual beyond that bound, or of :data:`MISASSEMBLY` and more: the message gives the
        residual, the tolerance and the dtype it was computed for, and says that ``q`` is
        misassembled rather than rounded.
    """
    if residual <= CLOSURE_TOL:
        return
    state = ChainState(chain, q)
    tol = closure_tolerance(state, dtype)
    if residual <= tol and residual < MISASSEMBLY:
        return
    name = dtype.name
    if residual >= MISASSEMBLY:
        why = f"{MISASSEMBLY:.0e} and more is a misassembly whatever the input's precision"
    else:
        why = f"more than rounding a {name} q can explain (tolerance {tol:.1e})"
    hint = ""
    if name == "float64" and residual < MISASSEMBLY:
        tol32 = closure_tolerance(state, np.dtype(np.float32))
        if residual <= tol32:
            hint = (f"; if q was stored at float32 precision on its way here, pass it as a float32 array (rounding to "
                    f"float32 explains up to {tol32:.1e} here)")
    raise ClosureViolation(f"q does not satisfy the loop closures of this design: residual {residual:.3e} [m or rad], "
                           f"{why}: a misassembled q (assemble it with fk or ik of this device){hint}",
                           residual=residual)
