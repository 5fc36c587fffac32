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
    with pytest.raises(ValueError, match="gamma must have shape"):
        m.simulate(scene, 0.01, params=scene.params.replace(gamma=np.ones(2)))
    tank = m.scenes.hydrostatic(resolution=6)
    with pytest.raises(ValueError, match="gravity must have shape"):
        m.simulate(tank, 0.01, params=tank.params.replace(gravity=np.zeros(3)))
    # the params of another scene: named what is missing and what is not used
    with pytest.raises(ValueError, match=r"do not match the scene's effects: missing \['av_alpha'"):
        m.simulate(scene, 0.01, params=tank.params)


def test_params_are_those_of_the_scene_effects():
    """A scene carries exactly the parameters its effects declare, so jax.grad returns those;
    any other name is a clear error that lists the valid ones."""
    gas = m.scenes.shock_tube(resolution=20)
    assert gas.params.names() == [
        "av_alpha", "av_alpha_min", "av_beta", "av_decay", "gamma", "shift_coefficient"
    ]  # fmt: skip
    plain = m.scenes.shock_tube(resolution=20, shifting=False)
    assert "shift_coefficient" not in plain.params.names()
    with_conductivity = m.scenes.shock_tube(resolution=20, conductivity=True)
    assert "av_conductivity" in with_conductivity.params.names()
    dam = m.scenes.dam_break(resolution=8)
    assert dam.params.names() == [
        "damping_viscosity", "gravity", "relaxation", "rest_density", "restitution",
        "sound_speed", "viscosity",
    ]  # fmt: skip
    with pytest.raises(ValueError, match=r"valid names are \['av_alpha'"):
        gas.params.replace(viscosity=1.0)
    with pytest.raises(AttributeError, match="do not use it; its parameters are"):
        _ = gas.params.gravity
    grads = jax.grad(lambda p: p.gamma * p.av_alpha)(gas.params)
    assert grads.names() == gas.params.names()
    # another set of effects, other parameters: those of a removed term go with it
    kept = tuple(e for e in dam.config.effects if not isinstance(e, m.effects.Viscosity))
    dry = dam.replace(config=dam.config.replace(effects=kept))
    assert "viscosity" not in dry.params and float(dry.params.sound_speed) == 1500.0
    with pytest.raises(ValueError, match=r"\['gamma'\] are not used by the effects"):
        m.scenes.Scene(
            name="x",
            config=dam.config,
            domain=dam.domain,
            params=m.Params(gamma=1.4),
            state=dam.state,
            t_end=1.0,
        )


def test_scenes_available_and_unknown():
    assert m.scenes.available() == ["dam_break", "hydrostatic", "noh", "sedov", "shock_tube"]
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
