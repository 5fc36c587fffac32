"""The liquid at a finite sound speed: one pressure equation from c = 20 m/s to c -> inf
(``docs/method.md``, the liquid's density-error relaxation)."""

import dataclasses

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.kernel import compression_response, lattice_constants
from mpsas_jax.validation import (
    bottom_pressure,
    compression_front_speed,
    hydrostatic_bottom_pressure,
)


def _column(surface, state_relaxation=True, c=30.0):
    """The default tank (20 rows, 0.2 m) as a column at rest and at p = 0 when gravity starts,
    at sound speed ``c`` and a time step of ``0.25 l0/c``, to ``0.9 H/c``: with MPS's gradient
    and no damping, on the ``surface`` given, or the scene's default set-up (``"default"``)."""
    if surface == "default":
        scene = m.scenes.hydrostatic()
    else:
        scene = m.scenes.hydrostatic(surface=surface, conservative_projection=False, damping=0.0)
    effects = tuple(
        dataclasses.replace(e, state_relaxation=state_relaxation) if isinstance(e, fx.Liquid) else e
        for e in scene.config.effects
    )
    config = scene.config.replace(effects=effects, dt_max=0.25 * scene.config.l0 / c)
    scene = scene.replace(config=config)
    t_end = 0.9 * scene.reference.depth / c
    r = m.simulate(
        scene, t_end, params=scene.params.replace(sound_speed=c), save_every=1e-12, chunk_steps=10
    )
    return compression_front_speed(r.frames, scene) / c


def test_compression_response_is_the_lattice_number_density_answer():
    """``chi = (n0 + N)/(d n0)``: the number density of a lattice compressed by ``1 - eps``
    rises by ``chi d eps`` to first order (here by a central difference at eps = 1e-6)."""
    for dim, re, hexagonal in ((2, 2.1, False), (2, 2.1, True), (3, 2.1, False)):
        n0 = lattice_constants(dim, re, hexagonal)[0]
        eps = 1e-6
        # the compressed lattice of unit spacing is the unit lattice seen with re/(1 - eps)
        up = lattice_constants(dim, re / (1 - eps), hexagonal)[0]
        down = lattice_constants(dim, re / (1 + eps), hexagonal)[0]
        chi = (up - down) / (2 * eps) / (dim * n0)
        assert chi == pytest.approx(compression_response(dim, re, hexagonal), rel=1e-6)


@pytest.mark.parametrize(
    # the extrapolated surface's front under -m long (the default run keeps to about 10 minutes)
    "surface",
    [
        "flagged",
        pytest.param("extrapolated", marks=pytest.mark.long),
        "default",
    ],
)
def test_compression_front_runs_at_the_sound_speed(surface):
    """Gravity starts on a column at rest: the front that runs up from the floor moves at c
    (c = 30 m/s). Measured: 1.0047 c (flagged surface, relaxation 0.05), 0.9934 c
    (extrapolated, 0.01) and 0.9965 c (the default set-up: extrapolated, conservative
    projection, damping); with the density error added on top of the carried pressure instead
    of relaxing it toward the equation of state, 1.25 c (flagged). Held to 1.5x the measured
    error of each."""
    speed = _column(surface)
    print(f"{surface}: front speed {speed:.4f} c")
    bound = {"flagged": 0.007, "extrapolated": 0.01, "default": 0.0053}[surface]
    assert abs(speed - 1.0) <= bound


def test_preload_holds_the_equation_of_state():
    """The preloaded tank at 30 m/s: every fluid particle at least 3 l0 from the surface, the
    walls and the floor carries the pressure its number density gives through the liquid's
    equation of state, ``p = c^2 (n - n0)/(chi n0)``, to within 1e-3 (measured 6.8e-4 off:
    second order in ``g H/c^2 = 2.2e-3``; against 0 unloaded), and the column is shorter by
    what its weight compresses it, ``g H^2/(2 c^2)`` to first order."""
    c = 30.0
    scene = m.scenes.hydrostatic(sound_speed=c, preloaded=True)
    unloaded = m.scenes.hydrostatic()
    cfg, ref = scene.config, scene.reference
    x = np.asarray(scene.state.position)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    re = cfg.re_density * cfg.l0
    d = np.sqrt(((x[:, None] - x[None]) ** 2).sum(-1))
    inside = (d > 0) & (d < re)
    n = np.where(inside, re / np.where(inside, d, 1.0) - 1.0, 0.0).sum(1)
    chi = compression_response(2, cfg.re_density, True)
    p = np.asarray(scene.state.pressure) / ref.rho
    margin = 3 * cfg.l0
    deep = fluid & (x[:, 1] > margin) & (x[:, 1] < ref.depth - margin)
    deep &= (x[:, 0] > margin) & (x[:, 0] < ref.width - margin)
    assert deep.sum() >= 50
    eos = c**2 * (n - cfg.n0) / (chi * cfg.n0)
    assert np.max(np.abs(eos[deep] / p[deep] - 1.0)) <= 1e-3
    top, top0 = x[fluid, 1].max(), np.asarray(unloaded.state.position)[fluid, 1].max()
    shortening = ref.g * ref.depth**2 / (2 * c**2)
    assert top0 - top == pytest.approx(shortening, rel=0.05)
    assert float(scene.params.sound_speed) == c


def _quiet_tank_at(c, body_force_head, t_end=2.0):
    """The quiet tank (extrapolated surface, corrected projection), preloaded at ``c``, sampled
    every step: largest fluid speed / sqrt(gH) and bottom pressure / rho g (H - y_b)."""
    scene = m.scenes.hydrostatic(
        surface="extrapolated",
        corrected_projection=True,
        damping=0.0,
        sound_speed=c,
        preloaded=True,
    )
    effects = tuple(
        dataclasses.replace(e, body_force_head=True)
        if body_force_head and isinstance(e, fx.ExtrapolatedSurface)
        else e
        for e in scene.config.effects
    )
    scene = scene.replace(config=scene.config.replace(effects=effects))
    r = m.simulate(scene, t_end, save_every=1e-9, chunk_steps=1, progress=False)
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    speed = [np.linalg.norm(np.asarray(f.velocity)[fluid], axis=-1).max() for f in r.frames]
    pb = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in r.frames]
    return np.array(speed) / np.sqrt(ref.g * ref.depth), np.array(pb)


@pytest.mark.parametrize(
    "body_force_head",
    # the surface value from gravity under -m long (the default run keeps to about 10 minutes)
    [False, pytest.param(True, marks=pytest.mark.long)],
    ids=["gradient_head", "gravity_head"],
)
def test_quiet_tank_holds_for_two_seconds_at_30_m_s(body_force_head):
    """The quiet tank at c = 30 m/s, preloaded, for 2 s (every step): largest speed below
    0.05 sqrt(gH) and bottom pressure within 5% of hydrostatic. Measured: 0.0212 and within
    0.81% (surface value from the last step's gradient), 0.0223 and within 0.57% (from
    gravity); unloaded at p = 0 the bottom pressure swings to 0.12-1.53 of hydrostatic in the
    first 0.5 s and the largest speed reaches 0.066 (``experiments/finite_sound_speed.json``).
    Held to 1.5x the measured figures."""
    speed, pb = _quiet_tank_at(30.0, body_force_head)
    print(f"max speed {speed.max():.4f}, bottom p [{pb.min():.4f}, {pb.max():.4f}]")
    bound_speed, bound_p = (0.032, 0.012) if not body_force_head else (0.033, 0.0086)
    assert speed.max() <= bound_speed
    assert np.max(np.abs(pb - 1.0)) <= bound_p


def test_preload_rejects_bad_input():
    with pytest.raises(ValueError, match="sound_speed"):
        m.scenes.hydrostatic(sound_speed=-30.0, preloaded=True)
    with pytest.raises(ValueError, match="preloaded"):
        m.scenes.hydrostatic(preloaded="yes")
