"""Shared test helpers: lattices and a brute-force (all pairs, NumPy) MPS reference."""

import jax.numpy as jnp
import numpy as np

from mpsas_jax import lattice_constants
from mpsas_jax import operators as ops
from mpsas_jax.neighbors import Domain, NeighborSearch, build_pairs
from mpsas_jax.pressure import PressureSystem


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


def laplacian_system(dtype, kappa=0.0, side=8, jitter=0.25, seed=0, dirichlet_top=True):
    """``(system, active, x)``: the pressure system of a jittered ``side x side`` square block
    (its pair Laplacian at ``re = 3.1`` plus ``kappa``, the top row Dirichlet if asked, a
    random right-hand side) and the block's positions."""
    pts = lattice(2, side, jitter=jitter, seed=seed)
    re = 3.1
    n0, lam, _ = lattice_constants(2, re)
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    active = np.ones(len(pts))
    if dirichlet_top:
        active[pts[:, 1] > pts[:, 1].max() - 0.5] = 0.0
    rhs = np.random.default_rng(seed).normal(size=len(pts)) * active
    system = PressureSystem(
        j=pairs.j,
        coupling=(4 / (lam * n0)) * w,
        kappa=jnp.full(len(pts), kappa, dtype),
        active=jnp.asarray(active, dtype),
        rhs=jnp.asarray(rhs, dtype),
    )
    return system, active, x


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
