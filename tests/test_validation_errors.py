"""Bad input gets a clear ValueError before anything is compiled."""

import numpy as np
import pytest

import mpsas_jax as m


def _with_particle(scene, k_from, shift):
    pos = np.asarray(scene.state.position).copy()
    fluid = np.flatnonzero(np.asarray(scene.state.kind) == m.FLUID)
    pos[fluid[1]] = pos[fluid[0]] + shift
    return scene.replace(state=scene.state.replace(position=pos))


def test_duplicate_particles_are_refused():
    sc = m.scenes.shock_tube(resolution=25)
    with pytest.raises(ValueError, match="duplicate particles"):
        m.simulate(_with_particle(sc, 0, 0.0), 0.01)


def test_overlapping_particles_are_refused():
    sc = m.scenes.shock_tube(resolution=25)
    with pytest.raises(ValueError, match="overlapping particles .*min_spacing"):
        m.simulate(_with_particle(sc, 0, np.array([0.1 * sc.config.l0, 0.0])), 0.01)


@pytest.mark.parametrize(
    "builder, kwargs",
    [
        (m.scenes.dam_break, dict(resolution=200_000)),
        (m.scenes.hydrostatic, dict(resolution=200_000)),
        (m.scenes.shock_tube, dict(resolution=10**8)),
    ],
)
def test_a_run_too_large_for_memory_is_refused_up_front(builder, kwargs):
    with pytest.raises(ValueError, match="GiB .* more than the .* available; lower the resolution"):
        builder(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(left=(-1.0, 0.0, 1.0)), "left state density must be > 0"),
        (dict(right=(0.125, 0.0, 0.0)), "right state pressure must be > 0"),
        (dict(left=(np.nan, 0.0, 1.0)), "left state density must be > 0 and finite"),
        (dict(gamma=1.0), "gamma must be > 1"),
        (dict(x0=1.5), "diaphragm x0 must lie inside x_range"),
        (dict(resolution=0), "resolution must be an integer > 0"),
        (dict(resolution=-5), "resolution must be an integer > 0"),
        (dict(t_end=0.0), "t_end must be > 0"),
        (dict(hexagonal="False"), "hexagonal must be True or False, got 'False'"),
    ],
)
def test_shock_tube_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        m.scenes.shock_tube(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(column=(0.7, 0.3)), "does not fit in the tank"),
        (dict(resolution=0), "resolution must be an integer > 0"),
        (dict(column=(-0.1, 0.2)), "column width must be > 0"),
        (dict(t_end=-1.0), "t_end must be > 0"),
        (dict(hexagonal="maybe"), "hexagonal must be True or False, got 'maybe'"),
    ],
)
def test_dam_break_inputs(kwargs, match):
    with pytest.raises(ValueError, match=match):
        m.scenes.dam_break(**kwargs)


def test_simulate_inputs():
    sc = m.scenes.shock_tube(resolution=25)
    with pytest.raises(ValueError, match="t_end must be > 0"):
        m.simulate(sc, 0.0)
    with pytest.raises(ValueError, match="params must be a mpsas_jax.Params"):
        m.simulate(sc, 0.01, params={"av_alpha": 1.0})
    with pytest.raises(ValueError, match="params.av_beta must have shape"):
        m.simulate(sc, 0.01, params=sc.params.replace(av_beta=(0.0, 0.0, 1.0)))
    with pytest.raises(ValueError, match="unknown parameter name.*valid names"):
        sc.params.replace(alpha=1.0)
    with pytest.raises(ValueError, match="on_cg_failure"):
        m.simulate(sc, 0.01, on_cg_failure="ignore")


def test_hydrostatic_lattice_flag_is_checked():
    with pytest.raises(ValueError, match="hexagonal must be True or False, got 1"):
        m.scenes.hydrostatic(hexagonal=1)


def test_cg_tolerance_by_dtype():
    """``Config.cg_tol``: one number for every dtype, a pair ``(float64, float32)``, or None
    (``(1e-8, 1e-5)``); the dam break's pair is looser in float64 than the resting tank's."""
    base = m.scenes.hydrostatic().config
    assert base.tolerance(np.float64) == 1e-8 and base.tolerance(np.float32) == 1e-5
    one = base.replace(cg_tol=1e-7)
    assert one.tolerance(np.float64) == one.tolerance(np.float32) == 1e-7
    pair = base.replace(cg_tol=[1e-6, 2e-5])
    assert pair.cg_tol == (1e-6, 2e-5)  # stored as a hashable tuple
    assert pair.tolerance(np.float64) == 1e-6 and pair.tolerance(np.float32) == 2e-5
    dam = m.scenes.dam_break(resolution=6).config
    assert dam.tolerance(np.float64) == 1e-6 and dam.tolerance(np.float32) == 1e-5
    for bad in (0.0, -1e-6, (1e-6,), (1e-6,) * 3, (1e-6, 0.0), "1e-6", True):
        with pytest.raises(ValueError, match="cg_tol"):
            base.replace(cg_tol=bad)
