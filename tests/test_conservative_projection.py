"""The liquid's conservative projection (``Liquid(conservative_projection=True)``): the gradient
of ``u^{n+1} = u* - dt G p`` is the negative adjoint of the source's divergence,
``(G p)_i = (d/n0) sum_j (p_i + p_j) r_ij w_ij/r_ij^2``."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax import operators as ops
from mpsas_jax.neighbors import build_pairs
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.validation import bottom_pressure, hydrostatic_bottom_pressure


def _cloud_geometry(seed=0):
    """The dam break's particles moved at random by up to 0.3 spacings: its pair geometry at the
    liquid's gradient radius, and the number of particles."""
    scene = m.scenes.dam_break(resolution=8)
    c = scene.config
    rng = np.random.default_rng(seed)
    pos = np.asarray(scene.state.position)
    pos = jnp.asarray(pos + 0.3 * c.l0 * rng.uniform(-1, 1, pos.shape))
    idx = neighbor_search(c, scene.domain).allocate(pos).idx
    pairs = build_pairs(pos, idx, scene.domain)
    w = ops.pair_weights(pairs, c.re_density * c.l0)
    return ops.PairGeometry.of(pairs, w, c.n0), len(pos)


def test_the_projection_gradient_is_minus_the_adjoint_of_the_divergence():
    """``sum_i p_i (D u)_i = -sum_i u_i . (G p)_i`` for any ``p``, ``u`` on a disordered cloud
    (to round-off: measured 1e-16 relative), and the pair forces cancel: ``sum_i (G p)_i = 0``.
    The MPS gradient the other projections use is neither (checked, so the test can fail)."""
    geometry, n = _cloud_geometry()
    rng = np.random.default_rng(1)
    p = jnp.asarray(rng.uniform(0, 1, n))
    u = jnp.asarray(rng.normal(size=(n, 2)))
    lhs = float(jnp.sum(p * geometry.divergence(u)))
    rhs = -float(jnp.sum(u * geometry.symmetric_gradient(p)))
    assert abs(lhs - rhs) <= 1e-12 * abs(lhs)
    assert np.abs(np.asarray(jnp.sum(geometry.symmetric_gradient(p), axis=0))).max() <= 1e-10
    plain = -float(jnp.sum(u * geometry.gradient(p)))
    assert abs(lhs - plain) > 1e-3 * abs(lhs)


def test_one_projection_gradient_at_a_time():
    with pytest.raises(ValueError, match="not both"):
        fx.Liquid(corrected_projection=True, conservative_projection=True)
    for build in (m.scenes.hydrostatic, m.scenes.dam_break):
        with pytest.raises(ValueError, match="set one of them"):
            build(corrected_projection=True, conservative_projection=True)
        with pytest.raises(ValueError, match="conservative_projection must be"):
            build(conservative_projection="yes")
    scene = m.scenes.hydrostatic(conservative_projection=True)
    assert scene.config.material.conservative_projection
    assert scene.options["conservative_projection"] is True


def test_conservative_quiet_tank_stays_at_rest_under_a_quarter_of_the_damping():
    """The tank with the extrapolated surface and the conservative projection, at a quarter of
    the scenes' damping (``DAMPING/4``), for 2 s, every step. The corrected projection needs the
    whole damping for this (``test_damping.py``). Measured: the largest speed over (1, 2] s
    2.78e-4 sqrt(gH), and the bottom row's mean 1.00039 of hydrostatic (the corrected
    projection's, damped: 1.00495); bounds 1.5x the speed and the mean's distance from 1."""
    scene = m.scenes.hydrostatic(
        surface="extrapolated", conservative_projection=True, damping=m.scenes.liquid.DAMPING / 4
    )
    r = m.simulate(scene, 2.0, save_every=1e-9, chunk_steps=1, progress=False)
    ref = scene.reference
    fluid = np.asarray(scene.state.kind) == m.FLUID
    late = [f for f in r.frames if f.time > 1.0]
    speed = max(np.linalg.norm(np.asarray(f.velocity)[fluid], axis=-1).max() for f in late)
    speed /= np.sqrt(ref.g * ref.depth)
    pb = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in late]
    print(f"largest speed over (1, 2] s {speed:.3e}, bottom {np.mean(pb):.5f} +- {np.std(pb):.1e}")
    assert speed <= 4.2e-4
    assert abs(np.mean(pb) - 1.0) <= 6e-4
    assert jax.numpy.isfinite(r.state.pressure).all()
