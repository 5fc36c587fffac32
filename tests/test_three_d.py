"""The 3D scenes: the face-centred cubic lattice's constants, a resting tank, a dam break and
Sod's problem in a duct, their pictures and files, and the errors of bad 3D input."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import operators as ops
from mpsas_jax.kernel import lattice_constants, surface_rows
from mpsas_jax.neighbors import build_pairs
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.validation import (
    bottom_pressure,
    dam_break_front,
    front_deviation,
    hydrostatic_bottom_pressure,
    shock_tube_errors,
)


def _pairs(scene):
    pos = jnp.asarray(scene.state.position)
    idx = neighbor_search(scene.config, scene.domain).allocate(pos).idx
    return build_pairs(pos, idx, scene.domain)


def test_fcc_lattice_constants_match_the_tank_lattice():
    """``lattice_constants(3, re, hexagonal=True)`` (the face-centred cubic lattice) is the
    number density and neighbour count an interior particle of the 3D tank has, and the
    tank's particles fill their volume at ``l0^3`` each."""
    scene = m.scenes.hydrostatic(dim=3, resolution=10)
    c, ref = scene.config, scene.reference
    pairs = _pairs(scene)
    x = np.asarray(scene.state.position)
    centre = [ref.width / 2, ref.depth / 2, scene.options["span"] / 2]
    mid = np.argmin(np.sum((x - centre) ** 2, -1))
    for re in (c.re_density, c.re_laplacian):
        w = np.asarray(ops.pair_weights(pairs, re * c.l0))[mid]
        n0, _, count = lattice_constants(3, re, hexagonal=True)
        # the same lattice summed two ways: equal to round-off
        assert np.isclose(w.sum(), n0, rtol=1e-12) and (w > 0).sum() == count
        # and told apart from the cubic lattice (0.74% at 2.1 l0: 14.31 against 14.42)
        assert not np.isclose(n0, lattice_constants(3, re)[0], rtol=1e-3)
    assert np.isclose(c.n0, lattice_constants(3, c.re_density, True)[0])
    # 12 nearest neighbours at sqrt(2) h = 1.1225 l0
    assert lattice_constants(3, 1.2, True)[2] == 12
    fluid_volume = ref.width * ref.depth * scene.options["span"]
    # whole planes fill the block exactly: the two volumes differ by round-off only
    assert np.isclose(scene.num_fluid * c.l0**3, fluid_volume, rtol=1e-12)


def test_fcc_surface_rows_are_the_tank_rows():
    """The free-surface table of the face-centred cubic lattice (``surface_rows``) is what the
    top planes of the 3D tank have: the number density of each plane over ``n0``."""
    scene = m.scenes.hydrostatic(dim=3, resolution=10, periodic_span=True)
    c, ref = scene.config, scene.reference
    w = np.asarray(ops.pair_weights(_pairs(scene), c.re_density * c.l0))
    n = w.sum(1) / c.n0
    x = np.asarray(scene.state.position)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    h = c.l0 / 2 ** (1 / 3)
    away = np.abs(x[:, 0] - ref.width / 2) < ref.width / 4  # far from the side walls
    rows = surface_rows(3, c.re_laplacian, c.re_density, True)
    for k, (_, depth, n_k) in enumerate(rows[:3]):
        # the plane k rows down (planes are h apart, so 0.1 h picks exactly one)
        plane = fluid & away & np.isclose(x[:, 1], ref.depth - depth * c.l0, atol=0.1 * h)
        assert plane.sum() > 0, k
        # the same lattice sum taken on the tank and on the table's half-lattice: round-off
        np.testing.assert_allclose(n[plane], n_k, rtol=1e-10)
    assert rows[0][2] == pytest.approx(0.6668, abs=1e-4)


@pytest.mark.parametrize("dim", [2, 3])
def test_flagged_surface_marks_the_top_row_only(dim):
    """A resting tank's flagged surface (``FreeSurface`` with the scene's ``beta``) is its top
    row of fluid particles, in 2D and in 3D; Koshizuka & Oka's 0.97 would flag the second
    plane of the face-centred cubic lattice too (0.955 n0)."""
    if dim == 3:
        scene = m.scenes.hydrostatic(
            dim=3, resolution=8, periodic_span=True, **m.scenes.PLAIN_LIQUID
        )
    else:
        scene = m.scenes.hydrostatic(resolution=10, **m.scenes.PLAIN_LIQUID)
    c, ref = scene.config, scene.reference
    fs = c.get(m.effects.FreeSurface)
    assert fs.beta == pytest.approx(0.97 if dim == 2 else 0.9326, abs=1e-4)
    w = ops.pair_weights(_pairs(scene), c.re_density * c.l0)
    kind = jnp.asarray(scene.state.kind)
    x = np.asarray(scene.state.position)
    fluid = np.asarray(kind) == m.FLUID
    top = x[:, 1] > x[fluid, 1].max() - 0.1 * c.l0
    away = np.abs(x[:, 0] - ref.width / 2) < ref.width / 2 - 3 * c.l0  # from the side walls
    flags = np.asarray(fs.flags(c, w, kind))
    np.testing.assert_array_equal(flags[fluid & away], top[fluid & away])
    second = np.asarray(dataclasses.replace(fs, beta=0.97).flags(c, w, kind))[fluid & away]
    assert second.sum() == (top[fluid & away].sum() if dim == 2 else 2 * top[fluid & away].sum())


@pytest.fixture(scope="module")
def tank_run():
    jax.config.update("jax_enable_x64", True)
    scene = m.scenes.hydrostatic(dim=3, resolution=8, periodic_span=True)
    return scene, m.simulate(scene, 0.5, save_every=0.05, progress=False)


def test_3d_tank_stays_at_rest(tank_run):
    """The 3D resting tank (8 planes deep, periodic span) holds its hydrostatic bottom pressure
    and stays still for 0.5 s."""
    scene, r = tank_run
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    late = [f for f in r.frames if float(f.time) >= 0.1]
    ratio = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in late]
    speed = max(np.abs(np.asarray(f.velocity)[fluid]).max() for f in r.frames)
    speed /= np.sqrt(ref.g * ref.depth)
    print(f"3D tank: bottom within {np.max(np.abs(np.array(ratio) - 1.0)):.4f}, speed {speed:.4f}")
    # measured: the bottom row within 0.33% of hydrostatic from 0.1 s, and speeds up to 0.0139
    # sqrt(gH) (as the unloaded column takes its load); held to 1.5x both. Plain MPS
    # (PLAIN_LIQUID) misses by 3.2% and reaches 0.069: its top plane's p = 0 puts the surface
    # half a plane low, 1/15 of the head at 8 planes
    assert np.max(np.abs(np.array(ratio) - 1.0)) < 0.005
    assert speed < 0.021
    assert np.asarray(r.state.position).shape[1] == 3


def test_3d_dam_break_front_follows_experiment():
    """A short 3D dam break (resolution 6, periodic span) to T = 1.5: its front stays close to
    Martin & Moyce's and to the 2D front at the same resolution."""
    jax.config.update("jax_enable_x64", True)
    t_end = 1.5 / np.sqrt(2 * 9.81 / 0.146)
    fronts, times = {}, {}
    scenes = {
        3: m.scenes.dam_break(dim=3, resolution=6, periodic_span=True),
        2: m.scenes.dam_break(resolution=6),
    }
    for dim, scene in scenes.items():
        r = m.simulate(scene, t_end, save_every=t_end / 15, progress=False)
        times[dim] = np.array([float(f.time) for f in r.frames])
        fronts[dim] = np.array([dam_break_front(f, scene) for f in r.frames])
    n = min(len(fronts[2]), len(fronts[3]))
    # measured: the fronts 2.5% apart at most, the 3D one 2.3% from experiment on average (2D:
    # 2.8%) at this coarse resolution (82 fluid particles in 2D); held to 1.5x. Plain MPS
    # (PLAIN_LIQUID): 3.6% apart, 4.5% from experiment (2D 2.1%)
    dev = front_deviation(times[3], fronts[3], scenes[3].reference)["mean_relative_deviation"]
    dev2 = front_deviation(times[2], fronts[2], scenes[2].reference)["mean_relative_deviation"]
    gap = np.max(np.abs(fronts[3][:n] - fronts[2][:n]) / fronts[2][:n])
    print(f"3D dam break: fronts {gap:.4f} apart, 3D {dev:.4f} from experiment (2D {dev2:.4f})")
    assert gap < 0.037
    assert dev < 0.035


@pytest.mark.long
def test_3d_sod_in_a_duct():
    """Sod's problem in the 3D duct at 20 particles along the tube: L1(rho) against the exact
    solution, and the flow stays one-dimensional. About 30 s, outside the default run (which
    must stay within 12 minutes): ``pytest -m long``."""
    jax.config.update("jax_enable_x64", True)
    scene = m.scenes.shock_tube(dim=3, resolution=20)
    r = m.simulate(scene, 0.2, progress=False)
    e = shock_tube_errors(r.state, scene)
    fluid = np.asarray(r.state.kind) == m.FLUID
    across = np.abs(np.asarray(r.state.velocity)[fluid, 1:]).max()
    # measured: L1(rho) 0.0275 (2,880 particles; at 50 and 100 in experiments/three_d.json);
    # held to 1.5x. The duct's lattice is symmetric across, so the transverse speed stays at
    # round-off (4e-15)
    assert e["l1_density"] < 0.0413
    assert across < 1e-10


def test_3d_pictures_and_files(tmp_path):
    """``mpsas run hydrostatic --set dim=3`` writes the mid-span slice, the 3D scatter and 3D
    VTU points."""
    meshio = pytest.importorskip("meshio")
    from mpsas_jax.cli import main

    out = tmp_path / "tank3d"
    rc = main(
        ["run", "hydrostatic", "--set", "dim=3", "--set", "resolution=6", "--set",
         "periodic_span=true", "--t-end", "0.01", "--out", str(out), "--frames", "2",
         "--format", "vtu"]
    )  # fmt: skip
    assert rc == 0
    for name in ("snapshots.png", "scatter3d.png"):
        assert (out / name).stat().st_size > 1000
    # the slice holds particles (the mid-plane of 6 planes falls between two of them)
    final = np.load(out / "final.npz")
    sliced = m.plot.mid_slice(final["position"])
    assert 0 < sliced.sum() < len(sliced)
    mesh = meshio.read(sorted((out / "vtu").glob("frame_*.vtu"))[-1])
    assert np.ptp(mesh.points[:, 2]) > 0.1  # the span, not a flat z = 0


def test_scatter3d_refuses_a_2d_frame():
    scene = m.scenes.hydrostatic(resolution=6)
    with pytest.raises(ValueError, match="scatter3d draws 3D frames"):
        m.plot.scatter3d(scene.state)


@pytest.mark.parametrize(
    "build, match",
    [
        (lambda: m.scenes.hydrostatic(dim=4), "dim must be 2 or 3"),
        (lambda: m.scenes.dam_break(dim=3, hexagonal=False), "face-centred cubic"),
        (lambda: m.scenes.dam_break(periodic_span=True), "periodic_span is for dim=3"),
        (lambda: m.scenes.hydrostatic(dim=3, span=-1.0), "span must be > 0"),
        (
            lambda: m.scenes.hydrostatic(dim=3, resolution=6, span=0.1, periodic_span=True),
            "shorter than twice the interaction radius",
        ),
        (lambda: m.scenes.shock_tube(dim=1), "dim must be 2 or 3"),
        (lambda: m.scenes.shock_tube(dim=3, hexagonal=False), "face-centred cubic"),
        (lambda: m.scenes.shock_tube(dim=3, rows=11), "rows must be even"),
    ],
)
def test_bad_3d_input_is_refused(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_periodic_span_needs_an_even_plane_count():
    from mpsas_jax.scenes.base import tank_lattice_3d

    with pytest.raises(ValueError, match="even number of lattice planes"):
        tank_lattice_3d((0.1, 0.1, 0.05), (0.1, 0.1, 0.05), 0.01, 3, 2, periodic_span=True)


def test_3d_resume_is_bit_identical(tmp_path):
    """A 3D tank interrupted one chunk before its end and resumed from its checkpoint ends bit
    for bit as the uninterrupted run."""
    from test_checkpoint import _interrupt_and_resume

    sc = m.scenes.hydrostatic(dim=3, resolution=6, periodic_span=True)
    sc = sc.replace(config=sc.config.replace(chunk_steps=5))
    _interrupt_and_resume(sc, 0.1, tmp_path, 0.02)


@pytest.mark.long
def test_3d_gradient_is_the_derivative_and_vmap_equals_single_runs():
    """Through a short 3D Sod run: ``jax.grad`` with respect to ``av_alpha`` agrees with central
    differences, and ``jax.vmap`` over the two shifted values equals the single runs. About
    20 s (three compiled programs of the 3D duct), outside the default run: ``pytest -m long``."""
    jax.config.update("jax_enable_x64", True)
    sc = m.scenes.shock_tube(dim=3, resolution=8)

    def measure(a):
        st = m.simulate(sc, 0.05, params=sc.params.replace(av_alpha=a)).state
        fluid = st.kind == m.FLUID
        return jnp.sum(jnp.where(fluid, st.density * st.position[:, 0], 0.0)) / jnp.sum(fluid)

    g = float(jax.grad(measure)(0.9))
    h = 1e-4
    shifted = jnp.asarray([0.9 + h, 0.9 - h])
    singles = [float(measure(float(a))) for a in np.asarray(shifted)]
    fd = (singles[0] - singles[1]) / (2 * h)
    # to t = 0.05: from the blended start the artificial viscosity has not acted by t = 0.02,
    # where the run does not depend on av_alpha at all (AD and differences both exactly 0).
    # measured: 1.4e-7 relative at h = 1e-4, below the round-off of the difference (one ulp
    # of the measure over 2h is 2.6e-7 of it); held to 1.5x that ulp
    assert abs(g - fd) <= 4e-7 * abs(fd) and abs(fd) > 0
    # the same steps batched and alone: only the reduction order may differ
    np.testing.assert_allclose(np.asarray(jax.vmap(measure)(shifted)), singles, rtol=1e-12)


def test_3d_walled_tank_holds_its_water():
    """The 3D tank of plain MPS (``PLAIN_LIQUID``) with walls on every side (6 planes deep,
    0.3 s): the bottom row at the hydrostatic pressure, speeds small, and no particle through a
    wall."""
    jax.config.update("jax_enable_x64", True)
    scene = m.scenes.hydrostatic(dim=3, resolution=6, **m.scenes.PLAIN_LIQUID)
    r = m.simulate(scene, 0.3, save_every=0.05, progress=False)
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    late = [f for f in r.frames if float(f.time) >= 0.1]
    ratio = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in late]
    speed = max(np.abs(np.asarray(f.velocity)[fluid]).max() for f in r.frames)
    x = np.asarray(r.state.position)[fluid]
    # measured: the bottom row within 7.3% from 0.1 s, speeds up to 0.086 sqrt(gH) (108 fluid
    # particles); held to 1.5x. With p = 0 on the top plane the surface sits half a plane low,
    # 1/11 of the head at 6 planes (9%): at this depth that sets the bottom row's error
    assert np.max(np.abs(np.array(ratio) - 1.0)) < 0.11
    assert speed / np.sqrt(ref.g * ref.depth) < 0.127
    inside = (
        (x[:, 0] > 0) & (x[:, 0] < ref.width) & (x[:, 2] > 0) & (x[:, 2] < scene.options["span"])
    )
    assert inside.all() and (x[:, 1] > 0).all()


def test_3d_quiet_tank_stays_below_five_hundredths_for_one_second():
    """The quiet tank in 3D (``surface="extrapolated", corrected_projection=True``), 6 planes
    deep with walls on every side, sampled at every step for 1 s: the largest speed stays below
    the 0.05 ``sqrt(gH)`` of a resting tank, and the bottom row at its hydrostatic pressure."""
    jax.config.update("jax_enable_x64", True)
    scene = m.scenes.hydrostatic(
        dim=3, resolution=6, surface="extrapolated", corrected_projection=True, damping=0.0
    )
    r = m.simulate(scene, 1.0, save_every=1e-9, chunk_steps=50, progress=False)
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    speed = max(np.sqrt((np.asarray(f.velocity)[fluid] ** 2).sum(-1)).max() for f in r.frames)
    speed /= np.sqrt(ref.g * ref.depth)
    late = [f for f in r.frames if float(f.time) >= 0.1]
    ratio = np.array(
        [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in late]
    )
    # measured over 168 steps: the largest speed 0.047 sqrt(gH) (at 0.68 s; the flagged surface
    # passes 0.086 by 0.3 s), the bottom row within 3.6% of hydrostatic from 0.1 s. The speed
    # is held to the resting tank's 0.05, only 1.06x the measured value: a quiet 3D tank is the
    # claim; the pressure to 1.5x
    assert speed < 0.05
    assert np.max(np.abs(ratio - 1.0)) < 0.055
