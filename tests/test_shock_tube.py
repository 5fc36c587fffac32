"""Shock tubes against the exact Riemann solution.

Float64 (conftest). The default Sod run is the accuracy test; the hard cases check
stability, positivity, conservation and CG convergence at a modest resolution.
"""

import numpy as np
import pytest
from helpers import total_energy

import mpsas_jax as m
from mpsas_jax import riemann
from mpsas_jax.validation import contact_pressure_error, plateau_velocity, shock_tube_errors


@pytest.fixture(scope="module")
def sod():
    scene = m.scenes.shock_tube()
    return scene, m.simulate(scene, 0.2)


def test_sod_accuracy(sod):
    """Default Sod at t = 0.2, positions straight from ``result.state`` into the exact
    solution. Measured (float64): L1(rho) 0.007432, L1(u) 0.01873, L1(P) 0.008435, the shock
    0.00274 left of the exact position (0.27 spacings), the contact 7.0e-5 from where the
    blended start puts it (``validation.blend_shift``: 0.0071 left of the exact contact), and
    an overshoot behind the shock of 4.4%. Each bound sits about 10% above its measured value
    (the contact's, a difference of two particle positions, at 0.03 spacings), so a 20% slip
    fails."""
    scene, result = sod
    err = shock_tube_errors(result.state, scene)
    print({k: v for k, v in err.items() if k != "exact_waves"})
    assert err["l1_density"] <= 0.0082
    assert err["l1_velocity"] <= 0.0206
    assert err["l1_pressure"] <= 0.0093
    assert abs(err["right_shock_measured"] - 0.85043) <= 0.0030
    assert abs(err["contact_error"]) <= 3e-4
    assert err["overshoot"] <= 0.049
    assert result.stats["cg_residual_max"] < 10 * scene.config.tolerance(np.float64)


def test_sod_velocity_between_contact_and_shock(sod):
    """Between the contact and the shock the exact velocity is ``u*``. Measured at 100 (from
    3 spacings inside each wave): at most 0.29% above ``u*``, standard deviation 1.0% of it;
    without particle shifting 3.6% and 2.2% (``experiments/contact_shifting.json``). Each
    excess held about 10% above its measured value (0.29% -> 0.32%, 1.0% -> 1.1%)."""
    scene, result = sod
    top, spread = plateau_velocity(result.state, scene)
    print(f"plateau velocity: max {top:.4f} u*, std {spread:.4f} u*")
    assert top <= 1.0032 and spread <= 0.011


def test_sod_conserves_mass_and_energy(sod):
    scene, result = sod
    # particle masses never change: mass is conserved exactly
    assert np.array_equal(np.asarray(result.state.mass), np.asarray(scene.state.mass))
    e0, e1 = total_energy(scene.state), total_energy(result.state)
    print(f"Sod energy change {e1 / e0 - 1:+.2e}")
    # measured 1.8e-7 (the energy floor and the answering end blocks are the only leaks)
    assert abs(e1 / e0 - 1) < 2.7e-7


def test_sod_l1_density_converges_up_to_the_default_resolution(sod):
    """L1(rho) falls from 25 to 50 to 100 particles along the tube, with a fitted log-log order
    of at least 0.75 (measured 0.02369 / 0.01420 / 0.007432, order 0.84)."""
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
    # measured 0.02369 and 0.01420 at 25 and 50: each held 10% above
    assert l1[25] <= 0.0261 and l1[50] <= 0.0156
    order = np.polyfit(np.log(1.0 / res), np.log(err), 1)[0]  # err ~ l0^order
    assert order >= 0.75, order  # measured 0.84


@pytest.mark.slow
def test_sod_keeps_converging_above_the_default_resolution(sod):
    """At 200 particles along the tube (about 25 s): L1(rho) 0.004049 against 0.007432 at 100
    (order 0.88; 400 in ``experiments/shock_tubes.json``), held 10% above; L1(u) and L1(P)
    fall alike (0.01873 -> 0.00969, 0.00843 -> 0.00452), each by at least a third; the gas
    stays on its lattice (largest transverse speed 4e-14 / 6e-11 of ``u*``, held to 1e-9);
    the worst pressure within 3 spacings of the contact 4.2% / 3.6% off ``p*`` (the aim: 5%),
    held at 4.6% (10% above the larger)."""
    runs = {100: sod}
    sc = m.scenes.shock_tube(resolution=200)
    runs[200] = (sc, m.simulate(sc, 0.2))
    out = {}
    for n, (scene, result) in runs.items():
        st = result.state
        err = shock_tube_errors(st, scene)
        fluid = np.asarray(st.kind) == m.FLUID
        vy = float(np.abs(np.asarray(st.velocity)[fluid, 1]).max()) / 0.927453
        out[n] = (err["l1_density"], err["l1_velocity"], err["l1_pressure"], vy)
        out[n] += (contact_pressure_error(st, scene),)
    print("Sod (L1 rho, u, P, transverse / u*, contact):", out)
    assert out[200][0] <= 0.0045
    for k in (0, 1, 2):  # measured ratios 0.54 / 0.52 / 0.54
        assert out[200][k] < (2 / 3) * out[100][k]
    assert out[100][3] <= 1e-9 and out[200][3] <= 1e-9
    assert out[100][4] <= 0.046 and out[200][4] <= 0.046


def test_particle_shifting_cleans_sods_contact(sod):
    """The default tube's contact against the same tube without particle shifting, at 100:
    the worst pressure within 3 spacings of the contact 4.2% off ``p*`` against 14.5% (held at
    4.6% and above 13%: the shift is what cleans it)."""
    scene, result = sod
    plain = m.scenes.shock_tube(shifting=False)
    blips = [
        contact_pressure_error(result.state, scene),
        contact_pressure_error(m.simulate(plain, 0.2).state, plain),
    ]
    print(f"Sod's contact, with / without shifting: {blips[0]:.4f} / {blips[1]:.4f} of p*")
    assert blips[0] <= 0.046 and blips[1] >= 0.13


@pytest.mark.long
def test_the_mps_scheme_is_one_option_away():
    """``shock_tube(**MPS_GAS)``: the MPS weight at 3.5 l0 from the sharp jump with Price's
    conductivity and Morris & Monaghan's switch, without particle shifting. Sod at 50: L1(rho) 0.0172 (held 10% above),
    its contact 80% off ``p*`` at 100 (``experiments/counted_density.json``)."""
    assert dict(m.scenes.MPS_GAS) == dict(
        kernel="mps",
        smoothing=0.0,
        count_above=0.0,
        conductivity=True,
        switch="morris_monaghan",
        shifting=False,
    )
    sc = m.scenes.shock_tube(resolution=50, **m.scenes.MPS_GAS)
    assert sc.config.material == m.effects.IdealGas()
    assert any(isinstance(e, m.effects.ArtificialConductivity) for e in sc.config.effects)
    av = next(e for e in sc.config.effects if isinstance(e, m.effects.ArtificialViscosity))
    assert av.switch == m.effects.MorrisMonaghan()
    l1 = shock_tube_errors(m.simulate(sc, 0.2).state, sc)["l1_density"]
    print("MPS weight, sharp, conductivity, at 50:", l1)
    assert l1 <= 0.019


def test_the_start_blends_density_pressure_and_a_converging_velocity():
    """``smoothing=s`` blends ``q_L + (q_R - q_L)(1 + tanh((x - x0)/(s dx)))/2`` of rho and P,
    and of u where the jump converges; a diverging velocity jump stays sharp."""
    with pytest.raises(ValueError, match="smoothing"):
        m.scenes.shock_tube(smoothing=-1.0)
    sc = m.scenes.shock_tube(resolution=50, left=(1.0, 0.5, 1.0), right=(0.125, -0.5, 0.1))
    x = np.asarray(sc.state.position)[:, 0]
    p, rho, u = (np.asarray(a) for a in (sc.state.pressure, sc.state.density, sc.state.velocity))
    assert np.allclose(rho[x < 0.3], 1.0) and np.allclose(rho[x > 0.7], 0.125)
    mid = np.abs(x - 0.5) < 0.26 * 0.02  # the odd rows' particles a quarter spacing away
    assert mid.sum() >= 12
    assert np.allclose(np.abs(p[mid] - 0.55), 0.45 * np.tanh(0.25))
    assert np.allclose(np.abs(u[mid, 0]), 0.5 * np.tanh(0.25))
    apart = m.scenes.shock_tube(resolution=50, left=(1.0, -2.0, 0.4), right=(1.0, 2.0, 0.4))
    xa, ua = np.asarray(apart.state.position)[:, 0], np.asarray(apart.state.velocity)[:, 0]
    fluid = np.asarray(apart.state.kind) == m.FLUID
    assert np.array_equal(ua[fluid], np.where(xa[fluid] < 0.5, -2.0, 2.0))
    sharp = m.scenes.shock_tube(resolution=50, smoothing=0.0)
    xs, ps = np.asarray(sharp.state.position)[:, 0], np.asarray(sharp.state.pressure)
    assert np.array_equal(ps, np.where(xs < 0.5, 1.0, 0.1))


# about 35 s: with ``pytest -m long``
@pytest.mark.long
def test_sod_contact_from_a_start_smoothed_over_two_spacings():
    """Without particle shifting, a start blended over two spacings brings Sod's contact near
    the 5% aim at the cost of a wider contact. Measured at 100 / 200: L1(rho) 0.01023 / 0.00542, held 10% above; the worst
    pressure within 3 spacings of the contact 5.3% / 4.9% of ``p*``, held 1.5x; the transverse
    speed at round-off."""
    out = {}
    for n in (100, 200):
        sc = m.scenes.shock_tube(resolution=n, smoothing=2.0, shifting=False)
        st = m.simulate(sc, 0.2).state
        fluid = np.asarray(st.kind) == m.FLUID
        out[n] = (
            shock_tube_errors(st, sc)["l1_density"],
            contact_pressure_error(st, sc),
            float(np.abs(np.asarray(st.velocity)[fluid, 1]).max()),
        )
    print("smoothing 2 (L1, contact, transverse):", out)
    assert out[100][0] <= 0.0113 and out[200][0] <= 0.0060
    assert out[200][0] < out[100][0]
    assert out[100][1] <= 0.080 and out[200][1] <= 0.074
    assert out[100][2] <= 1e-9 and out[200][2] <= 1e-9


HARD = {
    # name: (closed domain: the energy change measured there, the side whose shock position is
    # checked); measured at 50 particles: Toro 3 and 4 put the shock 0.46 spacings behind the
    # exact position (0.45 at 100: a lag of half a spacing, not a growing error) and change
    # the energy by 1.65e-4 / 6.2e-5, LeBlanc by 1.6e-5 (its light gas is heated ahead of the
    # shock at this resolution, so its shock position is reported by
    # experiments/shock_tubes.py, not bounded); Einfeldt 123 and Toro 5 are open (their end
    # pistons do work)
    "toro3_blast_left": (1.65e-4, "right_shock"),
    "toro4_blast_right": (6.2e-5, "left_shock"),
    "einfeldt_123": (None, None),
    "toro5_shock_collision": (None, None),
    "leblanc": (1.6e-5, None),
}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    # the shock collision (about 45 s) runs with ``pytest -m long``
    [pytest.param(n, marks=pytest.mark.long) if n == "toro5_shock_collision" else n for n in HARD],
)
def test_hard_case_stays_stable(name):
    """Finite, positive, mass exact, every CG solve converged; where closed, energy within
    1.5x its measured change; the blast waves' shocks within 0.7 spacings of the exact
    position (1.5x the measured 0.46)."""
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
    energy, side = HARD[name]
    if energy is not None:
        change = total_energy(st) / total_energy(scene.state) - 1
        print(f"{name}: energy change {change:+.2e}")
        assert abs(change) < 1.5 * energy
    if side:
        err = shock_tube_errors(st, scene)
        travel = abs(err["exact_waves"][side] - prob.x0)
        spacing = (prob.x_range[1] - prob.x_range[0]) / 50
        print(f"{name}: shock error {err[f'{side}_error'] / travel:+.4f} of its travel")
        assert abs(err[f"{side}_error"]) <= 0.7 * spacing


@pytest.mark.long
def test_leblanc_preheating_at_200_particles():
    """LeBlanc at 200 particles along the tube (about 75 s): the gas with ``e > 1.01 e_R``
    reaches 9.5% of the shock's travel beyond the exact shock (bound 0.14, 1.5x; at 50 and
    100 the disturbed gas reaches the closed end, 20%, and the MPS scheme's reaches 18.6% at
    200, ``experiments/leblanc.json``)."""
    from mpsas_jax.validation import preheating_extent

    prob = riemann.standard_problems()["leblanc"][0]
    scene = m.scenes.shock_tube_for(prob, 200)
    st = m.simulate(scene, prob.t_end, progress=False).state
    travel = riemann.wave_positions(prob, prob.t_end)["right_shock"] - prob.x0
    extent = preheating_extent(st, scene) / travel
    print(f"LeBlanc at 200: pre-heating over the shock's travel {extent:.4f}")
    assert extent < 0.14


def test_contact_and_preheating_measures_find_what_was_put_there():
    """``contact_pressure_error``, ``preheating_extent`` and ``plateau_velocity`` on Sod's
    exact solution sampled at the lattice (0, 0 and ``(1, 0)``), then with one particle's
    pressure raised 10% next to the contact, one particle heated 0.05 beyond the shock and
    one particle between contact and shock 5% faster than ``u*``."""
    from mpsas_jax.validation import preheating_extent

    scene = m.scenes.shock_tube()
    prob, st = scene.reference, scene.state
    x = np.asarray(st.position)[:, 0]
    waves = riemann.wave_positions(prob, 0.2)
    # move the particles so that one sits 0.05 beyond the exact shock
    k = int(np.argmin(np.abs(x - waves["right_shock"] - 0.05)))
    x = x + (waves["right_shock"] + 0.05 - x[k]) * (np.abs(x - x[k]) < 1e-12)
    rho, _, p = riemann.sample(prob, x, 0.2)
    e = p / ((prob.gamma - 1) * rho)
    pos = np.asarray(st.position).copy()
    pos[:, 0] = x
    exact = st.replace(position=pos, pressure=p, energy=e, time=np.asarray(0.2))
    assert contact_pressure_error(exact, scene) == pytest.approx(0.0, abs=1e-12)
    assert preheating_extent(exact, scene) == 0.0
    c = int(np.argmin(np.abs(x - waves["contact"])))
    p2, e2 = p.copy(), e.copy()
    p2[c] *= 1.1
    e2[k] *= 1.1  # above 1.01 e_R (2.0) and below 1.01 e_L (2.525): measured against e_R
    bad = exact.replace(pressure=p2, energy=e2)
    assert contact_pressure_error(bad, scene) == pytest.approx(0.1, rel=1e-9)
    assert preheating_extent(bad, scene) == pytest.approx(0.05, rel=1e-9)
    # the plateau between contact and shock moves at u* exactly; one particle 5% faster there
    u = np.zeros_like(pos)
    u[:, 0] = riemann.sample(prob, x, 0.2)[1]
    exact = exact.replace(velocity=u)
    assert plateau_velocity(exact, scene) == pytest.approx((1.0, 0.0), abs=1e-12)
    mid = 0.5 * (waves["contact"] + waves["right_shock"])
    j = int(np.argmin(np.abs(x - mid)))
    u[j, 0] *= 1.05
    top, spread = plateau_velocity(exact.replace(velocity=u), scene)
    assert top == pytest.approx(1.05, rel=1e-12) and 0 < spread < 0.05
    with pytest.raises(ValueError, match="no right-moving shock"):
        plateau_velocity(*_einfeldt_start())


def _einfeldt_start():
    """Einfeldt 123's start (two rarefactions, no shock) at t = 0.1, and its scene."""
    scene = m.scenes.shock_tube_for("einfeldt_123", 20)
    return scene.state.replace(time=np.asarray(0.1)), scene
