"""No recompilation between chunks, or between runs of scenes of the same shape.

XLA compilations are counted with JAX's public monitoring hooks (the backend-compile duration
event), so the test sees every compile, including ones outside :mod:`mpsas_jax`'s own cache. A
program read back from the persistent compilation cache (the test run shares one between its
processes, ``tests/conftest.py``) counts too: it was looked up because no compiled program in
memory served the call.
"""

import jax
import pytest

import mpsas_jax as m

_EVENTS: list = []
_RECORDING = [False]


def _listener(name, duration, **kwargs):
    if _RECORDING[0] and "backend_compile" in name:
        _EVENTS.append(name)


def _hit_listener(name, **kwargs):
    if _RECORDING[0] and name == "/jax/compilation_cache/cache_hits":
        _EVENTS.append(name)


jax.monitoring.register_event_duration_secs_listener(_listener)
jax.monitoring.register_event_listener(_hit_listener)


def _compiles(fn):
    _EVENTS.clear()
    _RECORDING[0] = True
    try:
        out = fn()
    finally:
        _RECORDING[0] = False
    return out, len(_EVENTS)


def test_second_scene_of_the_same_shape_does_not_recompile():
    first = m.scenes.shock_tube(resolution=40)
    # different pressures (the same densities and no velocity, so the same particle layout) and a
    # different gamma: the same shapes, different values
    second = m.scenes.shock_tube(resolution=40, left=(1.0, 0.0, 2.0), right=(0.125, 0.0, 0.5))
    assert second.state.position.shape == first.state.position.shape
    assert second.config == first.config and second.domain == first.domain
    second = second.replace(params=second.params.replace(gamma=1.6))
    r1, n1 = _compiles(lambda: m.simulate(first, 0.03, chunk_steps=8))
    assert r1.stats["chunks"] >= 2  # several chunks of one compiled program
    assert n1 >= 1  # the counter sees compiles (else this test could not fail)
    r2, n2 = _compiles(lambda: m.simulate(second, 0.03, chunk_steps=8))
    assert r2.stats["chunks"] >= 2
    assert n2 == 0, f"{n2} XLA compilations for a scene of an already-compiled shape"
    assert r2.stats["compile_time_s"] == 0.0


def test_a_different_shape_does_compile():
    _, n = _compiles(lambda: m.simulate(m.scenes.shock_tube(resolution=44), 0.005))
    assert n >= 1


@pytest.mark.parametrize("steps", [8])
def test_same_scene_again_does_not_recompile(steps):
    scene = m.scenes.dam_break(resolution=8)
    m.simulate(scene, 0.02, chunk_steps=steps)
    _, n = _compiles(lambda: m.simulate(scene, 0.04, chunk_steps=steps))
    assert n == 0
