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
