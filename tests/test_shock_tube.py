"""Shock tubes against the exact Riemann solution (issue: compressible flow).

Float64 (conftest). The default Sod run is the accuracy test; the hard cases check
stability, positivity, conservation and CG convergence at a modest resolution.
"""

import numpy as np
import pytest
from helpers import total_energy

import mpsas_jax as m
from mpsas_jax import riemann
from mpsas_jax.validation import shock_tube_errors


@pytest.fixture(scope="module")
def sod():
    scene = m.scenes.shock_tube()
    return scene, m.simulate(scene, 0.2)


def test_sod_accuracy(sod):
    """Default Sod at t = 0.2, positions straight from ``result.state`` into the exact
    solution. Measured (float64): L1(rho) 0.01122, L1(u) 0.02841, L1(P) 0.01462, shock 0.00646
    right of the exact position (0.69 spacings), contact 1.9e-4 left of it, overshoot behind
    the shock 3.85%. Each bound sits about 10% above its measured value (the contact's, a
    difference of two particle positions, 60%), so a 20% slip fails."""
    scene, result = sod
    err = shock_tube_errors(result.state, scene)
    print({k: v for k, v in err.items() if k != "exact_waves"})
    assert err["l1_density"] <= 0.0124
    assert err["l1_velocity"] <= 0.031
    assert err["l1_pressure"] <= 0.0161
    assert abs(err["right_shock_measured"] - 0.8504) <= 0.0075
    assert abs(err["contact_error"]) <= 3e-4
    assert err["overshoot"] <= 0.045
    assert result.stats["cg_residual_max"] < 10 * scene.config.tolerance(np.float64)


def test_sod_conserves_mass_and_energy(sod):
    scene, result = sod
    # particle masses never change: mass is conserved exactly
    assert np.array_equal(np.asarray(result.state.mass), np.asarray(scene.state.mass))
    e0, e1 = total_energy(scene.state), total_energy(result.state)
    assert abs(e1 / e0 - 1) < 1e-3


def test_sod_l1_density_converges_up_to_the_default_resolution(sod):
    """L1(rho) falls from 25 to 50 to 100 particles along the tube, with a fitted log-log order
    of at least 0.6 (measured 0.0423/0.0183/0.0149, order 0.75). Above the default resolution
    the error stalls (0.0151 at 200, experiments/shock_tubes.py): the compressed and expanded
    gas leaves the 1D lattice (README, limits), an open defect this test does not cover."""
    scene100, result100 = sod
    l1 = {}
    for res in (25, 50):
        sc = m.scenes.shock_tube(resolution=res)
        l1[res] = shock_tube_errors(m.simulate(sc, 0.2).state, sc)["l1_density"]
    l1[100] = shock_tube_errors(result100.state, scene100)["l1_density"]
    print(l1)
    res = np.array(sorted(l1))
    err = np.array([l1[r] for r in res])
    assert np.all(np.diff(err) < 0)
    order = np.polyfit(np.log(1.0 / res), np.log(err), 1)[0]  # err ~ l0^order
    assert order >= 0.6, order


HARD = {
    # name: (closed domain, check shock position of this side within 5%)
    "toro3_blast_left": (True, "right_shock"),
    "toro4_blast_right": (True, "left_shock"),
    "einfeldt_123": (False, None),
    "toro5_shock_collision": (False, None),
    # stable and conservative; its light gas is heated ahead of the shock at this resolution,
    # so the shock position is reported (experiments/shock_tubes.py), not bounded
    "leblanc": (True, None),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(HARD))
def test_hard_case_stays_stable(name):
    prob, _, _ = riemann.standard_problems()[name]
    scene = m.scenes.shock_tube_for(prob, 50)
    result = m.simulate(scene, prob.t_end)
    st = result.state
    f = np.asarray(st.kind) == m.FLUID
    for field in ("position", "velocity", "density", "pressure", "energy"):
        assert np.all(np.isfinite(np.asarray(getattr(st, field))))
    assert np.min(np.asarray(st.density)[f]) > 0
    assert np.min(np.asarray(st.pressure)[f]) > 0
    assert np.array_equal(np.asarray(st.mass), np.asarray(scene.state.mass))
    assert result.stats["cg_residual_max"] < 10 * scene.config.tolerance(np.float64)
    closed, side = HARD[name]
    if closed:
        assert abs(total_energy(st) / total_energy(scene.state) - 1) < 0.01
    if side:
        err = shock_tube_errors(st, scene)
        travel = abs(err["exact_waves"][side] - prob.x0)
        assert abs(err[f"{side}_error"]) <= 0.05 * travel
