"""The matrix-free pressure operator: symmetry, definiteness, CG against a dense solve."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tol_for
from helpers import laplacian_system

import mpsas_jax as m
from mpsas_jax.pressure import assemble_dense, pcg, solve


def _system(dtype, kappa_value=0.0, dirichlet_top=True, seed=0):
    sys_, active, _ = laplacian_system(dtype, kappa_value, seed=seed, dirichlet_top=dirichlet_top)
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
    x, res, _ = solve(sys_, jnp.zeros_like(sys_.rhs), tol=tol, maxiter=1000)
    assert float(res) <= 10 * tol
    np.testing.assert_allclose(
        x, exact, rtol=0, atol=tol_for(dtype, 1e-8, 2e-3) * np.abs(exact).max()
    )
    assert np.all(np.asarray(x)[active == 0] == 0)  # Dirichlet rows hold p = 0


def test_warm_start_from_solution_converges_immediately():
    sys_, _ = _system(np.float64, 0.5, True)
    x, _, _ = solve(sys_, jnp.zeros_like(sys_.rhs), tol=1e-12, maxiter=1000)
    x2, res, it2 = solve(sys_, x, tol=1e-10, maxiter=1)
    assert float(res) < 1e-10
    assert int(it2) == 0  # the warm start already meets the tolerance: no iteration is spent


def test_residual_reports_nonconvergence():
    sys_, _ = _system(np.float64, 0.0, True)
    _, res, it = solve(sys_, jnp.zeros_like(sys_.rhs), tol=1e-12, maxiter=2)
    assert float(res) > 1e-3
    assert int(it) == 2  # stopped by maxiter


def test_iteration_count_is_bounded_by_the_number_of_distinct_eigenvalues():
    """Exact-arithmetic CG ends in at most n iterations; a diagonal system with 3 distinct
    values takes exactly 3 (unpreconditioned), and Jacobi makes it 1."""
    d = jnp.asarray([1.0, 2.0, 2.0, 5.0, 5.0, 5.0])
    b = jnp.arange(1.0, 7.0)
    x, it = pcg(
        lambda v: d * v, b, jnp.zeros(6), tol=1e-12, atol=0.0, maxiter=50, precond=lambda r: r
    )
    # three CG steps on a diagonal system: round-off of a few ulps, far below 1e-12
    np.testing.assert_allclose(x, b / d, rtol=1e-12)
    assert int(it) == 3
    # atol = 0 above and below: a purely relative stop, safe here since b != 0
    _, it_j = pcg(
        lambda v: d * v, b, jnp.zeros(6), tol=1e-12, atol=0.0, maxiter=50, precond=lambda r: r / d
    )
    assert int(it_j) == 1


def test_pcg_derivative_is_the_implicit_one():
    """d/dtheta of A(theta)^-1 b(theta) equals -A^-1 (dA x - db), from a dense solve."""
    rng = np.random.default_rng(0)
    q = rng.normal(size=(8, 8))
    a0 = q @ q.T + 8 * np.eye(8)
    a1 = np.diag(rng.uniform(1, 2, 8))
    b0, b1 = rng.normal(size=8), rng.normal(size=8)

    def f(theta):
        a = jnp.asarray(a0) + theta * jnp.asarray(a1)
        b = jnp.asarray(b0) + theta * jnp.asarray(b1)
        x, _ = pcg(
            lambda v: a @ v,
            b,
            jnp.zeros(8),
            tol=1e-13,
            atol=0.0,
            maxiter=100,
            precond=lambda r: r / jnp.diag(a),
        )
        return jnp.sum(x**2)

    theta = 0.3
    a = a0 + theta * a1
    x = np.linalg.solve(a, b0 + theta * b1)
    dx = np.linalg.solve(a, b1 - a1 @ x)
    # the primal and adjoint solves stop at 1e-13 relative residual on a matrix with
    # condition number below 10 (q q^T + 8 I), so each carries an error below ~1e-12; 1e-9
    # leaves room for their product and the float64 sums, and a wrong derivative (e.g. one
    # missing the -dA x term) misses it by O(1)
    np.testing.assert_allclose(jax.grad(f)(theta), 2 * x @ dx, rtol=1e-9)
    np.testing.assert_allclose(jax.jvp(f, (theta,), (1.0,))[1], 2 * x @ dx, rtol=1e-9)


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
