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
    # t = 0.05, not shorter: every particle's switch starts at alpha_i = 1, above the default
    # alpha_max = 0.90, and is clipped to alpha_max until it has decayed below it, so over a
    # short run the loss does not depend on alpha_min at all (at t = 0.02 its gradient is
    # exactly 0, correctly for the scheme; at t = 0.05 it is not)
    sc = _short_sod()
    loss = _density_loss(sc, 0.05)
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
def _theil_sen(x, y):
    """Median of the pairwise slopes (Theil 1950, Sen 1968): a line fit that ignores a few
    outlying points."""
    s = [(y[j] - y[i]) / (x[j] - x[i]) for i in range(len(x)) for j in range(i + 1, len(x))]
    return float(np.median(s))


def test_gradient_over_a_full_default_sod_run_is_finite_and_informative():
    """Default Sod (100 particles along the tube) to t = 0.2, 200 steps: back-propagating through
    the whole run neither blows up nor vanishes. The gradient of the density error agrees within
    5% for alpha and beta with the slope of the loss itself, fitted (Theil-Sen) to 9 runs at
    alpha = 1 +- 0.04 (and beta = 2 +- 0.04).

    The steps are fixed here (dt = 0.2/200, close to the adaptive run's 194 steps) because a
    gradient is taken at frozen step sizes: with adaptive steps the finite difference also sees
    dt move with alpha (README, limits).

    Why a robust fit and not central differences: over 200 steps the loss has small jumps
    (measured: at alpha = 0.98 it sits 3.0e-7 below the line through its neighbours, on a loss
    of 6.0e-4 that changes by 8e-7 over the whole +-0.04; and central differences at h = 1e-3,
    1e-4, 1e-5 give -6.4e-6, +1.4e-6 and +9.7e-4 with the CG run at a fixed iteration count, so
    the jumps are not CG's stopping test). A difference that straddles one measures the jump:
    the median of differences at h = 0.01, 0.02, 0.04 that this test used before gave
    -8.85e-6 (-2.9e-7 at h = 0.02) against AD -9.75e-6 after a change of summation order, where
    it had given -9.73e-6 before it; the fit gave -9.67e-6 (alpha) and -4.57e-6 (beta, AD
    -4.59e-6). The short run above checks the gradient to 1e-4; this one, that it survives a
    whole run.
    """
    sc = m.scenes.shock_tube()
    cfg = sc.config.replace(fixed_dt=True, dt_max=0.2 / 200, force_cfl=0.0, cg_tol=1e-12)
    sc = dataclasses.replace(sc, config=cfg)
    loss = _density_loss(sc, 0.2)
    # at Monaghan's alpha = 1, beta = 2 and the switch constants 0.1, 0.2 (the defaults before
    # the tuned ones), where the figures above were measured
    p0 = sc.params.replace(av_alpha_min=0.1, av_decay=0.2)

    def f(a, b):
        return float(loss(p0.replace(av_alpha=a, av_beta=b)))

    ga, gb = (
        float(g)
        for g in jax.grad(lambda a, b: loss(p0.replace(av_alpha=a, av_beta=b)), argnums=(0, 1))(
            1.0, 2.0
        )
    )
    d = np.linspace(-0.04, 0.04, 9)
    center = f(1.0, 2.0)
    la = [center if x == 0 else f(1.0 + x, 2.0) for x in d]
    lb = [center if x == 0 else f(1.0, 2.0 + x) for x in d]
    fa, fb = _theil_sen(d, la), _theil_sen(d, lb)
    print(f"full Sod: dL/dalpha AD {ga:.5e} fit {fa:.5e}; dL/dbeta AD {gb:.5e} fit {fb:.5e}")
    assert np.isfinite(ga) and np.isfinite(gb)
    assert abs(ga - fa) <= 0.05 * abs(fa)
    assert abs(gb - fb) <= 0.05 * abs(fb)


@pytest.mark.slow
def test_gradient_through_an_adaptive_default_sod_run_is_finite():
    sc = m.scenes.shock_tube()
    loss = _density_loss(sc, 0.2)
    g = jax.grad(lambda a: loss(sc.params.replace(av_alpha=a)))(1.0)
    assert np.isfinite(float(g)) and float(g) != 0.0
