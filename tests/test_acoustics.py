"""Sound speed of the MPS-AS split: c^2 = gamma P / rho (../shared/METHOD.md section 2)."""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.scenes import Scene, make_state


def standing_wave(material, nx=64, ny=12, amp=1e-3, cfl=0.25):
    """u = amp sin(2 pi x) in a periodic strip of gas with rho = 1.4, P = 1 (so c = 1)."""
    l0 = 1.0 / nx
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * l0, (j.ravel() + 0.5) * l0], -1)
    n = len(pos)
    rho, P, g = 1.4, 1.0, 1.4
    vel = np.stack([amp * np.sin(2 * np.pi * pos[:, 0]), 0 * pos[:, 0]], -1)
    st = make_state(
        pos,
        vel,
        np.full(n, rho),
        np.full(n, P),
        np.full(n, P / ((g - 1) * rho)),
        np.full(n, rho * l0**2),
        np.zeros(n, np.int32),
    )
    cfg = m.Config(dim=2, l0=l0, effects=(material,), cfl=cfl, dt_max=1.0)
    params = m.Params(gravity=(0.0, 0.0), gamma=g).astype(np.float64)
    dom = m.Domain(box=(1.0, ny * l0), periodic=(True, True))
    return Scene(name="wave", config=cfg, domain=dom, params=params, state=st, t_end=1.0)


def measured_speed(scene, t_end=1.0):
    r = m.simulate(scene, t_end, save_every=0.01, chunk_steps=5)
    ts = np.array([f.time for f in r.frames])
    k = 2 * np.pi
    amp = np.array(
        [
            np.sum(f.velocity[:, 0] * np.sin(k * f.position[:, 0]))
            / np.sum(np.sin(k * f.position[:, 0]) ** 2)
            for f in r.frames
        ]
    )
    s = np.sign(amp)
    zc = np.array(
        [
            ts[q] - amp[q] * (ts[q + 1] - ts[q]) / (amp[q + 1] - amp[q])
            for q in range(len(amp) - 1)
            if s[q] != s[q + 1]
        ]
    )
    # zero crossings of cos(omega t) are half a period apart: omega = pi / spacing, c = omega/k
    return (np.pi / np.mean(np.diff(zc))) / k, zc


def test_sound_speed_difference_form():
    """The consistent (difference-form) pressure force with the continuity density carries
    sound at c = sqrt(gamma P/rho) to 2%."""
    sc = standing_wave(fx.IdealGas(conservative=False))
    c, zc = measured_speed(sc)
    assert len(zc) >= 2
    assert c == pytest.approx(1.0, rel=0.02)


@pytest.mark.xfail(
    strict=True,
    reason="known defect (open issue): the conservative symmetric pressure force adds the "
    "zeroth-order term 2 P_i sum_j v_j s_i r_ij w/r^2, a second density response on top of "
    "the continuity density; measured c = 1.039 at re = 3.5 l0 (1.028 at 4.0)",
)
def test_sound_speed_default_conservative_form():
    sc = standing_wave(fx.IdealGas())
    c, zc = measured_speed(sc)
    assert c == pytest.approx(1.0, rel=0.02)
