"""Shared test helpers: lattices and a brute-force (all pairs, NumPy) MPS reference."""

import jax.numpy as jnp
import numpy as np

from mpsas_jax.neighbors import Domain, NeighborSearch, build_pairs


def total_energy(state):
    """Kinetic plus internal energy of the fluid particles, ``sum m (|u|^2/2 + e)``."""
    import mpsas_jax as m

    f = np.asarray(state.kind) == m.FLUID
    mass = np.asarray(state.mass)[f]
    v = np.asarray(state.velocity)[f]
    return float(np.sum(mass * (0.5 * np.sum(v * v, -1) + np.asarray(state.energy)[f])))


def lattice(dim, n, l0=1.0, jitter=0.0, seed=0):
    axes = [np.arange(n) * l0] * dim
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    if jitter:
        pts = pts + np.random.default_rng(seed).uniform(-jitter, jitter, pts.shape) * l0
    return pts


def pairs_for(points, cutoff, dtype=np.float64, margin=4.0):
    pts = np.asarray(points, np.float64) + margin
    box = tuple(float(v) for v in pts.max(0) + margin)
    dom = Domain(box=box, periodic=(False,) * pts.shape[1])
    search = NeighborSearch(domain=dom, cutoff=cutoff, skin=0.0)
    x = jnp.asarray(pts, dtype)
    nbrs = search.allocate(x)
    return x, build_pairs(x, nbrs.idx, dom), nbrs


def brute(points, re, n0, lam, phi=None, u=None, stabilise=False):
    """All-pairs MPS operators in float64 NumPy."""
    x = np.asarray(points, np.float64)
    d = x.shape[1]
    rij = x[None, :, :] - x[:, None, :]  # x_j - x_i
    r = np.sqrt((rij**2).sum(-1))
    w = np.where((r > 0) & (r < re), re / np.where(r > 0, r, 1) - 1, 0.0)
    out = {"n": w.sum(1)}
    coef = np.where(w > 0, w / np.where(r > 0, r, 1) ** 2, 0.0)
    if phi is not None:
        phi = np.asarray(phi, np.float64)
        hat = phi.copy()
        if stabilise:
            hat = np.minimum(phi, np.where(w > 0, phi[None, :], np.inf).min(1))
        out["grad"] = (d / n0) * np.einsum("ij,ijk->ik", coef * (phi[None, :] - hat[:, None]), rij)
        out["lap"] = (2 * d / (lam * n0)) * (w * (phi[None, :] - phi[:, None])).sum(1)
    if u is not None:
        u = np.asarray(u, np.float64)
        du = u[None, :, :] - u[:, None, :]
        out["div"] = (d / n0) * (coef * (du * rij).sum(-1)).sum(1)
    return out


def params_of(effects, **values):
    """The params of ``effects`` with those of ``values`` that the effects use (a test builds
    one scene with and without a term from the same values)."""
    import mpsas_jax as m
    from mpsas_jax.state import params_for

    used = params_for(effects).names()
    return m.Params(**{k: v for k, v in values.items() if k in used}).astype(np.float64)
