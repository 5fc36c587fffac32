"""The matrix-free pressure operator: symmetry, definiteness, CG against a dense solve."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tol_for
from helpers import lattice, pairs_for

import mpsas_jax as m
from mpsas_jax import lattice_constants
from mpsas_jax import operators as ops
from mpsas_jax.pressure import PressureSystem, assemble_dense, solve


def _system(dtype, kappa_value=0.0, dirichlet_top=True, seed=0):
    pts = lattice(2, 8, jitter=0.25, seed=seed)
    re = 3.1
    n0, lam, _ = lattice_constants(2, re)
    x, pairs, _ = pairs_for(pts, re, dtype)
    w = ops.pair_weights(pairs, re)
    rng = np.random.default_rng(seed)
    active = np.ones(len(pts))
    if dirichlet_top:
        active[pts[:, 1] > pts[:, 1].max() - 0.5] = 0.0
    rhs = rng.normal(size=len(pts)) * active
    sys_ = PressureSystem(
        j=pairs.j,
        coupling=(4 / (lam * n0)) * w,
        kappa=jnp.full(len(pts), kappa_value, dtype),
        active=jnp.asarray(active, dtype),
        rhs=jnp.asarray(rhs, dtype),
    )
    return sys_, active


@pytest.mark.parametrize("kappa,dirichlet", [(0.0, True), (0.5, False), (0.5, True)])
def test_operator_symmetric_positive_definite(kappa, dirichlet):
    sys_, _ = _system(np.float64, kappa, dirichlet)
    A = np.asarray(assemble_dense(sys_))
    np.testing.assert_allclose(A, A.T, atol=1e-13)
    assert np.linalg.eigvalsh(A).min() > 0


def test_sealed_tank_without_kappa_is_singular():
    """No Dirichlet row and no compressibility: the constant vector is a null mode."""
    sys_, _ = _system(np.float64, 0.0, dirichlet_top=False)
    A = np.asarray(assemble_dense(sys_))
    assert np.linalg.eigvalsh(A).min() < 1e-10
    np.testing.assert_allclose(A @ np.ones(len(A)), 0.0, atol=1e-12)


@pytest.mark.parametrize("kappa,dirichlet", [(0.0, True), (0.5, False)])
def test_cg_matches_dense_solve(kappa, dirichlet, dtype):
    sys_, active = _system(dtype, kappa, dirichlet)
    A = np.asarray(assemble_dense(sys_), np.float64)
    exact = np.linalg.solve(A, np.asarray(sys_.rhs, np.float64))
    tol = tol_for(dtype, 1e-10, 1e-5)
    x, res = solve(sys_, jnp.zeros_like(sys_.rhs), tol=tol, maxiter=1000)
    assert float(res) <= 10 * tol
    np.testing.assert_allclose(
        x, exact, rtol=0, atol=tol_for(dtype, 1e-8, 2e-3) * np.abs(exact).max()
    )
    assert np.all(np.asarray(x)[active == 0] == 0)  # Dirichlet rows hold p = 0


def test_warm_start_from_solution_converges_immediately():
    sys_, _ = _system(np.float64, 0.5, True)
    x, _ = solve(sys_, jnp.zeros_like(sys_.rhs), tol=1e-12, maxiter=1000)
    x2, res = solve(sys_, x, tol=1e-10, maxiter=1)
    assert float(res) < 1e-10


def test_residual_reports_nonconvergence():
    sys_, _ = _system(np.float64, 0.0, True)
    _, res = solve(sys_, jnp.zeros_like(sys_.rhs), tol=1e-12, maxiter=2)
    assert float(res) > 1e-3


def test_simulate_raises_or_warns_on_unconverged_cg():
    scene = m.scenes.hydrostatic(resolution=8, depth=0.1, width=0.1)
    bad = scene.replace(config=scene.config.replace(cg_maxiter=2))
    with pytest.raises(m.SimulationError, match="CG did not converge"):
        m.simulate(bad, 0.01)
    with pytest.warns(m.CGConvergenceWarning, match="relative residual"):
        r = m.simulate(bad, 0.01, on_cg_failure="warn")
    assert r.stats["cg_residual_max"] > 10 * bad.config.tolerance(np.float64)
    good = m.simulate(scene, 0.01)
    assert good.stats["cg_residual_max"] <= 10 * scene.config.tolerance(np.float64)
