"""Gradients through whole runs (jax.grad of simulate) against central finite differences, and
vmap/jit of simulate (the pure rollout behind traced parameters).

The finite differences run as one batched :func:`mpsas_jax.sweep` (every member equals its
one-by-one run to round-off, ``tests/test_sweep.py``). Each check compares AD with central
differences at two steps ``h`` and ``h/2``: where the two agree with each other, the difference
quotient has converged, and AD must agree with both.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import differentiable
from mpsas_jax.pressure import pcg
from mpsas_jax.riemann import sample


def _density_error(scene, t_end):
    """``L(state)``: mean squared density error against the exact Riemann solution (works on
    one state or a batch of them)."""
    x_ref = np.linspace(*scene.reference.x_range, 2001)
    rho_ref = jnp.asarray(sample(scene.reference, x_ref, t_end)[0])

    def err(state):
        fluid = state.kind == m.FLUID
        e = (state.density - jnp.interp(state.position[..., 0], jnp.asarray(x_ref), rho_ref)) ** 2
        return jnp.sum(jnp.where(fluid, e, 0.0), -1) / jnp.sum(fluid, -1)

    return err


def _central_differences(scene, t_end, base, names, rel, measure):
    """Central differences of ``measure(state)`` for each named parameter at steps
    ``rel * value`` and ``rel/2 * value`` (``rel``: one number, or one per name), from one
    batched sweep. Returns ``{name: (fd_h, fd_h/2)}``."""
    rels = rel if isinstance(rel, dict) else dict.fromkeys(names, rel)
    members, steps = [], {}
    for name in names:
        v = _value(base, name)
        for frac in (rels[name], rels[name] / 2):
            h = frac * abs(v)
            steps[(name, frac)] = h
            for sgn in (+1, -1):
                members.append(_with(base, name, v + sgn * h))
    out = m.sweep(scene, t_end, members)
    vals = np.asarray(measure(out.state))
    fd, k = {}, 0
    for name in names:
        pair = []
        for frac in (rels[name], rels[name] / 2):
            pair.append((vals[k] - vals[k + 1]) / (2 * steps[(name, frac)]))
            k += 2
        fd[name] = tuple(pair)
    return fd


def _value(params, name):
    """The parameter's value (``gravity``: ``g``, the magnitude of its vertical component)."""
    if name == "gravity":
        return -float(np.asarray(params.gravity)[-1])
    return float(getattr(params, name))


def _with(params, name, v):
    """``params`` with ``name`` set to ``v`` (``gravity``: its last, vertical component)."""
    if name == "gravity":
        g = jnp.asarray(params.gravity)
        return params.replace(gravity=g.at[-1].set(-v))
    return params.replace(**{name: v})


def _check(ad, fd, bound, label):
    for name, (fd_h, fd_h2) in fd.items():
        g = float(ad[name])
        print(f"{label} d/d{name}: AD {g:.10e} FD(h) {fd_h:.10e} FD(h/2) {fd_h2:.10e}")
        assert abs(fd_h) > 0, name  # the measure does depend on it
        for f in (fd_h, fd_h2):
            assert abs(g - f) <= bound * abs(f), (name, g, f)


# about 50 s: with ``pytest -m long`` (as the Cullen & Dehnen gradient check in test_switch.py;
# the default run checks the gas's adjoint of adaptive steps on the drag example of
# tests/test_extending.py)
@pytest.mark.long
def test_adaptive_gas_gradient_is_the_derivative_of_the_run():
    """Sod (50 particles along the tube, adaptive steps: CFL, force limit and the split of the
    last steps) to t = 0.03: jax.grad of the density error with respect to alpha, beta and
    gamma (which enters the Helmholtz operator) agrees with central differences at h = 1e-4
    and 5e-5 relative. Measured relative differences (particle shifting on, the default):
    alpha 5.0e-9 and 2.5e-9, beta 3.7e-9 and 2.6e-8, gamma 1.1e-7 and 2.8e-8; held to 1.7e-7
    (1.5x). With the step size frozen (the
    derivative of another run) alpha's gradient was 8% off and gamma's 4.4% at 100 particles.
    The CG tolerance is tight so that solver noise stays far below the differences."""
    sc = m.scenes.shock_tube(resolution=50)
    sc = dataclasses.replace(sc, config=sc.config.replace(cg_tol=1e-13))
    t_end = 0.03
    err = _density_error(sc, t_end)
    names = ("av_alpha", "av_beta", "gamma")

    def loss(vals):
        p = sc.params
        for name, v in zip(names, vals):
            p = _with(p, name, v)
        return err(m.simulate(sc, t_end, params=p).state)

    v0 = tuple(_value(sc.params, n) for n in names)
    ad = dict(zip(names, jax.grad(loss)(v0)))
    fd = _central_differences(sc, t_end, sc.params, names, 1e-4, err)
    _check(ad, fd, 1.7e-7, "Sod")


LIQUID_STEPS = {"gravity": 5e-5, "viscosity": 1e-2, "sound_speed": 1e-4}


def _liquid_case(label):
    """A short dam break (resolution 10, t = 0.05 s, 44 steps: flagged free-surface rows,
    Neumann wall rows, collisions, the CG adjoint) or a small resting tank with the
    extrapolated surface and the corrected projection (t = 0.02 s: surface values from the
    last step's gradient, the Robin diagonal, the corrected projection), or that tank with the
    conservative projection and the pair damping."""
    if label == "dam break":
        return m.scenes.dam_break(resolution=10, **m.scenes.PLAIN_LIQUID), 0.05
    projection = dict(corrected_projection=True, damping=0.0)
    if label == "conservative tank":  # the conservative projection and the pair damping
        projection = dict(conservative_projection=True, damping=0.05)
    tank = m.scenes.hydrostatic(
        resolution=8, width=0.1, depth=0.1, surface="extrapolated", **projection
    )
    return tank, 0.02


@functools.cache
def liquid_gradients(label):
    """``(AD, central differences)`` of the liquid's parameters for :func:`_liquid_case`."""
    sc, t_end = _liquid_case(label)
    sc = dataclasses.replace(sc, config=sc.config.replace(cg_tol=1e-12))
    names = ("gravity", "viscosity", "sound_speed")

    def measure(state):
        fluid = state.kind == m.FLUID
        q = state.position[..., 0] + state.position[..., 1] + 1e-4 * state.pressure
        return jnp.sum(jnp.where(fluid, q, 0.0), -1) / jnp.sum(fluid, -1)

    def loss(vals, sc=sc, t_end=t_end, measure=measure, names=names):
        p = sc.params
        for name, v in zip(names, vals):
            p = _with(p, name, v)
        return measure(m.simulate(sc, t_end, params=p).state)

    v0 = tuple(_value(sc.params, n) for n in names)
    grads = jax.grad(loss)(v0)
    return (
        dict(zip(names, grads)),
        _central_differences(sc, t_end, sc.params, names, LIQUID_STEPS, measure),
    )


# the dam break's case (about 80 s) and the corrected projection's tank (about 45 s) run with
# ``pytest -m long``, keeping the default run under 12 minutes; the conservative tank, the
# scenes' default set-up, exercises the same adjoint with the extrapolated surface
@pytest.mark.parametrize(
    "label",
    [
        pytest.param("dam break", marks=pytest.mark.long),
        pytest.param("tank", marks=pytest.mark.long),
        "conservative tank",
    ],
)
def test_liquid_gradients_match_central_differences(label):
    """Gravity, viscosity and sound speed of the liquid, through positions and pressure: AD
    agrees with central differences at h and h/2, h = 5e-5 relative for gravity, 1e-4 for the
    sound speed and 1e-2 for the viscosity (whose effect on the measure at 1e-4, 1e-11, is
    within a few thousand round-offs of it: there the two differences disagree by 9e-5 with
    each other). Measured relative differences at h and h/2: dam break gravity 1.1e-5 and
    4.3e-9 (at h = 1e-4 it is 5.6e-5: that difference has not converged), viscosity 7.9e-8
    and 4.9e-7, sound speed 3.1e-8 and 3.9e-8; tank gravity 2e-11 and 4e-11, viscosity
    1.7e-6 and 6.4e-6, sound speed 1.1e-6 and 7.8e-7; the conservative tank gravity 8e-11 and 1e-10,
    viscosity 1.0e-7 and 2.0e-6, sound speed 8.1e-7 and 6.0e-6; held to 1.7e-5 (1.5x the
    worst).
    Larger steps straddle the discrete events of the liquid (a free-surface flag, a
    collision): at h = 1e-3 relative the dam break's gravity difference is 9% off. Every one
    of these gradients was NaN before (the wall normal's norm at zero had an infinite
    derivative)."""
    ad, fd = liquid_gradients(label)
    for name, g in ad.items():
        assert np.isfinite(float(g)), name
    _check(ad, fd, 1.7e-5, label)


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


def _rollout(scene, params, t_end, capacity=0, steps=None):
    """The pure rollout as a traced run sees it (jit over params), with the plan's steps of the
    clean scene and ``capacity`` slots (0: the allocation's own)."""
    steps = steps or differentiable.plan(m.scenes.shock_tube(resolution=25), t_end, "float64").steps

    def run(a):
        return differentiable.rollout(
            scene, params.replace(av_alpha=a), t_end, steps=steps, capacity=capacity
        )

    return jax.jit(run)(jnp.asarray(float(params.av_alpha)))


def test_traced_run_with_an_overflowed_list_is_nan():
    """Colliding flows compress the gas past a list allocated with no spare capacity: the
    host driver reallocates (tests/test_neighbors.py); the traced run cannot, so it is NaN."""
    sc = m.scenes.shock_tube(left=(1.0, 1.0, 1.0), right=(1.0, -1.0, 1.0), resolution=25)
    tight = sc.replace(config=sc.config.replace(capacity_multiplier=1.0))
    state, ok = _rollout(tight, tight.params, 0.06, steps=60)
    assert not bool(ok) and bool(jnp.all(jnp.isnan(state.density)))
    ample = sc.replace(config=sc.config.replace(capacity_multiplier=3.0))
    state, ok = _rollout(ample, ample.params, 0.06, steps=60)  # the same run with room: fine
    assert bool(ok) and bool(jnp.all(jnp.isfinite(state.density)))


def test_traced_run_that_loses_a_particle_is_nan():
    sc = m.scenes.shock_tube(resolution=25)
    pos, vel = np.array(sc.state.position), np.array(sc.state.velocity)
    k = int(np.flatnonzero(np.asarray(sc.state.kind) == m.FLUID)[0])
    pos[k, 0], vel[k, 0] = sc.domain.upper[0] - 1e-6, 10.0  # at the edge, moving out
    bad = sc.replace(state=sc.state.replace(position=pos, velocity=vel))
    state, ok = _rollout(bad, bad.params, 0.01)
    assert not bool(ok) and bool(jnp.all(jnp.isnan(state.position)))


def test_traced_run_with_an_unconverged_solve_is_nan():
    """The tank's pressure solve needs tens of CG iterations; capped at 2 it ends far above
    cg_check * cg_tol: the host driver raises (tests/test_pressure.py), the traced run is NaN,
    and so is its gradient."""
    sc = m.scenes.hydrostatic(resolution=8, depth=0.1, width=0.1)
    bad = sc.replace(config=sc.config.replace(cg_maxiter=2))
    steps = differentiable.plan(sc, 0.01, "float64").steps

    def run(g, scene):
        p = _with(scene.params, "gravity", g)
        return differentiable.rollout(scene, p, 0.01, steps=steps, capacity=0)

    state, ok = jax.jit(lambda g: run(g, bad))(9.81)
    assert not bool(ok) and bool(jnp.all(jnp.isnan(state.pressure)))
    state, ok = jax.jit(lambda g: run(g, sc))(9.81)
    assert bool(ok) and bool(jnp.all(jnp.isfinite(state.pressure)))
    grad = jax.grad(lambda g: jnp.sum(run(g, bad)[0].pressure))(9.81)
    assert np.isnan(float(grad))


def test_an_unconverged_adjoint_solve_makes_the_gradient_nan():
    """A warm start that is already the solution: the forward solve needs no iteration, so it
    converges even with one iteration allowed, while the adjoint solve of the backward pass
    starts from 0 and cannot converge in one. With ``check`` (a traced run) the gradient is
    NaN; without it, it is finite and wrong."""
    rng = np.random.default_rng(0)
    q = rng.normal(size=(8, 8))
    a0 = q @ q.T + np.eye(8)
    b0, w = rng.normal(size=8), rng.normal(size=8)
    x_exact = np.linalg.solve(a0, b0)

    def f(theta, check):
        a = jnp.asarray(a0) * theta
        x, _ = pcg(
            lambda v: a @ v,
            jnp.asarray(b0),
            jnp.asarray(x_exact),
            tol=1e-10,
            atol=0.0,
            maxiter=1,
            precond=lambda r: r,
            check=check,
        )
        return jnp.dot(jnp.asarray(w), x)

    assert np.isfinite(float(f(1.0, 10.0)))  # the forward solve converged
    exact = -float(w @ x_exact)  # d/dtheta w . A(theta)^-1 b at theta = 1, A = theta a0
    unchecked = float(jax.grad(f)(1.0, None))
    assert np.isfinite(unchecked) and abs(unchecked - exact) > 1e-3 * abs(exact)
    assert np.isnan(float(jax.grad(f)(1.0, 10.0)))


def _full_sod(shifting):
    """Sod at 50 particles to t = 0.2 in 100 fixed steps, its density error, and the params at
    Monaghan's alpha = 1, beta = 2 with the switch constants 0.1, 0.2 (where the figures of the
    tests below were measured)."""
    sc = m.scenes.shock_tube(resolution=50, shifting=shifting)
    cfg = sc.config.replace(fixed_dt=True, dt_max=0.2 / 100, force_cfl=0.0, cg_tol=1e-12)
    sc = dataclasses.replace(sc, config=cfg)
    p0 = sc.params.replace(av_alpha=1.0, av_beta=2.0, av_alpha_min=0.1, av_decay=0.2)
    return sc, _density_error(sc, 0.2), p0


@pytest.mark.long
def test_gradient_over_a_full_sod_run_is_finite_and_informative():
    """Sod with 50 particles along the tube to t = 0.2, 100 fixed steps: back-propagating
    through the whole run neither blows up nor vanishes. The gradient of the density error
    with respect to alpha and beta agrees with the slope at the centre of a cubic fitted to
    9 runs at alpha = 1 +- 0.04 (and beta = 2 +- 0.04), run as one batched sweep. Measured
    with Cullen & Dehnen's switch (the tube's default): alpha AD 4.405e-6 against the fit
    4.381e-6 (0.54%), beta 3.456e-6 against 3.462e-6 (0.16%); held to 0.8% (1.5x the
    larger). With Morris & Monaghan's switch both agree to 0.005%.

    Why a fit over +-0.04 and not central differences at a small step: over a whole run the
    loss can have small jumps (discrete events of the scheme; with 100 particles at t = 0.2 it
    sits 3.0e-7 below the line through its neighbours at alpha = 0.98, on a loss of 6.0e-4),
    and a single difference that straddles one measures the jump, not the slope. Why a
    cubic: with Cullen & Dehnen's switch the loss curves over that range (the central
    difference over +-0.04 is 7.6% above AD; at 1e-5 it agrees with AD to 6e-8), and a
    straight line through it (Theil-Sen over 5 runs) is 6% off. The steps are fixed so that
    the runs take the same number of steps (an adaptive run's count moves with alpha).

    The tube runs without particle shifting here: the shift's switch (the pressure span within
    the kernel, which jumps when a neighbour of another pressure enters it) adds kinks of its
    own, so that with it the local derivative is not the trend over +-0.04 (see the next test).
    """
    sc, err, p0 = _full_sod(shifting=False)

    def loss(a, b):
        return err(m.simulate(sc, 0.2, params=p0.replace(av_alpha=a, av_beta=b)).state)

    ga, gb = (float(g) for g in jax.grad(loss, argnums=(0, 1))(1.0, 2.0))
    d = np.linspace(-0.04, 0.04, 9)
    members = [p0.replace(av_alpha=1.0 + x, av_beta=2.0) for x in d]
    members += [p0.replace(av_alpha=1.0, av_beta=2.0 + x) for x in d]
    vals = np.asarray(err(m.sweep(sc, 0.2, members).state))
    fa, fb = (float(np.polyfit(d, v, 3)[2]) for v in (vals[:9], vals[9:]))
    print(f"full Sod: dL/dalpha AD {ga:.5e} fit {fa:.5e}; dL/dbeta AD {gb:.5e} fit {fb:.5e}")
    assert np.isfinite(ga) and np.isfinite(gb)
    assert abs(ga - fa) <= 0.008 * abs(fa)
    assert abs(gb - fb) <= 0.008 * abs(fb)


@pytest.mark.long
def test_gradient_over_a_full_sod_run_with_shifting_is_its_derivative():
    """The default tube (particle shifting on), the run of the test above: jax.grad of the
    density error with respect to alpha and beta agrees with central differences at h = 1e-5
    and 5e-6 (measured relative differences: alpha 3.7e-8 and 4.9e-8, beta 1.0e-7 and
    8.8e-8; held to 1.5e-7). Over +-0.04 the loss is rougher than without the shift: the slope
    at the centre of a cubic through 9 runs is 6.91e-6 for alpha (the derivative: 5.20e-6) and
    3.52e-6 for beta (3.03e-6). The switch turns the shift on and off as neighbours of another
    pressure enter the kernel, so the derivative of the run is a local one
    (``docs/differentiability.md``)."""
    sc, err, p0 = _full_sod(shifting=True)

    def loss(a, b):
        return err(m.simulate(sc, 0.2, params=p0.replace(av_alpha=a, av_beta=b)).state)

    ad = dict(zip(("av_alpha", "av_beta"), jax.grad(loss, argnums=(0, 1))(1.0, 2.0)))
    fd = _central_differences(sc, 0.2, p0, ("av_alpha", "av_beta"), 1e-5, err)
    _check(ad, fd, 1.5e-7, "full Sod, shifting")
