"""Two-dimensional blasts: the Sedov–Taylor similarity solution and runs of the Sedov and Noh
scenes against it (float64, conftest)."""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import blast


@pytest.mark.parametrize(
    "dim, gamma, xi0",
    # an independent solve of the similarity equations (docs/method.md's table, as Kamm &
    # Timmes 2007 give them), to the five decimals quoted
    [(2, 1.4, 1.00402), (2, 5 / 3, 1.15379), (3, 1.4, 1.03278), (3, 5 / 3, 1.15167)],
)
def test_sedov_constant_matches_the_independent_solution(dim, gamma, xi0):
    """``xi0`` from the energy integral within 6e-6 of the table (whose rounding alone is up
    to 5e-6; measured differences 1.6e-6, 2.5e-6, 2.5e-6 and 3.1e-6 relative).

    Mass conservation is not used to build the profiles, so it checks them: all the swept gas
    ``rho0 pi R^2`` lies inside the shock, ``int_0^1 g xi^(j-1) dxi = 1/j`` (measured within
    9e-8, 1.4e-8, 4.4e-7 and 6e-8; held to 7e-7)."""
    assert abs(blast.sedov_xi0(gamma, dim) - xi0) <= 6e-6 * xi0
    xi, f, g, h = blast.sedov_profiles(gamma, dim)
    # Simpson's rule in ln xi (the profiles' grid is uniform in ln xi; dxi = xi d ln xi)
    y, ds = g * xi**dim, np.log(xi[1] / xi[0])
    mass = ds / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())
    assert abs(mass * dim - 1.0) <= 7e-7


def test_exact_samples_carry_the_blast_energy_and_noh_heat():
    """Sedov's sampled profiles at t = 0.1 hold the energy E (kinetic plus internal; measured
    5.5e-5 off, from interpolating the tabulated profiles linearly where they are steep,
    held to 8.5e-5) and the swept mass rho0 pi R^2 (1.4e-4, held to 2.1e-4); behind Noh's
    shock the gas is at rest with e = 1/2 exactly."""
    prob = blast.SedovProblem()
    big_r = float(prob.shock_radius(0.1))
    r = np.linspace(0.0, big_r * (1 - 1e-12), 400_001)
    rho, v, p = prob.sample(r, 0.1)
    ring = 2 * np.pi * r
    energy = np.trapezoid((0.5 * rho * v**2 + p / (prob.gamma - 1)) * ring, r)
    mass = np.trapezoid(rho * ring, r)
    assert abs(energy - prob.energy) <= 8.5e-5
    assert abs(mass / (np.pi * big_r**2) - 1) <= 2.1e-4
    noh = blast.NohProblem()
    rho, v, p = noh.sample(np.array([0.05, 0.15]), 0.6)
    np.testing.assert_allclose(rho, 16.0)
    np.testing.assert_allclose(p / ((noh.gamma - 1) * rho), 0.5)
    assert np.all(v == 0)


def test_sedov_and_noh_check_their_arguments():
    """Bad input is a ValueError that names it."""
    with pytest.raises(ValueError, match="past r = 0.45"):
        m.scenes.sedov(t_end=0.5)
    with pytest.raises(ValueError, match="resolution"):
        m.scenes.sedov(resolution=4)
    with pytest.raises(ValueError, match="energy"):
        m.scenes.sedov(energy=-1.0)
    with pytest.raises(ValueError, match="t_end must be > 0 with"):
        m.scenes.noh(t_end=0.8)  # the shock would meet gas from beyond the disc
    with pytest.raises(ValueError, match="gamma"):
        m.scenes.noh(gamma=0.9)
    with pytest.raises(ValueError, match="gamma"):
        m.blast.sedov_xi0(gamma=1.0)
    with pytest.raises(ValueError, match="kernel must be one of"):
        m.scenes.sedov(kernel="quintic")


@pytest.fixture(scope="module")
def sedov_run():
    scene = m.scenes.sedov(resolution=40)
    return scene, m.simulate(scene, save_every=0.01)


def test_sedov_blast_stays_round_positive_and_conservative(sedov_run):
    """The default blast at 40 particles across the box (1,840 particles), to t = 0.1.

    Measured: total energy constant to 4.4e-16 relative (the update is conservative; a CG
    tolerance does not enter it), density and pressure positive throughout, the radius of the
    8 sectors' shocks within a standard deviation of 1.6% of their mean wherever R >= 10
    spacings, t >= 0.06 (held to 2.4%)."""
    scene, r = sedov_run
    e0 = blast.total_energy(r.frames[0], scene)
    dx = 1.0 / scene.options["resolution"]  # the lattice spacing across
    for f in r.frames[1:]:
        assert abs(blast.total_energy(f, scene) / e0 - 1.0) <= 1e-13, f.time
        assert np.min(f.density) > 0 and np.min(f.pressure) > 0, f.time
        if blast.shock_radius(f, scene) >= 10 * dx:
            sectors = blast.shock_radius(f, scene, sectors=8)
            assert np.std(sectors) <= 0.024 * np.mean(sectors), (f.time, sectors)


def test_sedov_shock_radius_approaches_the_similarity_solution(sedov_run):
    """The shock radius (where the ring-averaged density falls through the mean of rho0 and
    its peak) against ``R = xi0 (E t^2/rho0)^(1/4)``. The shock is two to three spacings
    thick, so the measure leads the exact radius by a share that falls as R grows in
    spacings: measured +8.0% at t = 0.05 (R = 10.5 l0) and +5.9% at t = 0.1 (14.5 l0; at 80
    particles across, +1.0% at 27.6 l0, experiments/blasts.json). Held to 12% and 9%
    (1.5x) and to a fall between the two."""
    scene, r = sedov_run
    prob = scene.reference
    times = np.array([f.time for f in r.frames])
    err = {}
    for t in (0.05, 0.1):
        f = r.frames[int(np.argmin(np.abs(times - t)))]  # the frame at the first step past t
        err[t] = blast.shock_radius(f, scene) / prob.shock_radius(f.time) - 1
    print(f"Sedov at 40: shock radius error {err}")
    assert 0 < err[0.05] <= 0.12 and 0 < err[0.1] <= 0.09
    assert err[0.1] < err[0.05]


@pytest.mark.long
def test_noh_implosion_forms_the_plateau_and_stays_positive():
    """Noh's implosion at 20 spacings per unit length (1,457 particles) to t = 0.6. About a
    minute (the compressed gas holds 16 times the neighbours), outside the default run:
    ``pytest -m long``.

    Measured: the shock radius 11% beyond ``t/3`` (it is 4.8 spacings out; held to 16%),
    the density over 0.25 < r/R_s < 0.75 13.0 against the exact 16 (19% low: held to 24%),
    the 8 sectors' radii within a standard deviation of 0.19% (held to 0.3%), energy
    constant to round-off, positive density and pressure. The centre's wall-heating dip
    (mean density 11.6 inside r < R_s/4) is printed, not bounded."""
    scene = m.scenes.noh(resolution=20)
    r = m.simulate(scene, save_every=0.3)
    f, prob = r.frames[-1], scene.reference
    rs = prob.shock_radius(f.time)
    rad = np.sqrt(np.sum(np.asarray(f.position) ** 2, -1))
    plateau = np.mean(f.density[(rad > 0.25 * rs) & (rad < 0.75 * rs)])
    core = np.mean(f.density[rad < 0.25 * rs])
    measured = blast.shock_radius(f, scene)
    sectors = blast.shock_radius(f, scene, sectors=8)
    print(f"Noh at 20: R_s {measured:.4f} (exact {rs:.4f}), plateau {plateau:.2f}, core {core:.2f}")
    assert abs(measured / rs - 1) <= 0.16
    assert abs(plateau / prob.post_shock_density - 1) <= 0.24
    assert np.std(sectors) <= 0.003 * np.mean(sectors)
    e0 = blast.total_energy(r.frames[0], scene)
    assert abs(blast.total_energy(f, scene) / e0 - 1) <= 1e-13
    assert all(np.min(g.density) > 0 and np.min(g.pressure) > 0 for g in r.frames)
