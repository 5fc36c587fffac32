"""Batched sweeps: one compiled program for many parameter sets, equal to one-by-one runs,
with batch-wide neighbour reallocation and sharding over several devices."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mpsas_jax as m


def test_sweep_equals_one_by_one_runs():
    sc = m.scenes.shock_tube(resolution=25)
    alphas = np.array([0.5, 1.0, 1.5, 2.0])
    betas = np.array([1.0, 2.0, 2.0, 3.0])
    res = m.sweep(sc, 0.05, sc.params.replace(av_alpha=alphas, av_beta=betas))
    assert res.stats["batch"] == 4
    # The same arithmetic per member; vmap may only change XLA's fusion and reduction order, so
    # agreement is to round-off (measured: <= 2e-16), bounded here at 1e-12.
    for k in range(4):
        one = m.simulate(sc, 0.05, params=sc.params.replace(av_alpha=alphas[k], av_beta=betas[k]))
        assert res.stats["steps"][k] == one.stats["steps"]
        for f in ("position", "velocity", "density", "pressure", "energy"):
            np.testing.assert_allclose(
                np.asarray(getattr(res.state, f))[k], getattr(one.state, f), rtol=1e-12, atol=1e-12
            )


# about 30 s: with ``pytest -m long``; the host driver's reallocation of a single run is checked in
# the default run (tests/test_neighbors.py, tests/test_checkpoint.py)
@pytest.mark.long
def test_sweep_reallocates_for_the_whole_batch():
    """Colliding flows compress the gas; with a tight list the batch overflows, every member is
    reallocated at one capacity, and the results equal ample-capacity single runs."""
    scene = m.scenes.shock_tube(left=(1.0, 1.0, 1.0), right=(1.0, -1.0, 1.0), resolution=40)
    tight = scene.replace(config=scene.config.replace(capacity_multiplier=1.0, chunk_steps=10))
    ample = scene.replace(config=scene.config.replace(capacity_multiplier=3.0, chunk_steps=10))
    alphas = np.array([0.5, 1.5])
    res = m.sweep(tight, 0.06, tight.params.replace(av_alpha=alphas))
    assert res.stats["reallocations"] >= 1
    # The lists hold the same pairs but a different number of padding slots (capacity), which
    # changes the reduction tree by a few ulps that the compressing run then amplifies
    # (measured: 4e-15), so the bound is looser than the 1e-12 of equal-capacity runs.
    for k, a in enumerate(alphas):
        one = m.simulate(ample, 0.06, params=ample.params.replace(av_alpha=a))
        assert one.stats["reallocations"] == 0
        np.testing.assert_allclose(
            np.asarray(res.state.density)[k], one.state.density, rtol=1e-10, atol=1e-10
        )


def test_sweep_rejects_bad_batches():
    sc = m.scenes.shock_tube(resolution=25)
    with pytest.raises(ValueError, match="no batched leaf"):
        m.sweep(sc, 0.01, sc.params)
    with pytest.raises(ValueError, match="disagree on the batch size"):
        m.sweep(sc, 0.01, sc.params.replace(av_alpha=np.ones(2), av_beta=np.ones(3)))
    with pytest.raises(ValueError, match="params_batch must be"):
        m.sweep(sc, 0.01, {"av_alpha": [1.0]})
    with pytest.raises(ValueError, match="gamma"):
        m.sweep(sc, 0.01, sc.params.replace(gamma=np.array([1.4, np.nan])))


_MULTI = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import mpsas_jax as m
    assert len(jax.devices()) == 2, jax.devices()
    sc = m.scenes.shock_tube(resolution=25)
    p = sc.params.replace(av_alpha=np.array([0.5, 1.0, 1.5, 2.0]))
    multi = m.sweep(sc, 0.04, p)
    single = m.sweep(sc, 0.04, p, devices=jax.devices()[:1])
    assert len(multi.stats["devices"]) == 2, multi.stats["devices"]
    shards = {s.device for s in multi.state.density.addressable_shards}
    assert len(shards) == 2, shards
    for f in ("position", "velocity", "density", "pressure", "energy"):
        a, b = np.asarray(getattr(multi.state, f)), np.asarray(getattr(single.state, f))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    print("OK", multi.stats["devices"])
    """
)


# about 30 s (a fresh process with two host devices): with ``pytest -m long``
@pytest.mark.long
def test_sweep_shards_over_two_cpu_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run(
        [sys.executable, "-c", _MULTI], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "OK" in out.stdout
