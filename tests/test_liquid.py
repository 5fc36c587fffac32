"""The liquid limit of MPS-AS against experiment and hydrostatics.

* hydrostatic tank, the default scene (hexagonal lattice, 340 fluid particles, 20 rows over
  0.2 m) for 1 s, sampled at every step: the bottom row's pressure against
  ``rho g (H - y_b)`` at its own height, its scatter, the largest speed, no interior particle
  on the free surface, every CG solve converged;
* dam break, the default scene (920 fluid particles) against Martin & Moyce (1952): the front
  (the largest-x measure) on average over the points before the far wall;
* long runs (``slow``): the dam break through the impact and the sloshing to
  ``T = 10`` (in a tank with 8 a walls) and the tank for 10 s: nothing is NaN, no particle gets
  through a wall, and the bottom pressure does not drift; the tank's oscillation about its mean
  is a known defect (strict xfail).
"""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax.validation import (
    bottom_pressure,
    dam_break_front_errors,
    hydrostatic_bottom_pressure,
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
    steps): the mean relative error -0.83%, the worst step 2.66%, the standard deviation over
    [0.5, 1] s 0.18% of rho g H; bounds 1.5x those. The largest speed is 0.0517 sqrt(gH); its
    bound, 0.062, is 1.2x that (a 20% slip fails). That it is above 0.05 at all is the tank's
    known noise growth (docs/limitations.md), which sampling every step shows (frames every 0.05 s
    gave 0.037): the strict xfail below holds the 0.05 target."""
    scene, r = tank_run
    ref = scene.reference
    rgh = ref.rho * ref.g * ref.depth
    t, pb, exact, speed = _tank_series(scene, r)
    late = t >= 0.1
    rel = pb[late] / exact[late] - 1.0
    std = pb[t >= 0.5].std() / rgh
    over = t[speed >= 0.05]
    print(
        f"\nhydrostatic, {len(t) - 1} steps: P_bottom / rho g (H - y_b) - 1 over [0.1, 1] s: mean "
        f"{rel.mean():+.4f}, worst {np.abs(rel).max():.4f}; std over [0.5, 1] s {std:.4f} rho g H; "
        f"max|u|/sqrt(gH) = {speed.max():.4f} (first above 0.05 at "
        f"{over[0] if over.size else float('nan'):.3f} s)"
    )
    assert len(t) > 600
    assert abs(rel.mean()) <= 0.0125
    assert np.abs(rel).max() <= 0.04
    assert std <= 0.0027
    assert speed.max() < 0.062
    assert r.stats["cg_residual_max"] <= scene.config.cg_check * scene.config.tolerance(np.float64)


@pytest.mark.xfail(
    strict=True,
    reason="known defect (docs/limitations.md): particle-scale noise grows in the resting "
    "tank from about 1 s; sampled at every step the largest speed within the first second is "
    "0.0517 sqrt(gH)",
)
def test_hydrostatic_tank_stays_below_five_hundredths_for_one_second(tank_run):
    scene, r = tank_run
    assert _tank_series(scene, r)[3].max() < 0.05


def test_hydrostatic_tank_has_no_interior_surface_particles(tank_run):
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


@pytest.fixture(scope="module")
def long_tank_run():
    scene = m.scenes.hydrostatic()
    # a frame about every 5 steps (1,300 of them; the step is 1.53 ms): the bottom pressure
    # oscillates from step to step (see the xfail below), and a mean over 0.05 s frames (130)
    # has a standard error of about 5% of rho g H, the size of the drift to detect; from every
    # 5th step the late mean's standard error over 0.5 s blocks is 1.6% (measured)
    r = m.simulate(scene, 10.0, save_every=7.5e-3, chunk_steps=5)
    ref = scene.reference
    rgh = ref.rho * ref.g * ref.depth
    t = np.array([f.time for f in r.frames])
    pb = np.array([bottom_pressure(f, scene) for f in r.frames]) / rgh
    fluid = np.asarray(r.state.kind) == m.FLUID
    speed = np.array(
        [np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() for f in r.frames]
    ) / np.sqrt(ref.g * ref.depth)
    return scene, r, t, pb, speed


@pytest.mark.long
def test_hydrostatic_tank_ten_seconds_without_drift(long_tank_run):
    """A long run: the default tank for 10 s. Nothing is NaN, no particle gets through
    a wall, and the bottom pressure does not drift: its mean over the last 5 s is within 5% of
    its mean over the first 0.5 s (the frames after the start, whose pressure is 0 before the
    first solve; and of the hydrostatic ``rho g (H - y)`` at the bottom
    particles' depth) within the scatter of the boiling state, and so does a straight line
    fitted through all 10 s. The oscillation about that mean is another matter (the xfail below)."""
    scene, r, t, pb, speed = long_tank_run
    assert r.frames[-1].time == pytest.approx(10.0)
    dx = scene.reference.depth / scene.options["resolution"] / (np.sqrt(3.0) / 2.0)
    past = _inside_the_tank(scene, r.frames, scene.reference.width, dx)
    start, late = pb[(t > 0.0) & (t <= 0.5)].mean(), pb[t >= 5.0].mean()
    slope = np.polyfit(t[t > 0], pb[t > 0], 1)[0]
    blocks = [pb[(t >= 5.0 + 0.5 * k) & (t < 5.5 + 0.5 * k)].mean() for k in range(10)]
    y0 = np.asarray(scene.state.position)[:, 1]
    fluid0 = np.asarray(scene.state.kind) == m.FLUID
    bottom0 = fluid0 & (y0 < scene.config.l0)
    hydro = 1.0 - y0[bottom0].mean() / scene.reference.depth  # rho g (H - y) / rho g H
    print(
        f"\nhydrostatic 10 s: P_bottom/rho g H first 0.5 s {start:.4f}, last 5 s {late:.4f} "
        f"(block standard error {np.std(blocks) / np.sqrt(10):.4f}; hydrostatic at that "
        f"depth {hydro:.4f}), fitted change over 10 s {10 * slope:+.4f}; "
        f"std over the last 5 s {pb[t >= 5.0].std():.4f}, max|u|/sqrt(gH) {speed.max():.3f}, "
        f"deepest excursion past a wall line {past:.3f} dx"
    )
    # From about 1 s the tank boils (the xfail below), and the boiling state is chaotic: the
    # late mean and the fitted change are those of one realisation. Measured over five (this
    # run, the same run with the operators' sums in another order, and three with the fluid
    # moved by 1e-9 l0 at random): late/start - 1 from -0.007 to +0.051, the fitted change
    # from -0.015 to +0.063, late/hydrostatic - 1 from -0.015 to +0.043. The bounds are 1.5x
    # the largest of each; a drift of the mean beyond that scatter still fails.
    assert abs(late / start - 1.0) <= 0.077
    assert abs(late / hydro - 1.0) <= 0.065
    assert abs(10.0 * slope) <= 0.095


@pytest.mark.long
@pytest.mark.xfail(
    strict=True,
    reason="known defect (docs/limitations.md): particle-scale noise grows under the "
    "hydrostatic pressure from about 1 s (it starts in the top rows, strongest at the walls) "
    "and saturates near 0.2-0.35 sqrt(gH); the free-surface flags then flip for 1-5 particles "
    "a step, and the bottom pressure oscillates about its undrifted mean with a standard "
    "deviation of 0.36-0.43 rho g H from step to step (measured: max speed 0.32 sqrt(gH))",
)
def test_hydrostatic_tank_ten_seconds_stays_quiet(long_tank_run):
    """The same run held to the 1 s test's quietness: speeds below 0.05 sqrt(gH) and the bottom
    pressure's standard deviation over the last 5 s within 5% of rho g H."""
    scene, r, t, pb, speed = long_tank_run
    assert speed.max() < 0.05
    assert pb[t >= 5.0].std() <= 0.05


def test_dam_break_front_follows_martin_moyce():
    scene = m.scenes.dam_break()
    a = scene.reference.a
    t_end = 3.2 / np.sqrt(2 * scene.reference.g / a)  # past the last point before the far wall
    r = m.simulate(scene, t_end, save_every=t_end / 32)
    fe = dam_break_front_errors(r.frames, scene)
    print(
        f"\ndam break: front deviation {fe['front_deviation']:.4f} (connected "
        f"{fe['front_deviation_connected']:.4f}) over {len(fe['points'])} points"
    )
    assert len(fe["points"]) >= 8
    # measured 0.1009 (connected water 0.0943; 0.1025 and 0.0928 with CG to 1e-8 instead of
    # the scene's 1e-6), the front ahead of the experiment; 10% above.
    # The farthest particle sets the front, so the figure carries single-particle noise: the
    # same run with the density error added on top of the carried pressure (a change of
    # 1/(c dt)^2 weight) gives 0.0988 to T = 2.8, against 0.111 to T = 2.8 for this one
    # (experiments/finite_sound_speed.json)
    assert fe["front_deviation"] <= 0.111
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
    5.3 a (within a/4 of it; T ~ 7.8) and single particles above it to 6.2 a, which the default
    walls would not keep in the tank. By T = 10 the water at the far wall has fallen back to
    1.4 a, 0.26 of its peak (the sloshing has turned); the bound is 0.8 (measured 0.53 and 0.26
    in two versions of the scheme: it holds the turn, not its timing)."""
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
    assert at_wall.max() > 3 * a  # the jet ran up the far wall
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
