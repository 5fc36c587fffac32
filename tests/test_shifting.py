"""Particle shifting (``effects.ParticleShifting``): what it moves, where it acts, what it
leaves alone, and that a run through it differentiates."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.step import _material_fields, _pair_context, make_step

jax.config.update("jax_enable_x64", True)

DT = 1e-3


def _tube(resolution=50):
    """Sod's sharp start (its masses jump 8x at the diaphragm, its volumes do not)."""
    return m.scenes.shock_tube(resolution=resolution, smoothing=0.0)


def _shifting(scene):
    return scene.config.get(fx.ParticleShifting)


def _context(scene, state):
    idx = neighbor_search(scene.config, scene.domain).allocate(state.position).idx
    ctx = _pair_context(scene.config, scene.domain, state, idx, scene.params, DT, walls=True)
    return _material_fields(ctx), idx


def _at_rest(scene, density, pressure=1.0):
    """The tube's particles at rest with the given density and a uniform (or given) pressure."""
    st = scene.state
    rho = jnp.broadcast_to(jnp.asarray(density, st.density.dtype), st.density.shape)
    big_p = jnp.broadcast_to(jnp.asarray(pressure, st.density.dtype), st.density.shape)
    gamma = float(scene.params.gamma)
    return st.replace(
        velocity=jnp.zeros_like(st.velocity),
        density=rho,
        pressure=big_p,
        energy=big_p / ((gamma - 1.0) * rho),
    )


def _interior(scene, state):
    """Gas more than 6 spacings from the end blocks (whose outer layers' kernels are cut, so
    their moment matrices, which enter the central scales, are not the lattice's)."""
    x = np.asarray(state.position)[:, 0]
    lo, hi = scene.reference.x_range
    return (x > lo + 6.0 / 50) & (x < hi - 6.0 / 50)


def test_a_lattice_whose_volumes_match_is_not_shifted():
    """Uniform gas on the tube's hexagonal lattice (every volume the lattice cell): no shift
    in the tube's interior (measured 0: round-off), and at most 5.0e-6 l0 per 1e-3 of time
    next to the end blocks (held to 1e-5)."""
    sc = _tube()
    st = _at_rest(sc, sc.state.density)  # the sharp start's density is its mass over the cell
    ctx, _ = _context(sc, st)
    d = np.abs(np.asarray(_shifting(sc).displacement(ctx))) / sc.config.l0
    assert np.all(d[~np.asarray(ctx.moving)] == 0)  # the end blocks never move
    inside = _interior(sc, st)
    print(f"largest shift: {d[inside].max():.1e} l0 inside, {d.max():.1e} l0 at the ends")
    assert d[inside].max() < 1e-15
    assert d.max() < 1e-5


def test_a_volume_jump_at_uniform_pressure_is_shifted_along_the_push():
    """Sod's masses (8x jump) at a uniform density and pressure: the volumes jump 8x where the
    spacing does not, so a uniform pressure pushes the particles next to the jump. The shift
    points along that push (``-(P/rho) <grad 1>^s``) at every shifted particle of the tube's
    interior, and acts within two kernel radii of the jump (measured: up to 5.1 l0)."""
    sc = _tube()
    st = _at_rest(sc, 1.0)
    ctx, _ = _context(sc, st)
    push = np.asarray(ctx.config.material._force(ctx, ctx.rho * ctx.p))
    d = np.asarray(_shifting(sc).displacement(ctx))
    moved = (np.linalg.norm(d, axis=1) > 1e-12 * sc.config.l0) & _interior(sc, st)
    x = np.asarray(st.position)[:, 0]
    assert moved.sum() >= 10 * 12  # measured: every particle of 10 columns
    assert np.all(np.sum(d[moved] * push[moved], axis=1) > 0)
    reach = np.abs(x[moved] - sc.reference.x0).max() / sc.config.l0
    print(f"shifted {moved.sum()} particles, up to {reach:.2f} l0 from the jump")
    # two kernel radii: a neighbour within reach of the jump has its moment matrix changed
    assert reach < 6.0


def test_a_jittered_lattice_relaxes_under_the_shift():
    """The tube's lattice with every gas position jittered by up to 0.1 spacings (uniform,
    seed 0), every volume the lattice cell, a uniform pressure: 400 shifts alone (positions
    only, ``C c dt = 0.05 l0`` each in the left gas, 0.14 l0 in the right, eight times
    lighter) bring the largest push of the uniform pressure in the
    interior from 1.44 to 0.0152 P/(rho l0) (measured; held to 0.023, 1.5x). The particles
    move up to 0.18 l0 on the way."""
    sc = _tube()
    st = _at_rest(sc, sc.state.density)
    fluid = np.asarray(st.kind) == m.FLUID
    jitter = np.random.default_rng(0).uniform(-0.1, 0.1, st.position.shape) / 50
    st = st.replace(position=jnp.asarray(np.asarray(st.position) + fluid[:, None] * jitter))
    st = jax.tree_util.tree_map(jnp.asarray, st)  # traced slots index device arrays only
    inside = _interior(sc, st)
    l0 = sc.config.l0
    # a list with a skin of one l0 holds every pair while no particle moves half of it
    wide = sc.config.replace(skin=1.0)
    idx = neighbor_search(wide, sc.domain).allocate(st.position).idx
    c = float(np.sqrt(sc.params.gamma))  # the left gas's sound speed (P = rho = 1)
    dt = 0.05 * l0 / (float(sc.params.shift_coefficient) * c)

    def context(position):
        state = st.replace(position=position)
        return _material_fields(_pair_context(wide, sc.domain, state, idx, sc.params, dt, True))

    def largest_push(position):
        ctx = context(position)
        push = np.asarray(ctx.config.material._force(ctx, ctx.rho * ctx.p))
        return np.abs(push[inside]).max() * l0

    relax = jax.jit(lambda x: sc.domain.wrap(x + _shifting(sc).displacement(context(x))))
    position = st.position
    for _ in range(400):
        position = relax(position)
    moved = np.abs(np.asarray(sc.domain.displacement(position, st.position))).max() / l0
    first, last = largest_push(st.position), largest_push(position)
    print(f"largest push: {first:.3f} -> {last:.4f} P/(rho l0); moved up to {moved:.2f} l0")
    assert first > 1.0  # the jitter did push (measured 1.44)
    assert moved < 0.5
    assert last < 0.023


def test_the_shift_fades_with_the_pressure_span_within_the_kernel():
    """``f = clip(1 - (P_max/P_min - 1)/span, 0, 1)``: 1 at a uniform pressure, 0.5 where
    neighbouring columns alternate 1 and 1.5 (span 0.5 of the default 1.0), 0 where they
    alternate 1 and 2 (exactly, up to round-off)."""
    sc = _tube()
    shifting = _shifting(sc)
    column = np.round(np.asarray(sc.state.position)[:, 0] / (1.0 / 50)).astype(int)
    for high, expected in ((1.0, 1.0), (1.5, 0.5), (2.0, 0.0), (30.0, 0.0)):
        p = np.where(column % 2, high, 1.0)
        ctx, _ = _context(sc, _at_rest(sc, 1.0, p))
        f = np.asarray(shifting.smooth_pressure(ctx))[np.asarray(ctx.moving)]
        # the clip's value from P_max/P_min in float64: exact up to a few ulps of the ratio
        np.testing.assert_allclose(f, expected, atol=1e-14)


def test_the_shift_moves_positions_only():
    """One step of Sod's sharp start with and without the shift: velocity, density, pressure,
    energy and alpha agree bit for bit, and the positions differ by the shift alone."""
    sc = _tube()
    plain = sc.config.replace(
        effects=tuple(e for e in sc.config.effects if not isinstance(e, fx.ParticleShifting))
    )
    st = sc.state
    idx = neighbor_search(sc.config, sc.domain).allocate(st.position).idx
    with_shift, _ = jax.jit(make_step(sc.config, sc.domain))(st, idx, sc.params, DT)
    without, _ = jax.jit(make_step(plain, sc.domain))(st, idx, sc.params, DT)
    for name in ("velocity", "density", "pressure", "energy", "alpha", "mass"):
        np.testing.assert_array_equal(getattr(with_shift, name), getattr(without, name))
    ctx, _ = _context(sc, st)
    # the shift of the step, after the step has shortened dt by its force criterion
    gap = np.asarray(with_shift.position - without.position)
    assert np.abs(gap).max() > 0
    d = np.asarray(_shifting(sc).displacement(ctx.replace(dt=float(with_shift.time - st.time))))
    # (x + dt u + d) - (x + dt u) is d up to the ulp of the positions (|x| <= 1.1: 2.2e-16)
    np.testing.assert_allclose(gap, d, rtol=0, atol=1e-15)


def test_shifting_is_refused_where_it_cannot_work():
    with pytest.raises(ValueError, match="pressure_span"):
        fx.ParticleShifting(pressure_span=0.0)
    with pytest.raises(ValueError, match="pressure_span"):
        fx.ParticleShifting(pressure_span=True)
    with pytest.raises(ValueError, match="IdealGas"):
        m.Config(dim=2, l0=0.01, effects=(fx.Liquid(), fx.ParticleShifting()))
    with pytest.raises(ValueError, match="shifting"):
        m.scenes.shock_tube(resolution=20, shifting="yes")


def test_shifting_gradient_is_the_derivative_of_the_run():
    """Sod (25 particles, blended start) to t = 0.05, where the shift acts at the contact and in
    the rarefaction: jax.grad of the particles' mean position with respect to
    ``shift_coefficient`` agrees with central differences at h = 1e-3 and 5e-4 relative
    (measured 8.3e-9 and 3.6e-9 relative, the quotients 4.7e-9 apart; held to 1.3e-8)."""
    sc = m.scenes.shock_tube(resolution=25)
    sc = dataclasses.replace(sc, config=sc.config.replace(cg_tol=1e-13))
    t_end = 0.05

    def mean_x(state):
        fluid = state.kind == m.FLUID
        return jnp.sum(jnp.where(fluid, state.position[..., 0], 0.0), -1) / jnp.sum(fluid, -1)

    def loss(c):
        return mean_x(m.simulate(sc, t_end, params=sc.params.replace(shift_coefficient=c)).state)

    c0 = float(sc.params.shift_coefficient)
    ad = float(jax.grad(loss)(c0))
    members = [
        sc.params.replace(shift_coefficient=c0 + s * h * c0) for h in (1e-3, 5e-4) for s in (1, -1)
    ]
    vals = np.asarray(mean_x(m.sweep(sc, t_end, members).state))
    fds = [(vals[0] - vals[1]) / (2e-3 * c0), (vals[2] - vals[3]) / (1e-3 * c0)]
    print(f"d mean x / d shift_coefficient: AD {ad:.10e} FD {fds[0]:.10e} {fds[1]:.10e}")
    assert abs(fds[0]) > 0
    for fd in fds:
        assert abs(ad - fd) <= 1.3e-8 * abs(fd)
