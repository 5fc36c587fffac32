"""Heat conduction against the analytic spreading of a Gaussian temperature bump.

A 1D Gaussian bump ``delta e = A e0 exp(-(x - x_c)^2 / (2 s0^2))`` in a periodic strip of gas at
rest spreads as ``s^2(t) = s0^2 + 2 chi t`` with ``chi = kappa/(rho c_v)`` while the gas cannot
respond: the run lasts ``3 s0^2/(2 chi)`` (the variance quadruples), in which sound crosses only
a fifth of ``s0``, so the heating is at constant volume (``c_v``, not ``c_p``). The amplitude
``A`` is small, so the pressure bump it raises moves particles by far less than a spacing.
"""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.scenes import Scene, make_state

CHI = 0.5  # kappa / (rho c_v)
S0 = 0.05  # initial standard deviation of the bump
X_C = 0.5


def gaussian_bump(nx=128, ny=12, amp=1e-2):
    l0 = 1.0 / nx
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * l0, (j.ravel() + 0.5) * l0], -1)
    n = len(pos)
    rho, g, e0 = 1.0, 1.4, 2.5
    energy = e0 * (1 + amp * np.exp(-((pos[:, 0] - X_C) ** 2) / (2 * S0**2)))
    state = make_state(
        pos,
        np.zeros_like(pos),
        np.full(n, rho),
        (g - 1) * rho * energy,
        energy,
        np.full(n, rho * l0**2),
        np.zeros(n, np.int32),
    )
    config = m.Config(
        dim=2, l0=l0, effects=(fx.IdealGas(), fx.HeatConduction()), cfl=0.25, dt_max=1.0
    )
    params = m.Params(gamma=g, conductivity=CHI * rho, heat_capacity=1.0)
    dom = m.Domain(box=(1.0, ny * l0), periodic=(True, True))
    return Scene(
        name="gaussian_bump",
        config=config,
        domain=dom,
        params=params.astype(np.float64),
        state=state,
        t_end=1.5 * S0**2 / CHI,
    ), e0 * amp


def _profile(frame, e_bg):
    x = np.asarray(frame.position)[:, 0]
    de = np.asarray(frame.energy) - e_bg
    return x, de


def test_gaussian_bump_spreads_at_kappa_over_rho_cv():
    scene, peak0 = gaussian_bump()
    e_bg = 2.5
    result = m.simulate(scene, scene.t_end, save_every=scene.t_end / 6)
    times, var = [], []
    for f in result.frames:
        x, de = _profile(f, e_bg)
        var.append(np.sum(de * (x - X_C) ** 2) / np.sum(de))
        times.append(f.time)
    times, var = np.asarray(times), np.asarray(var)
    chi_measured = np.polyfit(times, var, 1)[0] / 2
    # analytic profile at the end (the bump's integral is conserved)
    x, de = _profile(result.frames[-1], e_bg)
    s2 = S0**2 + 2 * CHI * times[-1]
    exact = peak0 * np.sqrt(S0**2 / s2) * np.exp(-((x - X_C) ** 2) / (2 * s2))
    l2 = float(np.linalg.norm(de - exact) / np.linalg.norm(exact))
    print(f"chi measured {chi_measured:.5f} vs {CHI} ({chi_measured / CHI - 1:+.2%}); L2 {l2:.3e}")
    # measured +0.31% and 5.7e-4; bounds 1.5x those
    assert chi_measured == pytest.approx(CHI, rel=0.005)
    assert l2 < 8.5e-4
    # heat is conserved exactly by the pairwise fluxes (sum of m e, gas at rest)
    mass = np.asarray(scene.state.mass)
    e_tot = [np.sum(mass * np.asarray(f.energy)) for f in (result.frames[0], result.frames[-1])]
    ke = 0.5 * np.sum(mass[:, None] * np.asarray(result.frames[-1].velocity) ** 2)
    assert (e_tot[1] + ke) == pytest.approx(e_tot[0], rel=1e-12)
