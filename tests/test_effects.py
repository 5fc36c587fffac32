"""Effects compose the step: absent ones are not compiled; present ones act as physics says."""

import jax
import jax.extend
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import params_of

import mpsas_jax as m
from mpsas_jax import effects as fx
from mpsas_jax.rollout import neighbor_search
from mpsas_jax.scenes import Scene, make_state


def periodic_gas(effects, n=16, l0=1.0 / 16, velocity=None, gravity=(0.0, 0.0), nu=0.0):
    """Uniform ideal gas (rho = 1, P = 1) in a fully periodic square."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pos = np.stack([(i.ravel() + 0.5) * l0, (j.ravel() + 0.5) * l0], -1)
    vel = np.zeros_like(pos) if velocity is None else velocity(pos)
    N = len(pos)
    state = make_state(
        pos,
        vel,
        np.ones(N),
        np.ones(N),
        np.full(N, 1 / 0.4),
        np.full(N, l0**2),
        np.zeros(N, np.int32),
    )
    config = m.Config(dim=2, l0=l0, effects=tuple(effects), cfl=0.2, dt_max=1.0)
    params = params_of(effects, gravity=gravity, viscosity=nu)
    dom = m.Domain(box=(n * l0, n * l0), periodic=(True, True))
    return Scene(
        name="periodic_gas", config=config, domain=dom, params=params, state=state, t_end=0.1
    )


def _lowered_text(scene):
    st = scene.state.astype(np.float64)
    search = neighbor_search(scene.config, scene.domain)
    nbrs = search.allocate(jnp.asarray(st.position))
    step = m.make_step(scene.config, scene.domain)
    params = scene.params.astype(jnp.float64)
    lowered = jax.jit(step).lower(st, nbrs.idx, params, jnp.asarray(1e-3))
    jaxpr = jax.make_jaxpr(step)(st, nbrs.idx, params, jnp.asarray(1e-3))
    return lowered.as_text(debug_info=True), len(jaxpr.jaxpr.eqns), _count_eqns(jaxpr.jaxpr)


def _count_eqns(jaxpr):
    total = 0
    for eqn in jaxpr.eqns:
        total += 1
        for sub in jax.extend.core.jaxprs_in_params(eqn.params):
            total += _count_eqns(sub)
    return total


@pytest.mark.parametrize(
    "effect", [fx.Viscosity(), fx.Gravity(), fx.ArtificialViscosity(), fx.HeatConduction()]
)
def test_absent_effect_is_not_compiled(effect):
    name = type(effect).__name__
    base = [fx.IdealGas()]
    without = periodic_gas(base)
    with_ = periodic_gas(base + [effect])
    text_wo, _, n_wo = _lowered_text(without)
    text_w, _, n_w = _lowered_text(with_)
    assert name in text_w
    assert name not in text_wo
    assert n_w > n_wo


def test_gravity_accelerates_uniform_gas_at_g():
    """Uniform periodic gas: pressure forces vanish, so the mean velocity is exactly g t."""
    g = (0.0, -2.0)
    on = m.simulate(periodic_gas([fx.IdealGas(), fx.Gravity()], gravity=g), 0.05)
    off = m.simulate(periodic_gas([fx.IdealGas()], gravity=g), 0.05)
    np.testing.assert_allclose(
        np.asarray(on.state.velocity).mean(0), [0.0, -2.0 * 0.05], atol=1e-10
    )
    np.testing.assert_allclose(np.asarray(off.state.velocity), 0.0, atol=1e-10)


def test_viscosity_damps_shear_wave():
    """u_x = U sin(2 pi y / L): viscosity dissipates kinetic energy; without it none is lost."""
    L = 1.0
    shear = lambda p: np.stack([0.01 * np.sin(2 * np.pi * p[:, 1] / L), 0 * p[:, 1]], -1)  # noqa: E731

    def ke(res):
        return float(np.sum(np.asarray(res.state.velocity) ** 2))

    # the difference-form gas keeps an inviscid shear exactly; the conservative default gains
    # kinetic energy in shear (test_conservative_gas_shear_energy below)
    gas = fx.IdealGas(conservative=False)
    ke0 = float(np.sum(shear(np.asarray(periodic_gas([gas]).state.position)) ** 2))
    nu = 0.05
    t = 0.1
    visc = m.simulate(periodic_gas([gas, fx.Viscosity()], velocity=shear, nu=nu), t)
    free = m.simulate(periodic_gas([gas], velocity=shear, nu=nu), t)
    assert ke(free) == pytest.approx(ke0, rel=1e-3)
    decay = ke(visc) / ke0
    assert decay < 0.7  # analytic exp(-2 nu k^2 t) = 0.67; measured precisely in test_viscosity.py
    assert decay > 0.5


@pytest.mark.xfail(
    strict=True,
    reason="known defect (docs/limitations.md): the conservative symmetric pressure force feeds internal "
    "energy into an inviscid shear wave (kinetic energy +2.4% by t = 0.1 at radius 3.5 l0)",
)
def test_conservative_gas_shear_energy():
    shear = lambda p: np.stack([0.01 * np.sin(2 * np.pi * p[:, 1]), 0 * p[:, 1]], -1)  # noqa: E731
    scene = periodic_gas([fx.IdealGas()], velocity=shear)
    ke0 = float(np.sum(np.asarray(scene.state.velocity) ** 2))
    ke1 = float(np.sum(np.asarray(m.simulate(scene, 0.1).state.velocity) ** 2))
    assert ke1 == pytest.approx(ke0, rel=1e-3)


def test_config_requires_one_material():
    with pytest.raises(ValueError, match="exactly one material"):
        m.Config(dim=2, l0=0.1, effects=(fx.Gravity(),))
    with pytest.raises(ValueError, match="exactly one material"):
        m.Config(dim=2, l0=0.1, effects=(fx.IdealGas(), fx.Liquid()))
    with pytest.raises(ValueError, match="Effect objects"):
        m.Config(dim=2, l0=0.1, effects=(fx.IdealGas(), "gravity"))
