import jax
import numpy as np
import pytest

import mpsas_jax as m


def test_state_and_params_are_pytrees():
    scene = m.scenes.shock_tube(resolution=20)
    leaves = jax.tree_util.tree_leaves(scene.state)
    assert len(leaves) == 9
    doubled = jax.tree_util.tree_map(lambda x: 2 * x, scene.params)
    assert isinstance(doubled, m.Params)
    assert float(doubled.av_alpha) == 2 * float(scene.params.av_alpha)


def test_params_replace_rejects_unknown_names():
    with pytest.raises(ValueError, match="valid names are"):
        m.Params().replace(alpha=1.0)


def test_scene_replace_accepts_param_names():
    scene = m.scenes.shock_tube(resolution=20)
    s2 = scene.replace(av_alpha=0.5)
    assert float(s2.params.av_alpha) == 0.5
    with pytest.raises(ValueError, match="unknown Scene field"):
        scene.replace(bogus=1)


def test_simulate_checks_params_structure():
    scene = m.scenes.shock_tube(resolution=20)
    with pytest.raises(ValueError, match="must be a mpsas_jax.Params"):
        m.simulate(scene, 0.01, params={"av_alpha": 1.0})
    with pytest.raises(ValueError, match="gravity must have shape"):
        m.simulate(scene, 0.01, params=scene.params.replace(gravity=np.zeros(3)))


def test_scenes_available_and_unknown():
    assert m.scenes.available() == ["dam_break", "hydrostatic", "shock_tube"]
    with pytest.raises(ValueError, match="valid scenes are"):
        m.scenes.get("nope")


def test_float32_run_keeps_dtype():
    scene = m.scenes.shock_tube(resolution=40)
    r = m.simulate(scene, 0.01, dtype="float32")
    assert r.state.position.dtype == np.float32
    assert np.all(np.isfinite(np.asarray(r.state.pressure)))


@pytest.mark.parametrize(
    "build",
    [
        lambda: m.scenes.dam_break(resolution=6),
        lambda: m.scenes.shock_tube(resolution=20),
        lambda: m.scenes.hydrostatic(resolution=6, depth=0.06, width=0.06),
    ],
    ids=["dam_break", "shock_tube", "hydrostatic"],
)
def test_float32_run_stays_float32(build):
    """No float64 leaks into a float32 run (a NumPy float64 in the config once promoted the
    liquid's time step, and with it the pressure solve, to float64)."""
    scene = build()
    r = m.simulate(
        scene,
        5 * scene.config.dt_max if scene.name != "shock_tube" else 0.01,
        dtype=np.float32,
        max_steps=5,
    )
    for name in ("position", "velocity", "density", "pressure", "energy", "time"):
        assert getattr(r.state, name).dtype == np.float32, name


def test_config_numbers_are_plain_python():
    c = m.Config(
        dim=2,
        l0=np.float64(0.1),
        dt_max=np.float64(1e-3),
        chunk_steps=np.int64(7),
        effects=(m.effects.IdealGas(),),
    )
    assert type(c.l0) is float and type(c.dt_max) is float and type(c.chunk_steps) is int
