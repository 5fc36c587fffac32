"""The extrapolated free surface (``surface="extrapolated"``) against hydrostatics.

* the lattice table behind it (:func:`mpsas_jax.kernel.surface_rows`) is what the tank's own
  rows measure;
* the resting tank started at the exact hydrostatic pressure ``rho g (H - y)`` stays there
  through a step (the flagged surface, with ``p = 0`` on the top row, misses it by 0.034
  rho g H, 260x the bound);
* the resting tank with the corrected projection is quiet for 1.5 s, sampled at every step;
* the last two (shorter) steps of a run leave a resting layer at rest;
* the dam break's pressure noise at ``T = 1``.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax import operators as ops
from mpsas_jax.kernel import surface_rows
from mpsas_jax.neighbors import build_pairs
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.validation import (
    bottom_pressure,
    hydrostatic_bottom_pressure,
    pressure_noise,
)


def test_surface_rows_are_the_tank_rows():
    """The table's missing Laplacian share and number density of each row below a flat
    surface equal what the solver's own sums give in the middle of the resting tank (the
    table is built on an unbounded half lattice, the tank from its walls and rows)."""
    scene = m.scenes.hydrostatic()
    c = scene.config
    pos = jnp.asarray(scene.state.position)
    pairs = build_pairs(pos, neighbor_search(c, scene.domain).allocate(pos).idx, scene.domain)
    n = np.asarray(ops.number_density(ops.pair_weights(pairs, c.re_density * c.l0)))
    w_l = np.asarray(ops.pair_weights(pairs, c.re_laplacian * c.l0))
    phi = 1.0 - w_l.sum(-1) / c.n0_laplacian
    x = np.asarray(scene.state.position)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    heights = np.unique(np.round(x[fluid, 1], 9))[::-1]
    rows = surface_rows(c.dim, c.re_laplacian, c.re_density, c.hexagonal)
    assert len(rows) == 4 and rows[-1][0] < 1e-12  # three rows miss neighbours, then none
    middle = fluid & (np.abs(x[:, 0] - 0.5 * scene.reference.width) < 2 * c.l0)
    for k, (phi_k, depth_k, n_k) in enumerate(rows):
        row = middle & (np.abs(x[:, 1] - heights[k]) < 1e-9)
        assert row.sum() >= 2
        np.testing.assert_allclose(phi[row], phi_k, atol=1e-12)
        np.testing.assert_allclose(n[row] / c.n0, n_k, atol=1e-12)
        # the surface lies half a row above the top row: the depth of row k
        assert depth_k * c.l0 == pytest.approx(scene.reference.depth - heights[k], rel=1e-9)


def _one_step_from_hydrostatic(surface):
    if surface == "flagged":
        scene = m.scenes.hydrostatic(**m.scenes.PLAIN_LIQUID)
    else:
        scene = m.scenes.hydrostatic(surface=surface, corrected_projection=True, damping=0.0)
    ref, l0 = scene.reference, scene.config.l0
    x = np.asarray(scene.state.position)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    exact = np.maximum(ref.rho * ref.g * (ref.depth - x[:, 1]), 0.0)
    scene = scene.replace(state=scene.state.replace(pressure=exact))
    r = m.simulate(scene, scene.config.dt_max * (1 + 1e-7), save_every=1e-9, chunk_steps=1)
    f = r.frames[-1]
    assert r.stats["steps"] == 1
    err = (np.asarray(f.pressure) - exact)[fluid] / (ref.rho * ref.g * ref.depth)
    speed = np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)) / np.sqrt(ref.g * ref.depth)
    inner = (x[fluid, 0] > 3 * l0) & (x[fluid, 0] < ref.width - 3 * l0)
    return np.abs(err).max(), np.abs(err[inner]).max(), speed.max()


def test_resting_tank_at_the_hydrostatic_pressure_stays_there():
    """The default tank at rest with ``P = rho g (H - y)`` (``H`` half a row above the top
    row), one step. Measured with the extrapolated surface and the corrected projection: the
    largest pressure error 1.12e-3 rho g H (in the top corners, where the walls above the water
    fill part of the missing neighbourhood), 8.8e-5 more than 3 l0 from the side walls, the
    largest speed 1.0e-3 sqrt(gH); bounds 1.5x those. With ``p = 0`` on the top row (the
    flagged surface, ``_one_step_from_hydrostatic("flagged")``) the same step gives 0.037,
    0.034 and 6.4e-3."""
    worst, inner, speed = _one_step_from_hydrostatic("extrapolated")
    print(f"\nextrapolated: pressure error {worst:.2e} (inner {inner:.2e}), speed {speed:.2e}")
    assert worst <= 1.7e-3
    assert inner <= 1.3e-4
    assert speed <= 1.5e-3


def test_extrapolated_tank_is_quiet_for_one_and_a_half_seconds():
    """The default tank with the extrapolated surface and the corrected projection for 1.5 s,
    a frame after every step. Measured: the largest speed 0.0109 sqrt(gH) (0.0095 within the
    first second; the flagged surface reaches 0.052 there, ``tests/test_liquid.py``), the
    bottom row's pressure over [0.5, 1.5] s 1.0048 of ``rho g (H - y_b)`` on average with a
    standard deviation of 1.15e-4 rho g H. Bounds: 1.5x the speed and the scatter, the mean
    within 0.7% (1.5x its 0.48%)."""
    scene = m.scenes.hydrostatic(surface="extrapolated", corrected_projection=True, damping=0.0)
    r = m.simulate(scene, 1.5, save_every=1e-9, chunk_steps=1)
    ref = scene.reference
    fluid = np.asarray(r.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    speed = np.array(
        [np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() for f in r.frames]
    ) / np.sqrt(ref.g * ref.depth)
    late = t >= 0.5
    pb = np.array([bottom_pressure(f, scene) for f in r.frames])[late]
    exact = np.array([hydrostatic_bottom_pressure(f, scene) for f in r.frames])[late]
    mean, std = pb.mean() / exact.mean(), pb.std() / (ref.rho * ref.g * ref.depth)
    print(
        f"\nextrapolated tank, {len(t) - 1} steps: max speed {speed.max():.4f} (first second "
        f"{speed[t <= 1].max():.4f}) sqrt(gH); bottom pressure {mean:.4f} of hydrostatic, "
        f"std {std:.2e} rho g H"
    )
    assert len(t) > 900
    assert speed.max() <= 0.0164
    assert abs(mean - 1.0) <= 0.007
    assert std <= 1.7e-4
    assert r.stats["cg_residual_max"] <= scene.config.cg_check * scene.config.tolerance(np.float64)


def _periodic_layer(scene):
    """The tank's water and floor, periodic across (no side walls)."""
    st = scene.state
    width = scene.reference.width
    x = np.asarray(st.position)[:, 0]
    keep = (x > 0) & (x < width)
    n = keep.shape[0]
    state = jax.tree_util.tree_map(
        lambda a: a[keep] if getattr(a, "ndim", 0) >= 1 and a.shape[0] == n else a, st
    )
    domain = m.Domain(
        box=(width, scene.domain.box[1]), periodic=(True, False), lower=(0.0, scene.domain.lower[1])
    )
    return dataclasses.replace(scene, state=state, domain=domain)


@pytest.mark.parametrize("steady", [True, False])
def test_the_last_steps_of_a_run_leave_a_resting_layer_at_rest(steady):
    """The quiet layer (no side walls) settling from rest, run to 400.3 steps: the last two
    steps are split evenly (0.65 dt each). Measured: its largest speed falls from 4.9e-5
    sqrt(gH) 50 steps before the end to 3.0e-5 at the end (0.61 of it) with the relaxation on
    the largest step (``Liquid.steady_relaxation``, the extrapolated scenes' default), and
    jumps to 8.2e-4 (17x) with the relaxation on the current step, whose term stiffens as
    ``1/dt^2``. Bound: 0.9 of the earlier speed (1.5x the measured 0.61)."""
    scene = _periodic_layer(
        m.scenes.hydrostatic(surface="extrapolated", corrected_projection=True, damping=0.0)
    )
    c = scene.config
    assert c.material.steady_relaxation
    effects = tuple(
        dataclasses.replace(e, steady_relaxation=steady) if isinstance(e, fx.Liquid) else e
        for e in c.effects
    )
    scene = dataclasses.replace(scene, config=dataclasses.replace(c, effects=effects))
    r = m.simulate(scene, 400.3 * c.dt_max, save_every=50 * c.dt_max)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    before, last = (np.abs(np.asarray(f.velocity)[fluid]).max() for f in r.frames[-2:])
    print(f"\nsteady_relaxation={steady}: {before:.2e} -> {last:.2e} m/s at the end")
    assert r.stats["steps"] == 401
    if steady:
        assert last <= 0.9 * before
    else:
        assert last > 5 * before  # the kick the option removes


def test_dam_break_pressure_is_smooth_with_the_extrapolated_surface():
    """The default dam break (resolution 20) with the extrapolated surface to ``T = 1``: the
    pressure noise (the RMS over the fluid of each particle's pressure minus the mean of its
    fluid neighbours within 2.1 l0) is at most 0.045 rho g a. Measured 0.0400 (0.106 with the
    flagged surface, CG to 1e-8); the bound is the target the method is held to, 1.13x the measure."""
    scene = m.scenes.dam_break(surface="extrapolated", conservative_projection=False, damping=0.0)
    ref = scene.reference
    tau = 1.0 / np.sqrt(2 * ref.g / ref.a)
    r = m.simulate(scene, 1.0 * tau)
    noise = pressure_noise(r.state, scene) / (scene.params.rest_density * ref.g * ref.a)
    print(f"\ndam break, extrapolated surface: pressure noise at T = 1 {noise:.4f} rho g a")
    assert noise <= 0.045


def test_extrapolated_tank_runs_in_float32():
    """The same tank in float32 to t = 0.25 s stays float32 and at rest. Measured: largest
    speed 4.751e-3 sqrt(gH) and the bottom row at 1.00523 of hydrostatic (float64: 4.750e-3
    and 1.00523); bounds 1.5x the speed and the pressure's deviation. A numpy scalar in the
    surface's table would promote the step to float64, and the run would fail to trace."""
    scene = m.scenes.hydrostatic(surface="extrapolated", corrected_projection=True, damping=0.0)
    r = m.simulate(scene, 0.25, dtype="float32")
    assert r.state.position.dtype == np.float32 and r.state.pressure.dtype == np.float32
    ref = scene.reference
    fluid = np.asarray(r.state.kind) == m.FLUID
    speed = np.sqrt(np.sum(np.asarray(r.state.velocity, np.float64)[fluid] ** 2, -1)).max()
    pb = bottom_pressure(r.state, scene) / hydrostatic_bottom_pressure(r.state, scene)
    assert speed / np.sqrt(ref.g * ref.depth) <= 7.1e-3
    assert abs(pb - 1.0) <= 7.8e-3
