"""The gas's counted density (``IdealGas(count_above=...)``): where a strong shock is within the
kernel and the particle is compressing, ``rho^{n+1} = rho^n N_i(x^{n+1}) / N_i(x^n)`` with the
Wendland count ``N_i = 1 + sum_j (1 - q)^4 (1 + 4q)``, ``q = r_ij / (radius l0)``; the continuity
density elsewhere."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax import riemann
from mpsas_jax.kernel import WendlandWeight
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.step import _pair_context
from mpsas_jax.validation import shock_tube_errors

jax.config.update("jax_enable_x64", True)


def _counting_gas(count_above=20.0):
    return fx.IdealGas(kernel=WendlandWeight(), radius=3.0, count_above=count_above)


def _context(gas, velocity, dt, jump=True):
    """The step context of Toro 3's tube at 20 particles (its pressure jump, or a uniform
    pressure) with ``u^{n+1} = velocity(x)``."""
    prob = riemann.standard_problems()["toro3_blast_left"][0]
    scene = m.scenes.shock_tube_for(prob, 20, smoothing=0.0)  # the jump within one spacing
    effects = tuple(gas if isinstance(e, fx.IdealGas) else e for e in scene.config.effects)
    config = scene.config.replace(effects=effects)
    state = scene.state
    if not jump:
        state = state.replace(pressure=jnp.full_like(state.pressure, 1.0))
    idx = neighbor_search(config, scene.domain).allocate(state.position).idx
    ctx = _pair_context(config, scene.domain, state, idx, scene.params, dt, walls=True)
    u = jnp.asarray(velocity(np.asarray(state.position)))
    u = jnp.where(ctx.moving[:, None], u, 0.0)
    return ctx.replace(rho=state.density, u_new=u), scene, state


def _distances(x, domain):
    """Every pair's distance by brute force (NumPy), minimum image on the periodic axes."""
    d = x[:, None, :] - x[None, :, :]
    box = np.asarray(domain.box, float)
    for k, periodic in enumerate(domain.periodic):
        if periodic:
            d[..., k] -= box[k] * np.round(d[..., k] / box[k])
    return np.linalg.norm(d, axis=-1)


def _count(x, h, domain):
    """``N_i`` by brute force over every pair (NumPy)."""
    r = _distances(x, domain)
    q = np.where(r < h, r / h, 1.0)
    return np.sum((1 - q) ** 4 * (1 + 4 * q), axis=1)


def _squeeze(eps, x0):
    """``u = (-eps (x - x0), 0)``."""
    return lambda x: jnp.stack([-eps * (x[:, 0] - x0), 0 * x[:, 1]], -1)


def test_counted_density_is_the_kernel_count_ratio_at_a_strong_shock_only():
    """Compressing Toro 3's tube about its diaphragm: the particles with the 1e5 pressure jump
    within the gas kernel take ``rho N(x + dt u)/N(x)`` (the count by brute force), to
    round-off (measured 4.4e-16 relative); the rest keep the continuity density exactly."""
    gas = _counting_gas()
    dt = 1e-3
    ctx, scene, state = _context(gas, _squeeze(2.0, scene_x0()), dt)
    rho_c = state.density * 1.01  # a stand-in continuity density, told apart from rho^n
    rho = np.asarray(gas.counted_density(ctx, rho_c))
    x = np.asarray(state.position)
    h = gas.radius * scene.config.l0
    ratio = _count(x + dt * np.asarray(ctx.u_new), h, scene.domain) / _count(x, h, scene.domain)
    fluid = np.asarray(ctx.moving)
    across = (x[:, None, 0] < scene_x0()) != (x[None, :, 0] < scene_x0())
    reach = _distances(x, scene.domain) < gas.radius * scene.config.l0
    near = fluid & np.any(across & reach, axis=1)  # a particle of the other side within reach
    counted = np.asarray(state.density) * ratio
    gap = np.abs(rho[near] / counted[near] - 1).max()
    print(f"counted {near.sum()} of {fluid.sum()}, largest relative gap {gap:.1e}")
    assert near.sum() >= 4 * 12  # at least two columns of 12 rows on each side (measured 60)
    # round-off (measured 4.4e-16): the same sums in another order and another language
    np.testing.assert_allclose(rho[near], counted[near], rtol=1e-14)
    assert np.all(ratio[near] > 1.0)
    np.testing.assert_array_equal(rho[~near], np.asarray(rho_c)[~near])


def scene_x0():
    return riemann.standard_problems()["toro3_blast_left"][0].x0


def test_counted_density_leaves_expansion_and_a_uniform_pressure_alone():
    """An expanding tube (the count falls) and a compressed one at uniform pressure (no shock)
    keep the continuity density bit for bit."""
    gas = _counting_gas()
    for velocity, jump in ((_squeeze(-2.0, scene_x0()), True), (_squeeze(2.0, scene_x0()), False)):
        ctx, _, state = _context(gas, velocity, 1e-3, jump=jump)
        rho_c = state.density * 1.01
        np.testing.assert_array_equal(
            np.asarray(gas.counted_density(ctx, rho_c)), np.asarray(rho_c)
        )


def test_counted_compression_follows_the_spacing():
    """A uniform compression along the tube, ``x -> x0 + (x - x0)(1 - eps dt)`` per step, 10
    steps of ``eps dt = 0.06`` (1.86x), with a pressure that alternates 1 and 1000 from column
    to column so that every particle is counted: in the middle of the tube the counted density
    against the exact ``rho0 / (1 - eps dt)^10``. Measured: within 3.4e-3 of it; bound 5e-3, 1.5x
    (the lattice's own count error: summed over an infinite hexagonal lattice compressed
    along a row the count falls short of the compression by 0.3% at 1.8x and 0.4% at 6x)."""
    gas = _counting_gas()
    eps_dt, steps, dt = 0.06, 10, 1e-3
    ctx, scene, state = _context(gas, _squeeze(eps_dt / dt, scene_x0()), dt)
    column = np.round(np.asarray(state.position)[:, 0] / scene.config.l0).astype(int)
    state = state.replace(pressure=jnp.asarray(np.where(column % 2, 1000.0, 1.0)))
    config, domain, moving = ctx.config, scene.domain, ctx.moving
    squeeze = _squeeze(eps_dt / dt, scene_x0())
    final = np.asarray(state.position).copy()
    final[:, 0] = scene_x0() + (final[:, 0] - scene_x0()) * (1 - eps_dt) ** steps
    # a compression only brings pairs closer: the last step's pairs hold every earlier one
    idx = neighbor_search(config, domain).allocate(jnp.asarray(final)).idx

    @jax.jit
    def step(state, rho):
        ctx = _pair_context(config, domain, state, idx, scene.params, dt, walls=True)
        u = jnp.where(moving[:, None], squeeze(state.position), 0.0)
        rho = gas.counted_density(ctx.replace(rho=rho, u_new=u), jnp.full_like(rho, np.nan))
        return state.replace(position=state.position + dt * u), rho

    rho = state.density
    for _ in range(steps):
        state, rho = step(state, rho)
    x = np.asarray(state.position)
    mid = np.asarray(ctx.moving) & (np.abs(x[:, 0] - scene_x0()) < 0.05)
    exact = np.asarray(scene.state.density)[mid] * (1 - eps_dt) ** -steps
    err = np.abs(np.asarray(rho)[mid] / exact - 1).max()
    print(f"counted against exact: largest error {err:.2e} over {mid.sum()} particles")
    assert mid.sum() >= 12
    assert err <= 5e-3


def test_count_options_are_checked():
    with pytest.raises(ValueError, match="count_above is a pressure ratio above 1"):
        fx.IdealGas(count_above=0.5)
    assert dataclasses.replace(_counting_gas(), count_above=0.0).count_above == 0.0
    scene = m.scenes.shock_tube(resolution=20, kernel="wendland", count_above=20)
    assert scene.config.material.count_above == 20.0
    assert scene.options["count_above"] == 20.0  # so that --set count_above=20 reaches it
    assert m.scenes.shock_tube(resolution=20).config.material.count_above == 20.0  # default
    # the count hurts the MPS weight's blast waves: off with it unless asked for
    assert m.scenes.shock_tube(resolution=20, kernel="mps").config.material.count_above == 0.0
    assert m.scenes.shock_tube(resolution=20, count_above=0).config.material.count_above == 0.0
    with pytest.raises(ValueError, match="count_above"):
        m.scenes.shock_tube(resolution=20, count_above=0.5)


@pytest.mark.long
def test_toro3_and_toro4_errors_fall_with_the_counted_density():
    """With the Wendland weight, Toro 3's and Toro 4's L1(rho) do not fall from 50 to 100
    particles with the continuity density (0.388 -> 0.459 and 0.401 -> 0.402 from a sharp
    start, ``experiments/gas_kernels.json``); counted through their strong shocks, as the
    default tube does, they do. Measured with the default scheme at 50 / 100: Toro 3
    0.356 / 0.197, Toro 4 0.381 / 0.198 (the MPS weight with conductivity: 0.437 / 0.335 and
    0.440 / 0.300); the 100-particle errors held 10% above, and each must fall by at least a
    third (measured 45% and 48%)."""
    out = {}
    for name in ("toro3_blast_left", "toro4_blast_right"):
        for n in (50, 100):
            sc = m.scenes.shock_tube_for(name, n)
            assert sc.config.material.count_above == 20.0
            st = m.simulate(sc, sc.t_end).state
            out[name, n] = shock_tube_errors(st, sc)["l1_density"]
    print("counted, L1(rho):", out)
    assert out["toro3_blast_left", 100] <= 0.217
    assert out["toro4_blast_right", 100] <= 0.217
    for name in ("toro3_blast_left", "toro4_blast_right"):
        assert out[name, 100] <= (2 / 3) * out[name, 50]
