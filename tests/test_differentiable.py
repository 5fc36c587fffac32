"""Gradients through whole runs (jax.grad of simulate) against central finite differences, and
vmap/jit of simulate (the pure rollout behind traced parameters)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax.riemann import sample


def _short_sod():
    # Fixed steps and no force limit: the step sizes are then the same for every parameter value,
    # so finite differences see exactly the scheme that autodiff differentiates (dt carries no
    # gradient by design). A tight CG keeps solver noise far below the finite-difference step.
    sc = m.scenes.shock_tube(resolution=25)
    cfg = sc.config.replace(fixed_dt=True, dt_max=0.002, force_cfl=0.0, cg_tol=1e-13)
    return dataclasses.replace(sc, config=cfg)


def _density_loss(scene, t_end):
    x_ref = np.linspace(*scene.reference.x_range, 2001)
    rho_ref = jnp.asarray(sample(scene.reference, x_ref, t_end)[0])

    def loss(params):
        r = m.simulate(scene, t_end, params=params)
        st = r.state
        fluid = st.kind == m.FLUID
        x = st.position[:, 0] - scene.origin[0]
        err = (st.density - jnp.interp(x, jnp.asarray(x_ref), rho_ref)) ** 2
        return jnp.sum(jnp.where(fluid, err, 0.0)) / jnp.sum(fluid)

    return loss


def test_gradient_matches_central_differences_for_alpha_and_beta():
    sc = _short_sod()
    t_end = 0.03  # 15 steps: the shock and the switch are active
    loss = _density_loss(sc, t_end)
    p0 = sc.params

    def f(a, b):
        return loss(p0.replace(av_alpha=a, av_beta=b))

    ga, gb = jax.grad(f, argnums=(0, 1))(1.0, 2.0)
    h = 1e-4
    fa = (f(1.0 + h, 2.0) - f(1.0 - h, 2.0)) / (2 * h)
    fb = (f(1.0, 2.0 + h) - f(1.0, 2.0 - h)) / (2 * h)
    print(f"d/d alpha: AD {float(ga):.10e} FD {float(fa):.10e}")
    print(f"d/d beta:  AD {float(gb):.10e} FD {float(fb):.10e}")
    assert abs(float(fa)) > 1e-8 and abs(float(fb)) > 1e-8  # the loss does depend on them
    assert abs(float(ga - fa)) <= 1e-4 * abs(float(fa))
    assert abs(float(gb - fb)) <= 1e-4 * abs(float(fb))


def test_gradient_of_every_param_the_gas_uses_is_finite():
    sc = _short_sod()
    loss = _density_loss(sc, 0.02)
    g = jax.grad(loss)(sc.params.astype(np.float64))
    for name in ("gamma", "av_alpha", "av_beta", "av_alpha_min", "av_decay", "av_conductivity"):
        v = float(getattr(g, name))
        assert np.isfinite(v), name
        assert v != 0.0, f"the loss should depend on {name}"


def test_vmap_and_jit_of_simulate_equal_host_runs():
    sc = m.scenes.shock_tube(resolution=25)
    alphas = np.array([0.5, 1.0, 2.0])

    def final_density(a):
        return m.simulate(sc, 0.04, params=sc.params.replace(av_alpha=a)).state.density

    # the pure rollout and the host driver run the same steps; only fusion and reduction order
    # may differ, so they agree to round-off (bounded at 1e-12)
    batched = jax.vmap(final_density)(jnp.asarray(alphas))
    jitted = jax.jit(final_density)(1.0)
    for k, a in enumerate(alphas):
        host = m.simulate(sc, 0.04, params=sc.params.replace(av_alpha=float(a))).state.density
        np.testing.assert_allclose(batched[k], host, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jitted, batched[1], rtol=1e-12, atol=1e-12)


def test_traced_run_that_cannot_finish_is_nan_not_wrong():
    sc = m.scenes.shock_tube(resolution=25)

    def final(a):
        r = m.simulate(sc, 0.04, params=sc.params.replace(av_alpha=a), scan_steps=2)
        return r.state.density, r.stats["ok"]

    rho, ok = jax.jit(final)(1.0)
    assert not bool(ok)
    assert bool(jnp.all(jnp.isnan(rho)))
    g = jax.grad(lambda a: jnp.sum(final(a)[0]))(1.0)
    assert np.isnan(float(g))  # gradients through a failed run are NaN too, never 0


@pytest.mark.slow
def test_gradient_over_a_full_default_sod_run_is_finite_and_informative():
    """Default Sod (100 particles along the tube) to t = 0.2, 200 steps: back-propagating through
    the whole run neither blows up nor vanishes. The gradient of the density error agrees within
    5% for alpha and beta with the median of central differences of the same scheme at
    h = 0.01, 0.02 and 0.04.

    The steps are fixed here (dt = 0.2/200, close to the adaptive run's 194 steps) because a
    gradient is taken at frozen step sizes: with adaptive steps the finite difference also sees
    dt move with alpha (README, limits). The loss is rough on the scale of these differences
    (switch thresholds, neighbour changes): one difference alone scatters by up to 16% about
    the gradient (measured on the hexagonal lattice, dL/dbeta: AD -4.59e-6 against -4.96e-6,
    -4.62e-6 and -4.64e-6 at h = 0.01, 0.02, 0.04; dL/dalpha: AD -9.75e-6 against -9.71e-6,
    -8.18e-6, -9.72e-6), so a single-h check measures that scatter, not the gradient; the
    median of three is robust to one outlier.
    """
    sc = m.scenes.shock_tube()
    cfg = sc.config.replace(fixed_dt=True, dt_max=0.2 / 200, force_cfl=0.0, cg_tol=1e-12)
    sc = dataclasses.replace(sc, config=cfg)
    loss = _density_loss(sc, 0.2)
    p0 = sc.params

    def f(a, b):
        return float(loss(p0.replace(av_alpha=a, av_beta=b)))

    ga, gb = (
        float(g)
        for g in jax.grad(lambda a, b: loss(p0.replace(av_alpha=a, av_beta=b)), argnums=(0, 1))(
            1.0, 2.0
        )
    )
    hs = (0.01, 0.02, 0.04)
    fa = [(f(1.0 + h, 2.0) - f(1.0 - h, 2.0)) / (2 * h) for h in hs]
    fb = [(f(1.0, 2.0 + h) - f(1.0, 2.0 - h)) / (2 * h) for h in hs]
    print(f"full Sod: dL/dalpha AD {ga:.5e} FD {fa}; dL/dbeta AD {gb:.5e} FD {fb}")
    assert np.isfinite(ga) and np.isfinite(gb)
    assert abs(ga - np.median(fa)) <= 0.05 * abs(np.median(fa))
    assert abs(gb - np.median(fb)) <= 0.05 * abs(np.median(fb))


@pytest.mark.slow
def test_gradient_through_an_adaptive_default_sod_run_is_finite():
    sc = m.scenes.shock_tube()
    loss = _density_loss(sc, 0.2)
    g = jax.grad(lambda a: loss(sc.params.replace(av_alpha=a)))(1.0)
    assert np.isfinite(float(g)) and float(g) != 0.0
