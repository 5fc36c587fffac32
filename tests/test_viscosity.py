"""Viscosity: a decaying shear wave in a periodic box of liquid (the liquid limit of MPS-AS).

``u_x = U sin(k y)`` is an exact solution of the incompressible Navier-Stokes equations whose
amplitude decays as ``exp(-nu k^2 t)``; the pressure stays uniform, so the decay is the MPS
Laplacian's alone. Run for one e-folding time ``1/(nu k^2)``.
"""

import numpy as np
import pytest
from helpers import params_of

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.scenes import Scene, make_state


def shear_wave(effects, n=32, nu=1e-2, amp=1e-3):
    l0 = 1.0 / n
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * l0, (j.ravel() + 0.5) * l0], -1)
    k = 2 * np.pi
    vel = np.stack([amp * np.sin(k * pos[:, 1]), 0 * pos[:, 1]], -1)
    size = len(pos)
    state = make_state(
        pos,
        vel,
        np.full(size, 1000.0),
        np.zeros(size),
        np.zeros(size),
        np.full(size, 1000.0 * l0**2),
        np.zeros(size, np.int32),
    )
    config = m.Config(dim=2, l0=l0, effects=tuple(effects), dt_max=1e-2)
    params = params_of(effects, viscosity=nu)
    domain = m.Domain(box=(1.0, 1.0), periodic=(True, True))
    scene = Scene(
        name="shear_wave", config=config, domain=domain, params=params, state=state, t_end=1.0
    )
    return scene, k, nu


def decay_rate(scene, k, t_end):
    r = m.simulate(scene, t_end, save_every=t_end / 8)
    ts = np.array([f.time for f in r.frames])
    amp = np.array(
        [
            np.sum(f.velocity[:, 0] * np.sin(k * f.position[:, 1]))
            / np.sum(np.sin(k * f.position[:, 1]) ** 2)
            for f in r.frames
        ]
    )
    return -np.polyfit(ts, np.log(amp), 1)[0]


def test_shear_wave_decays_at_nu_k2():
    scene, k, nu = shear_wave((fx.Liquid(), fx.Viscosity()))
    rate = decay_rate(scene, k, 1.0 / (nu * k * k))
    print(f"decay rate {rate:.5f} vs nu k^2 = {nu * k * k:.5f} ({rate / (nu * k * k) - 1:+.2%})")
    # measured 0.7% below nu k^2; bound 1.5x that
    assert rate == pytest.approx(nu * k * k, rel=0.011)


def test_shear_wave_without_viscosity_does_not_decay():
    scene, k, nu = shear_wave((fx.Liquid(),))
    rate = decay_rate(scene, k, 1.0 / (nu * k * k))
    assert abs(rate) < 0.01 * nu * k * k
