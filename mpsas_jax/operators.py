"""MPS spatial operators over a pair table (Koshizuka & Oka 1996; Koshizuka, Nobe & Oka 1998).

With ``w_ij = w(|r_ij|)`` from :func:`mpsas_jax.kernel.weight` and ``d`` the dimension:

* number density   ``n_i = sum_j w_ij``
* gradient         ``<grad phi>_i = (d/n0) sum_j (phi_j - phi_hat_i) r_ij w_ij / |r_ij|^2``,
  with ``phi_hat_i = min(phi_i, min_j phi_j)`` when stabilised (keeps pressure forces repulsive)
  and ``phi_hat_i = phi_i`` otherwise
* divergence       ``<div u>_i = (d/n0) sum_j (u_j - u_i) . r_ij w_ij / |r_ij|^2``
* Laplacian        ``<lap phi>_i = (2d/(lambda n0)) sum_j (phi_j - phi_i) w_ij``

Every operator takes the weights ``w`` ``(N, K)`` precomputed by :func:`pair_weights`, so that the
step evaluates each kernel radius once and shares it among operators. A per-particle factor
``include`` (``(N,)``; 0/1 masks or relative volumes ``V_j/V0``) multiplies each neighbour's
weight: dummy particles are left out of the gradient and Laplacian this way.
"""

from __future__ import annotations

import jax.numpy as jnp

from .kernel import weight
from .neighbors import Pairs

__all__ = [
    "pair_weights",
    "number_density",
    "gradient",
    "divergence",
    "laplacian",
]


def pair_weights(pairs: Pairs, re, include=None):
    """``w_ij`` ``(N, K)`` for kernel radius ``re``, zero on padding slots and excluded ``j``."""
    w = jnp.where(pairs.valid, weight(pairs.r2, re), 0.0)
    if include is not None:
        w = w * pairs.gather(jnp.asarray(include, w.dtype))
    return w


def _w_over_r2(pairs: Pairs, w):
    pos = w > 0
    return jnp.where(pos, w / jnp.where(pos, pairs.r2, 1.0), 0.0)


def number_density(w):
    """``n_i = sum_j w_ij``."""
    return jnp.sum(w, axis=-1)


def gradient(pairs: Pairs, w, phi, n0, *, stabilise: bool = False):
    """MPS gradient ``(N, d)`` of the scalar ``phi`` ``(N,)``; see the module docstring."""
    d = pairs.rij.shape[-1]
    phi_j = pairs.gather(phi)
    if stabilise:
        big = jnp.asarray(jnp.inf, phi.dtype)
        phi_hat = jnp.minimum(phi, jnp.min(jnp.where(w > 0, phi_j, big), axis=-1))
    else:
        phi_hat = phi
    c = _w_over_r2(pairs, w) * (phi_j - phi_hat[:, None])
    return (d / n0) * jnp.einsum("nk,nkd->nd", c, pairs.rij)


def divergence(pairs: Pairs, w, u, n0):
    """MPS divergence ``(N,)`` of the vector field ``u`` ``(N, d)``."""
    d = pairs.rij.shape[-1]
    du = pairs.gather(u) - u[:, None, :]
    return (d / n0) * jnp.sum(_w_over_r2(pairs, w) * jnp.sum(du * pairs.rij, -1), axis=-1)


def laplacian(pairs: Pairs, w, phi, n0, lam):
    """MPS Laplacian of ``phi`` (``(N,)`` or ``(N, m)``; the same shape comes back)."""
    d = pairs.rij.shape[-1]
    dphi = pairs.gather(phi) - (phi[:, None] if phi.ndim == 1 else phi[:, None, :])
    wk = w if phi.ndim == 1 else w[..., None]
    return (2 * d / (lam * n0)) * jnp.sum(wk * dphi, axis=1)
