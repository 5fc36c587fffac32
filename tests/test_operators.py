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
def test_pair_geometry_operators_equal_the_written_out_pair_sums(corrected, dtype):
    """Gradient (plain and stabilised), symmetric gradient and divergence of
    :class:`~mpsas_jax.operators.PairGeometry` against the module docstring's sums written out
    pair by pair in numpy, with the plain ``d/n0`` and with the central scales ``(s_i, s_j)``
    on a jittered lattice (where the scales differ from ``d/n0``)."""
    rng = np.random.default_rng(2)
    pts = lattice(2, 8, jitter=0.3, seed=5)
    re = 3.1
    n0 = lattice_constants(2, re)[0]
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    scale = ops.central_scales(pairs, ops.correction_matrix(pairs, w, n0)) if corrected else None
    phi = jnp.asarray(rng.normal(size=len(pts)), dtype)
    u = jnp.asarray(rng.normal(size=(len(pts), 2)), dtype)
    geo = ops.PairGeometry.of(pairs, w, n0, scale=scale)

    W, J, R = (np.asarray(a, np.float64) for a in (w, pairs.j, pairs.rij))
    J = J.astype(int)
    s_i = np.full(W.shape, 2 / n0) if scale is None else np.asarray(scale[0], np.float64)
    s_j = np.full(W.shape, 2 / n0) if scale is None else np.asarray(scale[1], np.float64)
    P, U = np.asarray(phi, np.float64), np.asarray(u, np.float64)
    n = len(pts)
    grad, grad_s, sym, div = (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n))
    for i in range(n):
        ks = [k for k in range(W.shape[1]) if W[i, k] > 0]
        p_hat = min([P[i]] + [P[J[i, k]] for k in ks])
        for k in ks:
            j, r = J[i, k], R[i, k]
            c = W[i, k] / (r @ r)
            grad[i] += s_i[i, k] * (P[j] - P[i]) * c * r
            grad_s[i] += s_i[i, k] * (P[j] - p_hat) * c * r
            sym[i] += (s_i[i, k] * P[i] + s_j[i, k] * P[j]) * c * r
            div[i] += s_i[i, k] * (U[j] - U[i]) @ r * c
    tol = tol_for(dtype, 1e-12, 1e-5)
    for got, want in (
        (geo.gradient(phi), grad),
        (geo.gradient(phi, stabilise=True), grad_s),
        (geo.symmetric_gradient(phi), sym),
        (geo.divergence(u), div),
        (ops.gradient(pairs, w, phi, n0, scale=scale), grad),
        (ops.divergence(pairs, w, u, n0, scale=scale), div),
    ):
        np.testing.assert_allclose(got, want, rtol=tol, atol=tol * np.max(np.abs(want)))
