"""Exact force capability of the device at a pose: the facets of its wrench zonotope.

The motors' torques lie in a box ``x in [-lim - g_m, lim - g_m]`` [N m] (the rating less the
gravity compensation ``g_m``). Through the capstans (``tau = r * x``) and the handle Jacobian
(``tau = Jt^T F``, :class:`nhh_pin.model.HandleTerms`) the task wrenches the device can apply on the hand,
``F = (f_x, f_y, f_axial [N], m_torsion [N m])`` in the handle frame, form the zonotope

    Z = c + sum_k [-1, 1] g_k,   c = -Jt^-T (r * g_m),   g_k = Jt^-T (r_k lim_k e_k).

A zonotope with generators ``g_k`` in ``R^d`` has one pair of facets per set of ``d - 1``
linearly independent generators: normal ``n`` = their generalised cross product, support
``h(n) = n . c + sum_k |n . g_k|`` (``Z = {F : n . F <= h(n)}`` over all facets). With zero torsion
the reachable forces are the slice ``{f : n[:3] . f <= h(n)}``; the ball ``|f| <= R`` lies in it iff
``R |n[:3]| <= h(n)`` for every facet, so the **guaranteed force** is exactly
``min_n h(n) / |n[:3]|`` and the **torsion capability** (zero force) ``min_n h(n) / |n[3]|``. No
sampling of directions is involved. With four motors the zonotope is a parallelotope (8 facets).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WrenchCapability", "capability", "wrench_zonotope", "zonotope_facets"]

Array = NDArray[np.float64]


def zonotope_facets(center: ArrayLike, generators: ArrayLike) -> tuple[Array, Array]:
    """H-representation of zonotopes: ``(normals, offsets)`` with ``Z = {x : normals . x <= offsets}``.

    Parameters
    ----------
    center : (N, d) array
    generators : (N, d, m) array, ``m >= d - 1`` generators as columns.

    Returns
    -------
    normals : (N, F, d) unit facet normals (``F = 2 * C(m, d - 1)``), zeros for a dependent set
        of generators (no facet: its offset is ``+inf``);
    offsets : (N, F) supports ``h(n)`` in the units of ``center``.
    """
    center = np.asarray(center, dtype=float)
    G = np.asarray(generators, dtype=float)
    n, d, m = G.shape
    normals = []
    for subset in combinations(range(m), d - 1):
        M = G[:, :, list(subset)]  # (N, d, d-1)
        rows = np.arange(d)
        cof = np.stack([(-1) ** i * np.linalg.det(M[:, rows != i, :]) for i in range(d)], axis=-1)
        normals.append(cof)
    N = np.stack(normals, axis=1)  # (N, F/2, d)
    norm = np.linalg.norm(N, axis=-1, keepdims=True)
    scale = np.linalg.norm(G, axis=(1, 2))[:, None, None] ** (d - 1)
    ok = norm > 1e-12 * np.maximum(scale, 1e-300)
    N = np.where(ok, N / np.where(ok, norm, 1.0), 0.0)
    N = np.concatenate([N, -N], axis=1)
    ok = np.concatenate([ok, ok], axis=1)[..., 0]
    h = np.einsum("nfd,nd->nf", N, center) + np.abs(np.einsum("nfd,ndm->nfm", N, G)).sum(axis=-1)
    return N, np.where(ok, h, np.inf)


@dataclass(frozen=True)
class WrenchCapability:
    """Exact capability at ``N`` poses.

    ``force`` (N,) [N] the largest ``f`` with every force ``|f| <= force`` (zero torsion)
    reachable, ``torsion`` (N,) [N m] the largest torque about the shaft reachable in both senses
    (zero force), ``direction`` (N, 3) the unit force direction (handle frame) of the limiting
    facet (where the ball touches it), ``inside`` (N,) whether the zero wrench is reachable at all
    (gravity compensation within the rating).
    """

    force: Array
    torsion: Array
    direction: Array
    inside: NDArray[np.bool_]


def wrench_zonotope(Jt: Array, ratios: ArrayLike, limits: ArrayLike, gravity_motor: Array) -> tuple[Array, Array]:
    """``(center, generators)`` (N, 4), (N, 4, 4) of the task wrenches the motors can apply.

    Wrenches ``(f_x, f_y, f_axial [N], m_torsion [N m])`` with the budget ``limits`` (4,) [N m]
    left after the gravity compensation ``gravity_motor`` (N, 4) [N m]; ``Jt`` (N, 4, 4) regular,
    ``ratios`` (4,).
    """
    JtinvT = np.linalg.inv(np.swapaxes(Jt, -1, -2))
    ratios = np.asarray(ratios, dtype=float)
    center = -np.einsum("nij,nj->ni", JtinvT, ratios * gravity_motor)
    generators = JtinvT * (ratios * np.asarray(limits, dtype=float))[None, None, :]
    return center, generators


def capability(Jt: Array, ratios: ArrayLike, limits: ArrayLike, gravity_motor: Array) -> WrenchCapability:
    """:class:`WrenchCapability` from the facets of the wrench zonotope (see the module docstring).

    ``Jt`` (N, 4, 4) regular task maps, ``ratios`` (4,) capstan ratios [N m or N per N m],
    ``limits`` (4,) motor ratings [N m], ``gravity_motor`` (N, 4) [N m] the compensation.
    With as many motors as task coordinates the zonotope is a parallelotope whose generator
    matrix is ``Jt^-T diag(r lim)``: its facet normals are the rows of the inverse,
    ``n_k = Jt[:, k] / (r_k lim_k)``, with supports ``h(+-n_k) = 1 -+ g_k / lim_k``, so the
    limiting distance of facet ``k`` in the zero-torsion force slice is
    ``(lim_k -+ g_k) r_k / |Jt[:3, k]|`` (no inversion of ``Jt``). :func:`zonotope_facets` gives
    the same facets for any number of generators. A pose where gravity compensation alone
    exceeds a motor's rating has ``inside = False`` and zero capability.
    """
    ratios = np.asarray(ratios, dtype=float)
    lim = np.asarray(limits, dtype=float)
    margin = lim - np.abs(gravity_motor)  # (N, 4) the smaller of the two facets' supports, times lim
    inside = np.all(margin >= 0, axis=-1)
    nf = np.linalg.norm(Jt[:, :3, :], axis=1)  # |Jt[:3, k]|
    nt = np.abs(Jt[:, 3, :])
    with np.errstate(divide="ignore", invalid="ignore"):
        rf = np.where(nf > 0, margin * ratios / nf, np.inf)
        rt = np.where(nt > 0, margin * ratios / nt, np.inf)
    k = np.argmin(rf, axis=-1)
    idx = np.arange(len(k))
    # the ball touches facet k along its normal's force part: +Jt[:3, k] when gravity already
    # uses the positive side of motor k (its upper bound is the nearer one), else -Jt[:3, k]
    sign = np.where(gravity_motor[idx, k] >= 0, 1.0, -1.0)
    direction = sign[:, None] * Jt[idx, :3, k] / np.where(nf[idx, k] > 0, nf[idx, k], 1.0)[:, None]
    force = np.where(inside, np.maximum(rf[idx, k], 0.0), 0.0)
    torsion = np.where(inside, np.maximum(rt.min(axis=-1), 0.0), 0.0)
    return WrenchCapability(force=force, torsion=torsion, direction=direction, inside=inside)
