"""The pressure solve's multigrid preconditioner: exact against a dense solve, iterations
independent of the resolution, derivatives, batching and float32."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import tol_for
from helpers import laplacian_system

import mpsas_jax as m
from mpsas_jax import step as stepmod
from mpsas_jax.multigrid import Automatic, Grid, Jacobi, Multigrid
from mpsas_jax.pressure import assemble_dense, solve
from mpsas_jax.rollout import neighbor_search


def scene_system(scene):
    """The first step's pressure system of ``scene`` (built by the step's own stages)."""
    cfg, st = scene.config, scene.state
    idx = neighbor_search(cfg, scene.domain).allocate(st.position).idx
    dt = m.stable_dt(cfg, st, scene.params)
    walls = cfg.has(m.effects.Walls)
    ctx = stepmod._pair_context(cfg, scene.domain, st, idx, scene.params, dt, walls)
    ctx, _ = stepmod._predict(stepmod._material_fields(ctx))
    return stepmod._pressure_system(ctx)[0]


def cold_solve(scene, preconditioner, tol=1e-8):
    """``(x, residual, iterations)`` of the scene's first pressure system from ``x = 0``."""
    cfg = scene.config
    return jitted_solve(
        scene_system(scene),
        scene.state.position,
        scene.domain,
        preconditioner,
        cfg.l0,
        cfg.re_laplacian,
        tol=tol,
    )


@jax.jit(static_argnames=("domain", "preconditioner", "l0", "radius", "tol", "maxiter"))
def jitted_solve(system, position, domain, preconditioner, l0, radius, tol, maxiter=5000):
    """``(x, residual, iterations)`` of ``system`` from ``x = 0``."""
    precond = preconditioner.build(system, position, domain, l0, radius)
    return solve(system, jnp.zeros_like(system.rhs), tol=tol, maxiter=maxiter, precond=precond)


def _lattice_system(dtype, kappa, side=24, seed=0):
    """A jittered square block with a Dirichlet top row, its pair Laplacian plus ``kappa``,
    and the domain of its pair table."""
    system, _, x = laplacian_system(dtype, kappa, side=side, jitter=0.2, seed=seed)
    box = tuple(float(v) for v in np.asarray(x).max(0) + 4.0)
    return system, x, m.Domain(box=box, periodic=(False, False))


# cells of two spacings and a coarsest grid of 16 cells: three grid levels on the 24 x 24 block
SMALL = Multigrid(cell=2.0, coarsest=16)


@pytest.mark.parametrize("additive", [True, False])
@pytest.mark.parametrize("kappa", [0.0, 0.5])
def test_multigrid_solve_matches_dense_solve(kappa, additive, dtype):
    system, x, domain = _lattice_system(dtype, kappa)
    mg = dataclasses.replace(SMALL, additive=additive)
    assert len(mg.grid(domain, 1.0, 3.1).shapes) == 3
    A = np.asarray(assemble_dense(system), np.float64)
    exact = np.linalg.solve(A, np.asarray(system.rhs, np.float64))
    tol = tol_for(dtype, 1e-10, 1e-5)
    sol, res, its = jitted_solve(system, x, domain, mg, 1.0, 3.1, tol=tol)
    assert float(res) <= tol
    err = np.linalg.norm(np.asarray(sol, np.float64) - exact) / np.linalg.norm(exact)
    # the dense system's condition number is about 4e3: the error is at most cond * tol
    assert err <= tol_for(dtype, 1e-7, 5e-2), err
    _, _, its_jacobi = jitted_solve(system, x, domain, Jacobi(), 1.0, 3.1, tol=tol)
    assert int(its) < int(its_jacobi)


def test_multigrid_preconditioner_is_symmetric_and_positive():
    """CG needs a symmetric positive-definite preconditioner: the V-cycle's matrix."""
    system, x, domain = _lattice_system(np.float64, 0.0, side=12)
    for additive in (True, False):
        mg = Multigrid(cell=2.0, coarsest=8, additive=additive)
        act = np.asarray(system.active) > 0

        @jax.jit
        def matrix(system, x, mg=mg):
            precond = mg.build(system, x, domain, 1.0, 3.1)
            return jax.vmap(precond, in_axes=1, out_axes=1)(jnp.eye(system.rhs.shape[0]))

        B = np.asarray(matrix(system, x))[act][:, act]
        # symmetric by construction: only the round-off of the cycle's sums differs
        np.testing.assert_allclose(B, B.T, atol=1e-12 * np.abs(B).max())
        assert np.linalg.eigvalsh(0.5 * (B + B.T)).min() > 0


def test_periodic_helmholtz_system_matches_jacobi():
    """A shock tube (periodic across, the gas's Helmholtz diagonal, end-block rows)."""
    sc = m.scenes.shock_tube(resolution=50)
    mg = Multigrid(cell=2.0, coarsest=16)
    grid = mg.grid(sc.domain, sc.config.l0, sc.config.re_laplacian)
    assert grid.periodic == (False, True) and len(grid.shapes) >= 2
    x_mg, res_mg, _ = cold_solve(sc, mg, tol=1e-11)
    x_j, res_j, _ = cold_solve(sc, Jacobi(), tol=1e-11)
    assert float(res_mg) <= 1e-11 and float(res_j) <= 1e-11
    # both solved to a relative residual of 1e-11: they agree to 1e-11 times the condition
    # number, and 1e-8 allows a condition number of up to 1e3
    np.testing.assert_allclose(x_mg, x_j, rtol=1e-8, atol=1e-8 * float(jnp.abs(x_j).max()))


def test_iterations_do_not_grow_with_resolution():
    """The resting tank at 20 and at 80 rows (16x the particles), solved from zero: the
    multigrid iterations grow 29 -> 33 (1.14x; held to 1.2x), Jacobi's 56 -> 200."""
    its = {}
    for res in (20, 80):
        sc = m.scenes.hydrostatic(resolution=res)
        its[res] = [
            int(cold_solve(sc, pc)[2]) for pc in (sc.config.preconditioner.multigrid, Jacobi())
        ]
    print(f"\niterations (multigrid, Jacobi) at 20 and 80 rows: {its}")
    assert its[80][0] <= 1.2 * its[20][0], its
    assert its[80][1] >= 2.5 * its[20][1], its  # the problem is one where Jacobi's count grows


def test_gradient_through_a_multigrid_solve_matches_differences():
    """d/dtheta of a weighted sum of the solution of ``A(theta) x = b(theta)``: the implicit
    derivative through the preconditioned CG against central differences."""
    system, x, domain = _lattice_system(np.float64, 0.1)
    weights = jnp.asarray(np.random.default_rng(1).normal(size=system.rhs.shape))

    def loss(theta):
        s = dataclasses.replace(
            system,
            coupling=system.coupling * (1.0 + 0.3 * theta),
            kappa=system.kappa + theta,
            rhs=system.rhs * (1.0 + theta**2),
        )
        precond = SMALL.build(s, x, domain, 1.0, 3.1)
        sol, _, _ = solve(s, jnp.zeros_like(s.rhs), tol=1e-13, maxiter=500, precond=precond)
        return jnp.sum(weights * sol)

    theta, h = 0.4, 1e-4
    ad = float(jax.jit(jax.grad(loss))(theta))
    loss = jax.jit(loss)
    fd = float((loss(theta + h) - loss(theta - h)) / (2 * h))
    assert abs(ad - fd) <= 1e-7 * abs(fd), (ad, fd)


def test_vmapped_multigrid_solves_equal_single_ones():
    system, x, domain = _lattice_system(np.float64, 0.0, side=16)
    rhs = jnp.stack([system.rhs, 2.0 * system.rhs[::-1] * system.active])

    def one(b):
        s = dataclasses.replace(system, rhs=b)
        precond = SMALL.build(s, x, domain, 1.0, 3.1)
        return solve(s, jnp.zeros_like(b), tol=1e-12, maxiter=500, precond=precond)[0]

    one = jax.jit(one)
    batched = jax.jit(jax.vmap(one))(rhs)
    for k in range(2):
        # the same iterations batched: only the order of the reductions differs, so the two
        # are round-off apart, amplified over the 33 iterations: measured 2.6e-13 of the
        # largest |x| (bound 1.5x that)
        single = np.asarray(one(rhs[k]))
        gap = np.abs(np.asarray(batched[k]) - single).max()
        assert gap <= 4e-13 * np.abs(single).max(), gap / np.abs(single).max()


# about 20 s: with ``pytest -m long``; the solves themselves are checked against dense ones above
@pytest.mark.long
def test_dam_break_with_multigrid_runs_as_with_jacobi():
    """The dam break at resolution 20 to t = 0.05 s with either preconditioner: the same run
    within the CG tolerance's reach."""
    sc = m.scenes.dam_break(resolution=20)
    # the solvers compared, not the scene's looser default: both solves to 1e-8
    sc = dataclasses.replace(sc, config=sc.config.replace(cg_tol=1e-8))
    runs = {}
    for name, pc in (("mg", sc.config.preconditioner.multigrid), ("jacobi", Jacobi())):
        s = dataclasses.replace(sc, config=sc.config.replace(preconditioner=pc))
        runs[name] = m.simulate(s, 0.05, progress=False)
    assert (
        runs["mg"].stats["cg_iterations_per_step"]
        < 0.4 * runs["jacobi"].stats["cg_iterations_per_step"]
    )
    dx = np.abs(np.asarray(runs["mg"].state.position) - np.asarray(runs["jacobi"].state.position))
    assert dx.max() <= 1e-6 * sc.config.l0, dx.max()


def test_automatic_choice_and_bad_settings():
    system, x, domain = _lattice_system(np.float64, 0.0, side=16)
    n = system.rhs.shape[0]

    @jax.jit(static_argnums=2)
    def applied(system, x, preconditioner):
        return preconditioner.build(system, x, domain, 1.0, 3.1)(system.rhs)

    for threshold, expected in ((n - 1, SMALL), (n, Jacobi())):
        chosen = applied(system, x, Automatic(threshold=threshold, multigrid=SMALL))
        np.testing.assert_array_equal(chosen, applied(system, x, expected))
    # 3D systems switch at their own threshold (a 3D hierarchy costs more to build per row)
    rule = Automatic(threshold=100, threshold_3d=1000)
    assert rule.chooses_multigrid(101, 2) and not rule.chooses_multigrid(101, 3)
    assert rule.chooses_multigrid(1001, 3) and not rule.chooses_multigrid(1000, 3)
    # the gas keeps Jacobi at every size (its Helmholtz diagonal dominates: 2-3 Jacobi
    # iterations against 4-5 of multigrid, experiments/benchmark.json); the liquid follows
    # the size rule
    gas, liquid = m.scenes.shock_tube(resolution=25).config, m.scenes.hydrostatic().config
    assert gas.pressure_preconditioner == Jacobi()
    assert liquid.pressure_preconditioner == liquid.preconditioner
    assert gas.replace(preconditioner=SMALL).pressure_preconditioner == SMALL  # asked for
    with pytest.raises(ValueError, match="cell > 0"):
        Multigrid(cell=0.0)
    with pytest.raises(ValueError, match="damping"):
        Multigrid(damping=1.5)
    with pytest.raises(ValueError, match="overcorrection"):
        Multigrid(overcorrection=2.0)


def test_grid_covers_periodic_axes_exactly():
    domain = m.Domain(box=(1.0, 0.3), periodic=(True, False))
    grid = Grid.of(domain, 0.01, 3.1, 3.2, 64)
    assert abs(grid.spacing[0] * grid.shapes[0][0] - 1.0) < 1e-12
    assert all(n % 2 ** (len(grid.shapes) - 1) == 0 for n in grid.shapes[0])
    assert grid.reach == 1
