"""The liquid limit of MPS-AS against experiment and hydrostatics.

* hydrostatic tank, the default scene (hexagonal lattice, 340 fluid particles, 20 rows over
  0.2 m) for 1 s, sampled at every step: the bottom row's pressure against
  ``rho g (H - y_b)`` at its own height, its scatter, the largest speed, no interior particle
  on the free surface, every CG solve converged;
* dam break, the default scene (920 fluid particles) against Martin & Moyce (1952): the front
  (the largest-x measure) on average over the points before the far wall, the pressure noise
  at T = 1 and the isolated particles at T = 6;
* long runs (``long``): the dam break through the impact and the sloshing to ``T = 10`` (in a
  tank with 8 a walls), nothing NaN and no particle through a wall; the tank for 10 s, every
  step, held to the still-water aims (speeds, bottom pressure, scatter, volume).
"""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax.validation import (
    bottom_pressure,
    dam_break_front_errors,
    hydrostatic_bottom_pressure,
    isolated_fraction,
    kinetic_energy,
    mean_number_density,
    pressure_noise,
    surface_flags,
)


@pytest.fixture(scope="module")
def tank_run():
    scene = m.scenes.hydrostatic()
    # a frame after every step (652 of them): the bottom pressure is checked at every step
    return scene, m.simulate(scene, 1.0, save_every=1e-9, chunk_steps=1)


def _tank_series(scene, r):
    ref = scene.reference
    fluid = np.asarray(r.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    pb = np.array([bottom_pressure(f, scene) for f in r.frames])
    exact = np.array([hydrostatic_bottom_pressure(f, scene) for f in r.frames])
    speed = np.array(
        [np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() for f in r.frames]
    ) / np.sqrt(ref.g * ref.depth)
    return t, pb, exact, speed


def test_hydrostatic_tank_stays_at_rest(tank_run):
    """The default tank for 1 s, every step: the bottom row's pressure against the hydrostatic
    ``rho g (H - y_b)`` at that row's own height, its step-to-step scatter, and the largest
    speed of any particle at any step.

    Measured over [0.1, 1] s (the pressure is 0 before the first solve and settles within ~20
    steps): the mean relative error +3.6e-4, the worst step 3.9e-4, the standard deviation over
    [0.5, 1] s 4.1e-6 of rho g H; the largest speed 0.0103 sqrt(gH) (at 0.037 s, while the
    unloaded column takes its load; 1.6e-4 after 0.5 s). Bounds 1.5x each. Plain MPS (``PLAIN_LIQUID``: the flagged
    surface, MPS's gradient, no damping) reaches 0.052 sqrt(gH) in the same second and boils
    from about 1 s (``docs/limitations.md``)."""
    scene, r = tank_run
    ref = scene.reference
    rgh = ref.rho * ref.g * ref.depth
    t, pb, exact, speed = _tank_series(scene, r)
    late = t >= 0.1
    rel = pb[late] / exact[late] - 1.0
    std = pb[t >= 0.5].std() / rgh
    print(
        f"\nhydrostatic, {len(t) - 1} steps: P_bottom / rho g (H - y_b) - 1 over [0.1, 1] s: mean "
        f"{rel.mean():+.3e}, worst {np.abs(rel).max():.3e}; std over [0.5, 1] s {std:.3e} rho g H;"
        f" max|u|/sqrt(gH) = {speed.max():.3e} (at {t[np.argmax(speed)]:.3f} s; after 0.5 s "
        f"{speed[t >= 0.5].max():.3e})"
    )
    assert len(t) > 600
    assert abs(rel.mean()) <= 5.4e-4
    assert np.abs(rel).max() <= 5.9e-4
    assert std <= 6.1e-6
    assert speed.max() < 0.0154
    assert speed[t >= 0.5].max() < 2.4e-4
    assert r.stats["cg_residual_max"] <= scene.config.cg_check * scene.config.tolerance(np.float64)


def test_hydrostatic_tank_has_no_interior_surface_particles(tank_run):
    """After 1 s the default tank is still a lattice with a flat top: MPS's free-surface test
    (``validation.surface_flags``, ``FreeSurface``'s thresholds; the scene's own extrapolated
    surface does not flag) marks its top row and no particle deeper than 3 spacings."""
    scene, r = tank_run
    flags = surface_flags(r.state, scene)
    fluid = np.asarray(r.state.kind) == m.FLUID
    y = np.asarray(r.state.position)[:, 1]
    surface_y = y[fluid].max()
    interior = fluid & (y < surface_y - 3 * scene.config.l0)
    assert interior.sum() > 0.6 * fluid.sum()
    assert not flags[interior].any(), np.flatnonzero(flags & interior)
    # and the test can fail: the top row is flagged
    assert flags[fluid & (y > surface_y - 0.5 * scene.config.l0)].all()


@pytest.mark.long
def test_hydrostatic_tank_stays_still_for_ten_seconds():
    """A long run: the default tank for 10 s, every step (6,518 of them). After the first
    second the largest speed stays below 0.01 sqrt(gH), the bottom row's pressure is within 1%
    of ``rho g (H - y_b)`` on average and its standard deviation over [1, 10] s below 1% of
    ``rho g H`` (the still-water aims); no particle gets through a wall, the fluid's mean
    number density stays within 1% of its start (no volume gain), and the kinetic energy
    falls. Measured: 3.36e-5 sqrt(gH), mean 1.00039, std 8.8e-8 rho g H, number
    density 0.9820 -> 0.9822 n0, KE/(M g H) after 1 s at most 9.3e-11 (4.4e-7 in the first
    second). Bounds 1.5x the speed, the
    mean's distance from 1 and the scatter (20 s: ``experiments/still_water.py --conservative``).
    Plain MPS boils here: 0.2-0.35 sqrt(gH) from about 1 s, the bottom pressure's standard
    deviation 0.36-0.43 rho g H (``experiments/long_runs_plain.json``)."""
    scene = m.scenes.hydrostatic()
    r = m.simulate(scene, 10.0, save_every=1e-9, chunk_steps=1)
    assert r.frames[-1].time == pytest.approx(10.0)
    ref = scene.reference
    dx = ref.depth / scene.options["resolution"] / (np.sqrt(3.0) / 2.0)
    past = _inside_the_tank(scene, r.frames, ref.width, dx)
    t, pb, exact, speed = _tank_series(scene, r)
    late = t > 1.0
    rel = pb[late] / exact[late]
    std = pb[late].std() / (ref.rho * ref.g * ref.depth)
    mgh = float(np.asarray(scene.state.mass)[np.asarray(scene.state.kind) == m.FLUID].sum())
    mgh *= ref.g * ref.depth
    ke = np.array([kinetic_energy(f, scene) for f in r.frames]) / mgh
    nd0, nd = mean_number_density(scene.state, scene), mean_number_density(r.state, scene)
    print(
        f"\nhydrostatic 10 s, {len(t) - 1} steps, after 1 s: max|u|/sqrt(gH) "
        f"{speed[late].max():.3e}, P_bottom/rho g (H - y_b) {rel.mean():.5f}, std {std:.3e} "
        f"rho g H; number density {nd0:.4f} -> {nd:.4f} n0; KE/MgH max {ke[late].max():.2e} "
        f"(first second {ke[~late].max():.2e}); deepest excursion past a wall line {past:.3f} dx"
    )
    assert speed[late].max() < 5.0e-5
    assert abs(rel.mean() - 1.0) <= 5.9e-4
    assert std <= 1.3e-7
    assert abs(nd / nd0 - 1.0) <= 0.01
    assert ke[late].max() < ke[~late].max()


def test_dam_break_front_follows_martin_moyce():
    """The default dam break (resolution 20) to ``T = 6``, frames 0.1 T apart: the front against
    Martin & Moyce before the far wall, the pressure noise at ``T = 1`` and the particles
    without a fluid neighbour at ``T = 6`` (the liquid's aims: 0.045 rho g a and 0.5%)."""
    scene = m.scenes.dam_break()
    a = scene.reference.a
    tau = 1.0 / np.sqrt(2 * scene.reference.g / a)
    r = m.simulate(scene, 6.0 * tau, save_every=0.1 * tau)
    T = np.array([f.time for f in r.frames]) / tau
    before = [f for f, Tk in zip(r.frames, T) if Tk <= 3.2 + 1e-9]  # the last point before the wall
    fe = dam_break_front_errors(before, scene)
    rho_g_a = float(scene.params.rest_density) * scene.reference.g * a
    noise = pressure_noise(r.frames[int(np.argmin(np.abs(T - 1.0)))], scene) / rho_g_a
    isolated = isolated_fraction(r.frames[-1], scene)
    print(
        f"\ndam break: front deviation {fe['front_deviation']:.4f} (connected "
        f"{fe['front_deviation_connected']:.4f}) over {len(fe['points'])} points; pressure "
        f"noise at T = 1 {noise:.4f} rho g a; isolated at T = 6 {isolated:.4f} "
        f"({round(isolated * scene.num_fluid)} of {scene.num_fluid})"
    )
    assert len(fe["points"]) >= 8
    # measured 0.0596 (connected water 0.0574), the front ahead of the experiment; the bound is
    # the liquid's aim of 8% (1.34x the measure: the farthest particle sets the front, so the
    # figure carries single-particle noise). Plain MPS (PLAIN_LIQUID) gives 0.1009 here: the
    # pair damping's viscosity slows the surge, and it falls with l0 (docs/limitations.md)
    assert fe["front_deviation"] <= 0.08
    # measured 0.0278 rho g a (plain MPS 0.106) and 2 of 920 isolated (plain 23); bounds 1.5x
    # the noise and one particle more than measured
    assert noise <= 0.042
    assert isolated <= 3.5 / scene.num_fluid
    assert r.stats["cg_residual_max"] <= scene.config.cg_check * scene.config.tolerance(np.float64)


def _inside_the_tank(scene, frames, width, dx):
    """Every frame finite, and no fluid particle through a wall: none reaches the second wall
    layer (one ``dx`` beyond the wall line) on the floor or either side, at any height.
    Returns the largest excursion past a wall line over all frames, in ``dx``."""
    worst = -np.inf
    for f in frames:
        fluid = np.asarray(f.kind) == m.FLUID
        x = np.asarray(f.position)[fluid]
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(np.asarray(f.pressure))), f.time
        assert np.all(np.isfinite(np.asarray(f.velocity))), f.time
        past = max(-x[:, 0].min(), x[:, 0].max() - width, -x[:, 1].min()) / dx
        assert past < 1.0, (f.time, past)
        worst = max(worst, past)
    return worst


@pytest.mark.long
def test_dam_break_runs_to_T10_through_impact_and_sloshing():
    """A long run: the default dam break (resolution 20) to ``T = t sqrt(2g/a) = 10``,
    through the impact on the far wall (T ~ 3.2), the run-up of the jet along it and its fall
    back into the tank: nothing is NaN and no particle gets through a wall.

    The tank's walls are 8 a tall instead of the default 3 a: the jet runs up the far wall to
    2.66 a (within a/4 of it; T ~ 6.3; plain MPS, undamped: 5.3 a) and a single particle of
    spray, thrown from the jet at T ~ 4.5, flies to 6.7 a and lands on the back wall at T ~ 9,
    which the default walls would not keep in the tank. By T = 10 the water at the far wall
    has fallen back to 0.71 a, 0.27 of its peak (the sloshing has turned); the bound is 0.8
    (measured 0.53, 0.26 and 0.27 in three versions of the scheme: it holds the turn, not its
    timing). The run-up's bound, 2 a, is 0.75 of the measure: the damping's viscosity sets it
    (``docs/limitations.md``), and no experiment is held here."""
    a = 0.146
    scene = m.scenes.dam_break(tank=(4 * a, 8 * a))
    width = scene.reference.tank_width
    tau = 1.0 / np.sqrt(2 * scene.reference.g / a)
    r = m.simulate(scene, 10.0 * tau, save_every=0.1 * tau)
    assert r.frames[-1].time == pytest.approx(10.0 * tau)
    past = _inside_the_tank(scene, r.frames, width, a / scene.options["resolution"])
    xs = [np.asarray(f.position)[np.asarray(f.kind) == m.FLUID] for f in r.frames]
    at_wall = np.array([np.max(x[x[:, 0] > width - 0.25 * a, 1], initial=0.0) for x in xs])
    late = [x for x, f in zip(xs, r.frames) if f.time >= 6.0 * tau]
    assert len(late) >= 5
    back = max(np.max(x[(x[:, 0] < 0.25 * a), 1], initial=0.0) for x in late)
    print(
        f"\ndam break to T = 10: {r.stats['steps']} steps, far-wall run-up {at_wall.max() / a:.2f}"
        f" a, at the end {at_wall[-1] / a:.2f} a; back-wall height after T = 6 {back / a:.2f} a, "
        f"deepest excursion past a wall line {past:.3f} dx"
    )
    assert at_wall.max() > 2 * a  # the jet ran up the far wall
    assert at_wall[-1] < 0.8 * at_wall.max()  # and fell back


def test_hexagonal_lattice_constants_match_the_tank_lattice():
    """``lattice_constants(..., hexagonal=True)`` is the number density (and neighbour count)
    an interior particle of the hexagonal tank actually has."""
    import jax.numpy as jnp

    from mpsas_jax import operators as ops
    from mpsas_jax.kernel import lattice_constants
    from mpsas_jax.neighbors import build_pairs
    from mpsas_jax.rollout import neighbor_search

    scene = m.scenes.hydrostatic()
    c = scene.config
    pos = jnp.asarray(scene.state.position)
    pairs = build_pairs(pos, neighbor_search(c, scene.domain).allocate(pos).idx, scene.domain)
    x = np.asarray(pos)
    mid = np.argmin(np.sum((x - [scene.reference.width / 2, scene.reference.depth / 2]) ** 2, -1))
    for re in (c.re_density, c.re_laplacian):
        w = np.asarray(ops.pair_weights(pairs, re * c.l0))[mid]
        n0, _, count = lattice_constants(2, re, hexagonal=True)
        # the same lattice summed two ways: equal to round-off
        assert np.isclose(w.sum(), n0, rtol=1e-12) and (w > 0).sum() == count
        # and distinguishable from the square lattice's constant (0.68% apart at 2.1 l0,
        # 0.35% at 3.1 l0), so the test fails if the square constants were used
        assert not np.isclose(n0, lattice_constants(2, re)[0], rtol=1e-3)
    assert np.isclose(c.n0, lattice_constants(2, c.re_density, True)[0])


def test_wall_normals_point_into_the_tank():
    scene = m.scenes.hydrostatic()
    import jax.numpy as jnp

    from mpsas_jax import operators as ops
    from mpsas_jax.neighbors import build_pairs
    from mpsas_jax.rollout import neighbor_search
    from mpsas_jax.step import Context

    c = scene.config
    pos = jnp.asarray(scene.state.position)
    pairs = build_pairs(pos, neighbor_search(c, scene.domain).allocate(pos).idx, scene.domain)
    kind = np.asarray(scene.state.kind)
    fixed = jnp.asarray(kind != m.FLUID)
    ctx = Context(
        config=c, params=scene.params, state=scene.state, pairs=pairs, dt=1e-3,
        w_n=ops.pair_weights(pairs, c.re_density * c.l0), w_g=None, w_l=None, n=None,
        fixed=fixed, moving=~fixed, solid=None,
    )  # fmt: skip
    nrm = np.asarray(c.get(m.effects.Walls).normals(ctx))
    x = np.asarray(pos)
    width, l0 = scene.reference.width, c.l0
    wall = kind == m.WALL
    floor = wall & (x[:, 1] > -l0) & (x[:, 0] > 4 * l0) & (x[:, 0] < width - 4 * l0)
    side = (x[:, 1] > 4 * l0) & (x[:, 1] < scene.reference.depth)  # away from floor and rim
    left = wall & (x[:, 0] > -l0) & (x[:, 0] < 0) & side
    right = wall & (x[:, 0] < width + l0) & (x[:, 0] > width) & side
    assert floor.sum() >= 8 and left.sum() >= 8 and right.sum() >= 8
    # the floor's fixed neighbours are mirror-symmetric about the vertical: exact to round-off
    np.testing.assert_allclose(nrm[floor], np.tile([0.0, 1.0], (floor.sum(), 1)), atol=1e-12)
    assert np.all(nrm[left, 0] > 0.99) and np.all(nrm[right, 0] < -0.99)


@pytest.mark.parametrize("neumann", [True, False])
def test_floor_wall_pressure_follows_the_hydrostatic_head(neumann):
    """One step from rest: under the middle of the tank the wall layers' pressure keeps growing
    downwards by ``rho g`` per unit depth, as the water's does (``Walls(neumann=True)``). The
    fluid's own equation in the wall rows (``neumann=False``) gives the deeper layers too low a
    pressure, which is how the walls used to pull the resting water into the corners."""

    scene = m.scenes.hydrostatic()
    effects = tuple(
        m.effects.Walls(neumann=neumann) if isinstance(e, m.effects.Walls) else e
        for e in scene.config.effects
    )
    scene = scene.replace(config=scene.config.replace(effects=effects))
    dt = scene.config.dt_max
    st = m.simulate(scene, dt).state
    x = np.asarray(st.position)
    kind, p = np.asarray(st.kind), np.asarray(st.pressure)
    mid = np.abs(x[:, 0] - scene.reference.width / 2) < 2 * scene.config.l0
    rho, g = scene.reference.rho, scene.reference.g
    ys = np.unique(np.round(x[mid & (kind == m.WALL), 1], 9))[::-1]  # wall rows, top down
    layer_p = [p[mid & (kind == m.WALL) & np.isclose(x[:, 1], y)].mean() for y in ys]
    slope = np.diff(layer_p) / np.diff(-ys) / (rho * g)
    if neumann:
        # the wall rows carry the water's pressure along g exactly; what is left is how far
        # the water's own gradient near the floor is from rho g after one step (measured
        # 1.03-1.04 in its bottom rows, 0.974-1.005 in the walls), well inside 0.1; the
        # fluid's-equation wall rows give -0.59
        np.testing.assert_allclose(slope, 1.0, atol=0.1)
    else:
        assert slope.min() < 0.5
