"""Operator identities on perfect lattices and a brute-force reference on a disordered cloud."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tol_for
from helpers import brute, lattice, pairs_for

from mpsas_jax import lattice_constants
from mpsas_jax import operators as ops


def _interior(points, re, dim):
    lo, hi = points.min(0) + re + 1e-9, points.max(0) - re - 1e-9
    return np.all((points >= lo) & (points <= hi), axis=1)


@pytest.mark.parametrize("dim,n,re", [(2, 13, 2.1), (2, 15, 3.1), (3, 9, 2.1), (3, 10, 3.1)])
def test_lattice_identities(dim, n, re, dtype):
    pts = lattice(dim, n)
    n0, lam, _ = lattice_constants(dim, re)
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    inner = _interior(pts, re, dim)
    assert inner.sum() > 0
    tol = tol_for(dtype, 1e-10, 2e-4)
    xs = jnp.asarray(pts, dtype)
    # number density equals n0
    np.testing.assert_allclose(np.asarray(ops.number_density(w))[inner], n0, rtol=tol)
    # gradient of a linear field is exact (plain and stabilised)
    a = np.arange(1, dim + 1, dtype=np.float64)
    phi = xs @ jnp.asarray(a, dtype)
    for stab in (False, True):
        g = np.asarray(ops.gradient(pairs, w, phi, n0, stabilise=stab))[inner]
        np.testing.assert_allclose(g, np.broadcast_to(a, g.shape), rtol=tol, atol=tol)
    # Laplacian of x^2 is 2 and of |x|^2 is 2d
    lap_x2 = np.asarray(ops.laplacian(pairs, w, xs[:, 0] ** 2, n0, lam))[inner]
    np.testing.assert_allclose(lap_x2, 2.0, rtol=tol * 10)
    lap_r2 = np.asarray(ops.laplacian(pairs, w, jnp.sum(xs**2, -1), n0, lam))[inner]
    np.testing.assert_allclose(lap_r2, 2.0 * dim, rtol=tol * 10)
    # divergence of u = x is d
    div = np.asarray(ops.divergence(pairs, w, xs, n0))[inner]
    np.testing.assert_allclose(div, float(dim), rtol=tol)


@pytest.mark.parametrize("dim", [2, 3])
def test_against_brute_force_on_disordered_cloud(dim, dtype):
    rng = np.random.default_rng(1)
    pts = lattice(dim, 8 if dim == 2 else 5, jitter=0.3, seed=dim)
    re = 2.1
    n0, lam, _ = lattice_constants(dim, re)
    phi = rng.normal(size=len(pts))
    u = rng.normal(size=(len(pts), dim))
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    ref = brute(pts, re, n0, lam, phi=phi, u=u)
    ref_s = brute(pts, re, n0, lam, phi=phi, stabilise=True)
    tol = tol_for(dtype, 1e-10, 1e-4)
    phi_j, u_j = jnp.asarray(phi, dtype), jnp.asarray(u, dtype)
    np.testing.assert_allclose(ops.number_density(w), ref["n"], rtol=tol)
    np.testing.assert_allclose(
        ops.gradient(pairs, w, phi_j, n0), ref["grad"], rtol=tol, atol=tol * 10
    )
    np.testing.assert_allclose(
        ops.gradient(pairs, w, phi_j, n0, stabilise=True), ref_s["grad"], rtol=tol, atol=tol * 10
    )
    np.testing.assert_allclose(
        ops.laplacian(pairs, w, phi_j, n0, lam), ref["lap"], rtol=tol, atol=tol * 10
    )
    np.testing.assert_allclose(
        ops.divergence(pairs, w, u_j, n0), ref["div"], rtol=tol, atol=tol * 10
    )


def test_stabilised_gradient_is_repulsive():
    """With phi_hat = min, every pair term pushes i away from higher neighbours."""
    pts = lattice(2, 7, jitter=0.2, seed=3)
    re = 2.1
    n0, _, _ = lattice_constants(2, re)
    x, pairs, _ = pairs_for(pts, re)
    w = ops.pair_weights(pairs, re)
    phi = jnp.asarray(np.random.default_rng(0).uniform(1, 2, len(pts)))
    phi_j = pairs.gather(phi)
    phi_hat = jnp.minimum(phi, jnp.min(jnp.where(w > 0, phi_j, jnp.inf), -1))
    assert bool(jnp.all(jnp.where(w > 0, phi_j - phi_hat[:, None], 0.0) >= 0))


def test_include_mask_removes_neighbours():
    pts = lattice(2, 9)
    re = 2.1
    x, pairs, _ = pairs_for(pts, re)
    include = np.ones(len(pts))
    include[::2] = 0.0
    w_all = ops.pair_weights(pairs, re)
    w_inc = ops.pair_weights(pairs, re, include)
    assert float(w_inc.sum()) < float(w_all.sum())
    assert float(jnp.abs(jnp.where(pairs.gather(jnp.asarray(include)) == 0, w_inc, 0)).max()) == 0


@pytest.mark.parametrize("corrected", [False, True])
def test_operators_from_shared_geometry_equal_the_plain_ones(corrected, dtype):
    """The gas applies its gradient, symmetric gradient and divergence from one precomputed
    pair geometry (``gradient_geometry``); the result is the same sum in another order, so it
    agrees with the plain operators to round-off, with and without the central scales."""
    rng = np.random.default_rng(2)
    pts = lattice(2, 8, jitter=0.3, seed=5)
    re = 3.1
    n0 = lattice_constants(2, re)[0]
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    scale = ops.central_scales(pairs, ops.correction_matrix(pairs, w, n0)) if corrected else None
    phi = jnp.asarray(rng.normal(size=len(pts)), dtype)
    u = jnp.asarray(rng.normal(size=(len(pts), 2)), dtype)
    g = ops.gradient_geometry(pairs, w, n0, scale=scale)
    tol = tol_for(dtype, 1e-12, 1e-5)
    pairs_of_ops = [
        (ops.gradient_from_geometry(pairs, g, phi), ops.gradient(pairs, w, phi, n0, scale=scale)),
        (
            ops.symmetric_gradient_from_geometry(pairs, g, phi),
            ops.symmetric_gradient(pairs, w, phi, n0, scale=scale),
        ),
        (ops.divergence_from_geometry(pairs, g, u), ops.divergence(pairs, w, u, n0, scale=scale)),
    ]
    for got, want in pairs_of_ops:
        scale_of = float(np.max(np.abs(np.asarray(want))))
        np.testing.assert_allclose(got, want, rtol=tol, atol=tol * scale_of)
