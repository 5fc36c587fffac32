"""Property tests (hypothesis): random valid Riemann problems stay finite and positive, randomly
jittered hydrostatic tanks settle, and float32 agrees with float64 on Sod."""

import dataclasses

import numpy as np
import pytest
from helpers import total_energy
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import mpsas_jax as m
from mpsas_jax.riemann import wave_positions
from mpsas_jax.validation import bottom_pressure, shock_tube_errors


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@example(log_rho_ratio=1.5, log_p_ratio=2.0, x0=0.35)  # once found to break the left end block
@given(
    log_rho_ratio=st.floats(-2.0, 2.0),  # density ratio up to 100 either way
    log_p_ratio=st.floats(-4.0, 4.0),  # pressure ratio up to 1e4 either way
    x0=st.floats(0.35, 0.65),
)
def test_random_riemann_problems_stay_finite_and_positive(log_rho_ratio, log_p_ratio, x0):
    left = (1.0, 0.0, 1.0)
    right = (10.0**log_rho_ratio, 0.0, 10.0**log_p_ratio)
    sc = m.scenes.shock_tube(left=left, right=right, x0=x0, resolution=30)
    # a short run: the waves form and travel a few spacings, and no wave reaches an end of the
    # tube (the infinite-tube problem; reflections are another test)
    c_max = max(np.sqrt(1.4 * p / r) for r, _, p in (left, right))
    speeds = [abs(v - x0) for v in wave_positions(sc.reference, 1.0).values()]
    room = min(x0 - sc.reference.x_range[0], sc.reference.x_range[1] - x0)
    t_end = min(6 * sc.config.l0 / c_max, 0.5 * room / max(speeds))
    res = m.simulate(sc, t_end)
    s = res.state
    fluid = np.asarray(s.kind) == m.FLUID
    for name in ("position", "velocity", "density", "pressure", "energy"):
        assert np.all(np.isfinite(np.asarray(getattr(s, name)))), name
    assert np.min(np.asarray(s.density)[fluid]) > 0
    assert np.min(np.asarray(s.pressure)[fluid]) > 0
    assert res.stats["cg_residual_max"] < 1e-7


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@example(amplitude=0.15, seed=453)  # once failed in plain MPS (see below)
@given(amplitude=st.floats(0.0, 0.15), seed=st.integers(0, 2**31 - 1))
def test_jittered_hydrostatic_tank_stays_stable(amplitude, seed):
    """The default tank (340 fluid particles) with every fluid particle moved by a uniform
    random offset of up to ``amplitude dx`` in each direction, left to settle for 0.5 s:

    * nothing is NaN and no particle gets within one spacing of the second wall layer (past a
      wall line by ``dx``), on the floor or either side;
    * no fluid particle moves faster than ``sqrt(2 g H)``, the speed of water that fell the
      whole depth (the water starts at rest; only a numerical instability exceeds it);
    * over (0.45, 0.5] s the water has settled: measured at the largest jitter (0.15 dx; seeds
      453, 1, 2, 3) the largest speed is 3.0-3.7e-3 sqrt(gH) (1.7e-4 unjittered); bound 1.5x
      the worst, 0.0055;
    * the bottom pressure, averaged over every step after the first 0.05 s, is within 2.5% of
      the hydrostatic ``rho g (H - y)`` at the bottom particles' depth (measured 0.9835-0.9866
      at 0.15 dx, the settling's first steps included; 1.0003 unjittered; bound 1.5x the
      worst). Every step is taken: hypothesis once found a jitter (0.15 dx, seed 453) whose
      every-5th-step mean missed a 10% bound in plain MPS (``PLAIN_LIQUID``), whose bottom
      pressure swings from step to step by 0.3-0.45 rho g H; plain MPS never settles (a 2%
      jitter stirs it to 0.17 sqrt(gH) within the 0.5 s).
    """
    sc = m.scenes.hydrostatic()
    ref = sc.reference
    fluid = np.asarray(sc.state.kind) == m.FLUID
    dx = ref.depth / sc.options["resolution"] / (np.sqrt(3.0) / 2.0)
    pos = np.array(sc.state.position)
    rng = np.random.default_rng(seed)
    pos[fluid] += rng.uniform(-amplitude, amplitude, size=(fluid.sum(), 2)) * dx
    sc = dataclasses.replace(sc, state=sc.state.replace(position=pos))
    r = m.simulate(sc, 0.5, save_every=1e-6, chunk_steps=1)  # a frame after every step
    t = np.array([f.time for f in r.frames])
    rgh = ref.rho * ref.g * ref.depth
    for f in r.frames:
        for name in ("position", "velocity", "pressure"):
            assert np.all(np.isfinite(np.asarray(getattr(f, name)))), (name, f.time)
        x = np.asarray(f.position)[fluid]
        past = max(-x[:, 0].min(), x[:, 0].max() - ref.width, -x[:, 1].min())
        assert past < dx, f.time
        speed = np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max()
        assert speed < np.sqrt(2 * ref.g * ref.depth), f.time
    pb = np.array([bottom_pressure(f, sc) for f in r.frames]) / rgh
    y0 = np.asarray(pos)[:, 1]
    hydro = 1.0 - y0[fluid & (y0 < sc.config.l0)].mean() / ref.depth
    late = [f for f in r.frames if f.time > 0.45]
    settled = max(np.linalg.norm(np.asarray(f.velocity)[fluid], axis=-1).max() for f in late)
    print(
        f"jitter {amplitude:.3f} dx, seed {seed}: bottom {pb[t > 0.05].mean() / hydro:.4f} of "
        f"hydrostatic, speed over (0.45, 0.5] s {settled / np.sqrt(ref.g * ref.depth):.2e}"
    )
    assert settled / np.sqrt(ref.g * ref.depth) < 0.0055
    assert pb[t > 0.05].mean() == pytest.approx(hydro, rel=0.025)


def test_strong_shock_reflection_at_a_closed_end_stays_in_the_tube():
    """A strong shock (rho ratio 10^1.5, P ratio 100) reflects from the closed left end: the gas
    stays in the tube, positive, with total energy conserved to 1% (found by the property test
    above with a longer end time; it once drove gas through the end block, see
    ``effects.pairs.pair_factor``)."""
    sc = m.scenes.shock_tube(
        left=(1.0, 0.0, 1.0), right=(10**1.5, 0.0, 100.0), x0=0.35, resolution=30
    )
    res = m.simulate(sc, 0.095)
    s = res.state
    fluid = np.asarray(s.kind) == m.FLUID
    xy = np.asarray(s.position)
    gas, wall = xy[fluid], xy[~fluid]
    # no gas particle has passed an end-block particle of its own row
    same_row = np.abs(gas[:, None, 1] - wall[None, :, 1]) < 0.25 * sc.config.l0
    left = wall[:, 0] < 0.5
    beyond_left = same_row & left[None, :] & (gas[:, None, 0] < wall[None, :, 0])
    beyond_right = same_row & ~left[None, :] & (gas[:, None, 0] > wall[None, :, 0])
    assert not beyond_left.any() and not beyond_right.any()
    assert np.min(np.asarray(s.density)[fluid]) > 0
    assert np.min(np.asarray(s.pressure)[fluid]) > 0
    # the reflected shock has compressed the gas at the end well beyond the incident state
    assert np.max(np.asarray(s.density)[fluid]) > 2.0
    assert abs(total_energy(s) / total_energy(sc.state) - 1) < 0.01


@pytest.mark.long  # about 25 s; float32 runs of every scene kind stay in the default run
def test_float32_agrees_with_float64_on_sod():
    """Default Sod at t = 0.2 in both precisions. Measured: mean |rho32 - rho64| 3.5e-6 over
    the gas, L1(rho) 0.00743 in both precisions: the gas stays on its lattice
    in either precision. Bounds 1.5x the difference and 10% above each L1."""
    sc = m.scenes.shock_tube()
    r64 = m.simulate(sc, 0.2, dtype=np.float64)
    r32 = m.simulate(sc, 0.2, dtype=np.float32)
    fluid = np.asarray(sc.state.kind) == m.FLUID
    d = np.abs(np.asarray(r32.state.density, np.float64) - np.asarray(r64.state.density))
    e64 = shock_tube_errors(r64.state, sc)["l1_density"]
    e32 = shock_tube_errors(r32.state, sc)["l1_density"]
    print(f"mean |rho32 - rho64| = {d[fluid].mean():.2e}; L1 {e32:.5f} (f32) {e64:.5f} (f64)")
    assert d[fluid].mean() < 5.3e-6
    assert e64 <= 0.0082 and e32 <= 0.0082


if __name__ == "__main__":
    pytest.main([__file__, "-s"])
