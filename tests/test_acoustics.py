"""Sound speed of the MPS-AS split: c^2 = gamma P / rho (docs/method.md)."""

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.scenes import Scene, make_state, strip_lattice
from mpsas_jax.scenes.gas import gas_material


def standing_wave(material, nx=64, ny=12, amp=1e-3, cfl=0.25, hexagonal=True):
    """u = amp sin(2 pi x) in a periodic strip of gas with rho = 1.4, P = 1 (so c = 1), on the
    shock tube's lattice: hexagonal (default) or square, ``nx`` particles per wavelength along
    each row and ``ny`` rows."""
    pos, _, dy = strip_lattice(np.arange(nx), ny, 1.0 / nx, hexagonal)
    l0 = np.sqrt(dy / nx)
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
    params = m.Params(gamma=g).astype(np.float64)
    dom = m.Domain(box=(1.0, ny * dy), periodic=(True, True))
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
    measured_speed.transverse = max(float(np.abs(f.velocity[:, 1]).max()) for f in r.frames)
    return (np.pi / np.mean(np.diff(zc))) / k, zc


def test_sound_speed_difference_form():
    """The consistent (difference-form) pressure force with the continuity density carries
    sound at c = sqrt(gamma P/rho) to 2% (square lattice)."""
    sc = standing_wave(fx.IdealGas(conservative=False), hexagonal=False)
    c, zc = measured_speed(sc)
    assert len(zc) >= 2
    assert c == pytest.approx(1.0, rel=0.02)


@pytest.mark.parametrize(
    "kernel, nx, rel", [("wendland", 64, 0.008), ("wendland", 128, 0.008), ("mps", 64, 0.02)]
)
def test_sound_speed_default_scheme(kernel, nx, rel):
    """The shock tube's gas (conservative pressure force; the Wendland weight at 3.0 l0 by
    default, the MPS weight at 3.5 l0 as the option) on its hexagonal lattice carries sound at
    c = sqrt(gamma P/rho), at 64 and 128 particles per wavelength. Measured: 0.9948 and 0.9962
    with the Wendland weight (held to 0.8%, 1.5x), 1.015 with the MPS weight (held to 2%);
    the lattice stays put (no transverse motion)."""
    sc = standing_wave(gas_material(kernel, 20.0 if kernel == "wendland" else 0.0), nx=nx)
    c, zc = measured_speed(sc)
    print(f"{kernel}, nx = {nx}: c = {c:.4f}, max |v_y| = {measured_speed.transverse:.2e}")
    assert len(zc) >= 2
    assert c == pytest.approx(1.0, rel=rel)
    assert measured_speed.transverse < 1e-3 * 1e-3  # a thousandth of the wave's amplitude


@pytest.mark.xfail(
    strict=True,
    reason="known defect (docs/limitations.md): on a square lattice the conservative symmetric "
    "pressure force adds the zeroth-order term 2 P_i sum_j v_j s_i r_ij w/r^2 on top of the "
    "continuity density's response (measured c = 1.039 at 64 per wavelength; at 128 the square "
    "lattice shears away, transverse speed 0.13, experiments/shock_tubes.json); the shock tube therefore uses a hexagonal "
    "lattice",
)
def test_sound_speed_conservative_form_square_lattice():
    sc = standing_wave(fx.IdealGas(), hexagonal=False)
    c, zc = measured_speed(sc)
    assert c == pytest.approx(1.0, rel=0.02)
