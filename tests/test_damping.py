"""The liquid's pair damping (``effects.PairDamping``): a linear artificial viscosity along each
pair, ``nu_d (lap u + 2 grad div u)`` in the continuum, that conserves momentum and leaves
rigid motions alone."""

import jax
import numpy as np
import pytest
from helpers import params_of
from test_effects import periodic_gas

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.validation import (
    bottom_pressure,
    dam_break_front_errors,
    hydrostatic_bottom_pressure,
    isolated_fraction,
    pressure_noise,
)


def _with_damping(velocity, nu, n=16):
    """The periodic gas of ``test_effects`` (conservative form) with the pair damping at
    ``nu``."""
    effects = [fx.IdealGas(), fx.PairDamping()]
    scene = periodic_gas(effects, n=n, velocity=velocity)
    return scene.replace(params=params_of(effects, damping_viscosity=nu))


def _hexagonal_shear(nu, columns=16, rows=18):
    """``u_x = U sin(2 pi y/L)`` on a periodic hexagonal lattice (the liquid's) of unit width,
    in the difference-form gas (which keeps an inviscid shear exactly), with the damping."""
    dx = 1.0 / columns
    pos, _, dy = m.scenes.strip_lattice(np.arange(columns), rows, dx)
    height = rows * dy
    vel = np.stack([0.01 * np.sin(2 * np.pi * pos[:, 1] / height), 0 * pos[:, 1]], -1)
    n = len(pos)
    l0 = float(np.sqrt(dx * dy))
    state = m.scenes.make_state(
        pos, vel, np.ones(n), np.ones(n), np.full(n, 1 / 0.4), np.full(n, l0**2),
        np.zeros(n, np.int32),
    )  # fmt: skip
    effects = (fx.IdealGas(conservative=False), fx.PairDamping())
    config = m.Config(dim=2, l0=l0, effects=effects, cfl=0.2, dt_max=1.0, hexagonal=True)
    domain = m.Domain(box=(1.0, height), periodic=(True, True))
    params = params_of(effects, damping_viscosity=nu)
    scene = m.scenes.Scene(
        name="shear", config=config, domain=domain, params=params, state=state, t_end=0.1
    )
    return scene, 2 * np.pi / height


def _ke(velocity):
    return float(np.sum(np.asarray(velocity) ** 2))


def test_pair_damping_decays_a_shear_wave_at_its_viscosity():
    """``u_x = U sin(2 pi y)``: divergence-free, so the damping acts as the viscosity ``nu_d``
    and the kinetic energy decays as ``exp(-2 nu_d k^2 t)`` (on the hexagonal lattice, whose
    fourth moments are isotropic). Measured 0.73% above that decay, the rate 1.7% slow, at 18
    rows per wavelength (the MPS Laplacian's own error); bound 1.1%. On the square lattice
    the rate is 5.2% slow."""
    nu, t = 0.05, 0.1
    scene, k = _hexagonal_shear(nu)
    r = m.simulate(scene, t)
    decay = _ke(r.state.velocity) / _ke(scene.state.velocity)
    exact = np.exp(-2 * nu * k**2 * t)
    print(f"decay {decay:.5f}, exact {exact:.5f}")
    assert decay == pytest.approx(exact, rel=0.011)


def test_pair_damping_conserves_momentum_and_spares_rigid_motion():
    """Random velocities: momentum is kept to round-off and kinetic energy only falls; a
    uniform translation is not damped at all."""
    rng = np.random.default_rng(0)
    noise = lambda p: 0.01 * rng.standard_normal(p.shape)  # noqa: E731
    scene = _with_damping(noise, 0.05)
    st = jax.tree_util.tree_map(np.asarray, scene.state)
    r = m.simulate(scene, 0.02, save_every=0.005)
    p0 = st.velocity.sum(0)
    kes = [_ke(f.velocity) for f in r.frames]
    for f in r.frames:
        # pairwise equal and opposite: momentum changes by round-off only (|p0| ~ 0.2)
        np.testing.assert_allclose(np.asarray(f.velocity).sum(0), p0, atol=1e-13)
    assert all(b <= a for a, b in zip(kes, kes[1:])) and kes[-1] < 0.9 * kes[0]
    moving = _with_damping(lambda p: np.tile([0.01, -0.02], (len(p), 1)), 0.05)
    out = m.simulate(moving, 0.02)
    u = np.asarray(out.state.velocity)
    # no relative velocity, no damping: the translation stays to round-off (u ~ 1e-2)
    np.testing.assert_allclose(u, np.broadcast_to([0.01, -0.02], u.shape), rtol=0, atol=1e-14)


def test_damping_option_sets_the_scene_viscosity():
    """``damping=alpha`` adds the term with ``nu_d = alpha l0^2/dt_max``; 0 leaves it out;
    a negative or non-numeric value is refused."""
    scene = m.scenes.hydrostatic(damping=0.05)
    c = scene.config
    assert c.has(fx.PairDamping)
    assert float(scene.params.damping_viscosity) == pytest.approx(0.05 * c.l0**2 / c.dt_max)
    assert not m.scenes.dam_break(damping=0).config.has(fx.PairDamping)
    default = m.scenes.dam_break()  # the scenes' default is the measured damping
    assert default.config.has(fx.PairDamping) and default.options["damping"] == 0.05
    for bad in (-0.1, float("nan"), "0.1"):
        with pytest.raises(ValueError, match="damping must be a number >= 0"):
            m.scenes.dam_break(damping=bad)


def test_damped_quiet_tank_stays_at_rest():
    """The quiet tank (extrapolated surface, corrected projection) with the scenes' damping
    for 2 s, every step. Without it the largest speed passes 0.01 sqrt(gH) at 1.08 s and is
    0.020 over (1, 2] s; with it, measured 7.6e-5 over (1, 2] s and the bottom row's
    mean 1.00495 of hydrostatic; bounds 1.5x the speed and the mean's distance from 1."""
    scene = m.scenes.hydrostatic(
        surface="extrapolated", corrected_projection=True, damping=m.scenes.liquid.DAMPING
    )
    r = m.simulate(scene, 2.0, save_every=1e-9, chunk_steps=1, progress=False)
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    late = [f for f, ti in zip(r.frames, t) if ti > 1.0]
    speed = max(np.linalg.norm(np.asarray(f.velocity)[fluid], axis=-1).max() for f in late)
    speed /= np.sqrt(ref.g * ref.depth)
    pb = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in late]
    print(f"largest speed over (1, 2] s {speed:.3e}, bottom {np.mean(pb):.5f} +- {np.std(pb):.1e}")
    assert speed <= 1.15e-4
    assert abs(np.mean(pb) - 1.0) <= 0.0075


@pytest.mark.long  # 25 s; the default run keeps to about 11 minutes
def test_damped_dam_break_is_smooth_and_holds_together():
    """The dam break (resolution 20, extrapolated surface) with the scenes' damping, frames
    every 0.05 T to T = 6. Measured: pressure noise at T = 1 0.0192 rho g a (0.035
    undamped; the aim is 0.045), isolated particles at T = 6 1 of 920 (2.2%; the aim
    0.5%), and the front 5.3% ahead of Martin & Moyce to T = 2.8 (11.1%): the
    damping's viscosity slows the surge. Bounds 1.5x each (the isolated share: one particle
    more)."""
    scene = m.scenes.dam_break(
        surface="extrapolated", conservative_projection=False, damping=m.scenes.liquid.DAMPING
    )
    ref = scene.reference
    tau = 1.0 / np.sqrt(2 * ref.g / ref.a)
    r = m.simulate(scene, 6.0 * tau, save_every=0.05 * tau, progress=False)
    T = np.array([f.time for f in r.frames]) / tau
    rho_g_a = float(scene.params.rest_density) * ref.g * ref.a
    noise = pressure_noise(r.frames[int(np.argmin(np.abs(T - 1.0)))], scene) / rho_g_a
    isolated = isolated_fraction(r.frames[-1], scene)
    early = [f for f, ti in zip(r.frames, T) if ti <= 2.85]
    front = dam_break_front_errors(early, scene)["front_deviation"]
    print(f"noise {noise:.4f}, isolated {isolated:.4f}, front {front:.4f}")
    assert noise <= 0.029
    assert isolated <= 2.5 / 920
    assert front <= 0.079
