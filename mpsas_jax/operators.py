"""MPS spatial operators over a pair table (Koshizuka & Oka 1996; Koshizuka, Nobe & Oka 1998).

With ``w_ij = w(|r_ij|)`` from :func:`mpsas_jax.kernel.weight` and ``d`` the dimension:

* number density   ``n_i = sum_j w_ij``
* gradient         ``<grad phi>_i = (d/n0) sum_j (phi_j - phi_hat_i) r_ij w_ij / |r_ij|^2``,
  with ``phi_hat_i = min(phi_i, min_j phi_j)`` when stabilised (keeps pressure forces repulsive)
  and ``phi_hat_i = phi_i`` otherwise
* symmetric grad.  ``<grad phi>^s_i = (d/n0) sum_j (phi_i + phi_j) r_ij w_ij / |r_ij|^2``: the
  pairwise-antisymmetric (momentum-conserving) form of the pressure force; with volume factors
  ``V_j/V0`` in ``w`` it is minus the adjoint of the divergence (Hopkins 2013's pressure-volume
  pairing in MPS form), which makes the work term exactly energy-conserving
* divergence       ``<div u>_i = (d/n0) sum_j (u_j - u_i) . r_ij w_ij / |r_ij|^2``
* Laplacian        ``<lap phi>_i = (2d/(lambda n0)) sum_j (phi_j - phi_i) w_ij``

The weights ``w`` ``(N, K)`` come from :func:`pair_weights`, once per kernel radius and step. A
per-particle factor ``include`` (``(N,)``; 0/1 masks or relative volumes ``V_j/V0``) multiplies
each neighbour's weight: dummy particles are left out of the gradient and Laplacian this way.

The first-derivative operators form one family over a :class:`PairGeometry`, the pair vectors
``g_ij = s_i r_ij w_ij / |r_ij|^2`` (``s_i = d/n0``, or the central-correction scalar): a step
builds the geometry of its weights once and applies the gradient, the symmetric gradient and
the divergence to it; under reverse-mode AD their cotangents meet on ``g`` before the one
transpose of the weight and distance arithmetic. The functions :func:`gradient`,
:func:`symmetric_gradient` and :func:`divergence` build the geometry and apply it in one call.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from .kernel import weight
from .neighbors import Pairs

__all__ = [
    "safe_norm",
    "step_bound",
    "unit",
    "pair_weights",
    "pair_coefficients",
    "PairGeometry",
    "correction_matrix",
    "corrected_gradient",
    "central_scales",
    "number_density",
    "neighbourhood_range",
    "gradient",
    "symmetric_gradient",
    "divergence",
    "laplacian",
]


def pair_weights(pairs: Pairs, re, include=None):
    """``w_ij`` ``(N, K)`` for kernel radius ``re``, zero on padding slots and excluded ``j``."""
    w = jnp.where(pairs.valid, weight(pairs.r2, re), 0.0)
    if include is not None:
        w = w * pairs.gather(jnp.asarray(include, w.dtype))
    return w


def pair_coefficients(pairs: Pairs, w):
    """``w_ij / |r_ij|^2`` ``(N, K)``, 0 where ``w_ij = 0`` (the pair factor of every
    first-derivative operator, the moment matrix and the pairwise artificial terms)."""
    pos = w > 0
    return jnp.where(pos, w / jnp.where(pos, pairs.r2, 1.0), 0.0)


def safe_norm(v, axis=-1, keepdims=False):
    """``|v|`` along ``axis`` whose derivative is finite (0) at ``v = 0``: the square root's
    derivative is infinite there, and a plain ``where`` would still multiply it by 0 (NaN)."""
    s = jnp.sum(v * v, axis=axis, keepdims=keepdims)
    pos = s > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


def step_bound(num, den):
    """``num / den`` where ``den > 0``, else ``inf``: a time-step limit (``cfl l0 / |u|``,
    ``l0^2 / nu``...) that is differentiable everywhere. Dividing by ``max(den, tiny)``
    instead would give a derivative of order ``1/tiny^2`` (inf) at ``den = 0``, and a 0
    cotangent times inf is NaN."""
    pos = den > 0
    return jnp.where(pos, num / jnp.where(pos, den, 1.0), jnp.inf)


def unit(v):
    """``v / |v|`` along the last axis, 0 where ``v = 0`` (value and derivative finite)."""
    n = safe_norm(v, keepdims=True)
    return v / jnp.where(n > 0, n, 1.0)


def number_density(w):
    """``n_i = sum_j w_ij``."""
    return jnp.sum(w, axis=1)


def neighbourhood_range(pairs: Pairs, near, phi):
    """``(max, min)`` ``(N,)`` of ``phi`` over each particle and its neighbours where ``near``
    ``(N, K)`` is true (the particle's own value where it has none)."""
    phi_j = pairs.gather(phi)
    high = jnp.maximum(phi, jnp.max(jnp.where(near, phi_j, -jnp.inf), axis=1))
    low = jnp.minimum(phi, jnp.min(jnp.where(near, phi_j, jnp.inf), axis=1))
    return high, low


def correction_matrix(pairs: Pairs, w, n0):
    """``B_i = [sum_j w_ij r_ij (x) r_ij / |r_ij|^2]^{-1}`` ``(N, d, d)`` (Randles & Libersky
    1996; Khayyer & Gotoh's corrected MPS gradient).

    With it the gradient ``B_i sum_j (phi_j - phi_i) r_ij w_ij/|r_ij|^2`` is exact for linear
    fields on any arrangement with neighbours in ``d`` independent directions; on a perfect
    lattice ``B_i = (d/n0) I`` and it reduces to the plain MPS gradient. Rows whose moment matrix
    is (near) singular (too few neighbours) fall back to ``(d/n0) I``.
    """
    d = pairs.rij.shape[-1]
    c = pair_coefficients(pairs, w)
    # elementwise products, not einsum: XLA's CPU dot_general with these tiny contractions is
    # slower, forward and (twice as much) in its transpose
    r = pairs.rij
    mom = jnp.sum(c[..., None, None] * r[..., :, None] * r[..., None, :], axis=1)
    eye = jnp.eye(d, dtype=mom.dtype)
    det = jnp.linalg.det(mom)
    scale = (n0 / d) ** d
    ok = det > 1e-3 * scale
    inv = jnp.linalg.inv(jnp.where(ok[:, None, None], mom, eye))
    return jnp.where(ok[:, None, None], inv, (d / n0) * eye)


def corrected_gradient(pairs: Pairs, w, phi, n0):
    """``B_i sum_j (phi_j - phi_i) r_ij w_ij/|r_ij|^2`` ``(N, d)`` with the full moment matrix
    ``B_i`` of :func:`correction_matrix`: exact for linear ``phi`` on any arrangement with
    neighbours in ``d`` independent directions (a one-sided free-surface neighbourhood
    included)."""
    B = correction_matrix(pairs, w, n0)
    c = pair_coefficients(pairs, w) * (pairs.gather(phi) - phi[:, None])
    v = jnp.sum(c[..., None] * pairs.rij, axis=1)
    return jnp.sum(B * v[:, None, :], axis=-1)


def central_scales(pairs: Pairs, B):
    """Pair scalars ``(s_i, s_j)`` ``(N, K)`` with ``s_i = rhat_ij^T B_i rhat_ij``.

    Projecting the correction matrix on the pair direction keeps every pair force central (along
    ``r_ij``, so angular momentum is conserved and a 1D flow stays 1D) while restoring the
    normalisation along the pair: the expanded direction of an anisotropic arrangement gets the
    larger weight it needs.
    """
    pos = pairs.r2 > 0
    rhat = pairs.rij / jnp.sqrt(jnp.where(pos, pairs.r2, 1.0))[..., None]
    outer = rhat[..., :, None] * rhat[..., None, :]  # (N, K, d, d), shared by both sides
    s_i = jnp.sum(outer * B[:, None], axis=(-2, -1))
    s_j = jnp.sum(outer * pairs.gather(B), axis=(-2, -1))
    return s_i, s_j


@dataclasses.dataclass(frozen=True)
class PairGeometry:
    """The pair vectors of the first-derivative operators for one set of weights ``w``:
    ``g_i = s_i r_ij w_ij / |r_ij|^2`` and ``g_j = s_j r_ij w_ij / |r_ij|^2`` ``(N, K, d)``, with
    ``s = d/n0`` (plain MPS, then ``g_j = g_i``) or the pair scalars of :func:`central_scales`.

    * ``gradient(phi)``: ``sum_j (phi_j - phi_hat_i) g_i``;
    * ``symmetric_gradient(phi)``: ``sum_j (phi_i g_i + phi_j g_j)``;
    * ``divergence(u)``: ``sum_j (u_j - u_i) . g_i``.
    """

    pairs: Pairs
    g_i: Any
    g_j: Any
    active: Any  # (N, K) bool: w_ij > 0 (the neighbours the stabilised gradient looks at)

    @classmethod
    def of(cls, pairs: Pairs, w, n0, scale=None) -> PairGeometry:
        """The geometry of weights ``w`` ``(N, K)``, normalised by ``d/n0`` or ``scale``."""
        d = pairs.rij.shape[-1]
        c = pair_coefficients(pairs, w)
        if scale is None:
            g_i = ((d / n0) * c)[..., None] * pairs.rij
            g_j = g_i
        else:
            g_i = (c * scale[0])[..., None] * pairs.rij
            g_j = (c * scale[1])[..., None] * pairs.rij
        return cls(pairs=pairs, g_i=g_i, g_j=g_j, active=w > 0)

    def gradient(self, phi, *, stabilise: bool = False):
        """MPS gradient ``(N, d)`` of the scalar ``phi`` ``(N,)``; ``stabilise``: ``phi_hat_i =
        min(phi_i, min_j phi_j)`` over the neighbours (keeps pressure forces repulsive)."""
        phi_j = self.pairs.gather(phi)
        phi_hat = phi
        if stabilise:
            big = jnp.asarray(jnp.inf, phi.dtype)
            phi_hat = jnp.minimum(phi, jnp.min(jnp.where(self.active, phi_j, big), axis=1))
        return jnp.sum((phi_j - phi_hat[:, None])[..., None] * self.g_i, axis=1)

    def symmetric_gradient(self, phi):
        """``sum_j (phi_i g_i + phi_j g_j)`` ``(N, d)``: on a perfect lattice the plain gradient;
        unlike it, ``m_i``-weighted sums over a pair cancel exactly when ``w`` carries symmetric
        volume factors (``V_i V_j`` form)."""
        phi_j = self.pairs.gather(phi)
        return jnp.sum(phi[:, None, None] * self.g_i + phi_j[..., None] * self.g_j, axis=1)

    def divergence(self, u):
        """MPS divergence ``(N,)`` of the vector field ``u`` ``(N, d)``: the negative adjoint of
        :meth:`symmetric_gradient`, ``sum_i p_i (D u)_i = -sum_i u_i . (G p)_i``, with or without
        central scales."""
        du = self.pairs.gather(u) - u[:, None, :]
        return jnp.sum(du * self.g_i, axis=(1, 2))


def gradient(pairs: Pairs, w, phi, n0, *, stabilise: bool = False, scale=None):
    """MPS gradient ``(N, d)`` of ``phi`` ``(N,)``: :meth:`PairGeometry.gradient` of ``w``."""
    return PairGeometry.of(pairs, w, n0, scale).gradient(phi, stabilise=stabilise)


def symmetric_gradient(pairs: Pairs, w, phi, n0, scale=None):
    """:meth:`PairGeometry.symmetric_gradient` of the weights ``w``."""
    return PairGeometry.of(pairs, w, n0, scale).symmetric_gradient(phi)


def divergence(pairs: Pairs, w, u, n0, scale=None):
    """MPS divergence ``(N,)`` of ``u`` ``(N, d)``: :meth:`PairGeometry.divergence` of ``w``."""
    return PairGeometry.of(pairs, w, n0, scale).divergence(u)


def laplacian(pairs: Pairs, w, phi, n0, lam):
    """MPS Laplacian of ``phi`` (``(N,)`` or ``(N, m)``; the same shape comes back)."""
    d = pairs.rij.shape[-1]
    dphi = pairs.gather(phi) - (phi[:, None] if phi.ndim == 1 else phi[:, None, :])
    wk = w if phi.ndim == 1 else w[..., None]
    return (2 * d / (lam * n0)) * jnp.sum(wk * dphi, axis=1)
