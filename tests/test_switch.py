"""The artificial-viscosity switches on Sod's shock: how fast ``alpha`` answers a shock."""

import dataclasses

import jax
import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax.riemann import wave_positions

jax.config.update("jax_enable_x64", True)


def _sod_from_alpha_min(switch, resolution=50):
    """Sod with every particle started at ``alpha_min`` (so that what ``alpha`` reaches is the
    switch's own answer, not the decay of a high start), without particle shifting (the
    figures below are the switch's alone; tests/test_shifting.py differentiates the shift)."""
    sc = m.scenes.shock_tube(resolution=resolution, shifting=False)
    effects = tuple(
        dataclasses.replace(e, switch=switch) if isinstance(e, m.effects.ArtificialViscosity) else e
        for e in sc.config.effects
    )
    alpha0 = np.full(sc.state.alpha.shape, float(sc.params.av_alpha_min))
    return sc.replace(
        config=sc.config.replace(effects=effects), state=sc.state.replace(alpha=alpha0)
    )


def _alpha_around_shock(switch, t=0.05):
    sc = _sod_from_alpha_min(switch)
    st = m.simulate(sc, t, progress=False).state
    x = np.asarray(st.position)[:, 0]
    alpha = np.asarray(st.alpha)
    fluid = np.asarray(st.kind) == m.FLUID
    shock = wave_positions(sc.reference, t)["right_shock"]
    l0 = sc.config.l0
    behind = fluid & (x > shock - 4 * l0) & (x <= shock)
    ahead = fluid & (x > shock + 2 * l0) & (x < shock + 4 * l0)
    far = fluid & (x > shock + 10 * l0)
    a_max = float(sc.params.av_alpha)
    return alpha[behind].max() / a_max, alpha[ahead].max() / a_max, alpha[far].max() / a_max


def test_cullen_dehnen_rises_at_the_shock_and_ahead_of_it():
    """Cullen & Dehnen's switch reads the rate at which the flow converges: by t = 0.05 (about
    25 steps) ``alpha`` at Sod's shock is near ``alpha_max``, and it has risen ahead of the
    shock already, while the gas far ahead stays at ``alpha_min``."""
    peak, ahead, far = _alpha_around_shock(m.effects.CullenDehnen())
    # measured: peak 0.72, 2-4 l0 ahead 0.75, far ahead 0.072 (alpha_min / alpha_max); the
    # peak held 10% below (0.80 with the MPS weight, whose kernel reaches 3.5 l0, not 3.0)
    assert peak > 0.65
    assert ahead > 0.55
    assert far < 0.08


def test_morris_monaghan_stays_well_below_alpha_max_at_a_moderate_shock():
    """The Morris & Monaghan source ``max(-div u, 0)`` acts only while a particle crosses the
    shock, so ``alpha`` reaches less than half of ``alpha_max`` there: the reason the switch's
    ``alpha_max`` barely changes Sod's profile."""
    peak, _, far = _alpha_around_shock(m.effects.MorrisMonaghan())
    # measured: peak 0.43 (2-4 l0 ahead of the shock 0.12)
    assert 0.3 < peak < 0.5
    assert far < 0.08


def test_switch_argument_is_checked():
    assert isinstance(m.effects.ArtificialViscosity().switch, m.effects.MorrisMonaghan)
    # the shock tube's own default is Cullen & Dehnen's; the other one is an option away
    for name, kind in (("cullen_dehnen", m.effects.CullenDehnen), (None, m.effects.CullenDehnen),
                       ("morris_monaghan", m.effects.MorrisMonaghan)):  # fmt: skip
        options = {} if name is None else dict(switch=name)
        sc = m.scenes.shock_tube(resolution=20, **options)
        av = next(e for e in sc.config.effects if isinstance(e, m.effects.ArtificialViscosity))
        assert isinstance(av.switch, kind) and sc.options["switch"] == (name or "cullen_dehnen")
    with pytest.raises(ValueError, match="switch must be one of"):
        m.scenes.shock_tube(resolution=20, switch="cd")
    assert m.effects.ArtificialViscosity(switch=False).switch is None
    with pytest.raises(TypeError, match="CullenDehnen"):
        m.effects.ArtificialViscosity(switch="cullen")


# about 45 s: with ``pytest -m long``; the default run checks a gas gradient against differences
# in tests/test_extending.py (the drag example, the default switch) and the liquid's in
# tests/test_differentiable.py
@pytest.mark.long
def test_cullen_dehnen_gradient_is_the_derivative_of_the_run():
    """Sod (25 particles, every particle started at ``alpha_min``, to t = 0.03) with the
    Cullen & Dehnen switch: jax.grad of the density
    error with respect to ``alpha_max`` and the decay constant agrees with central differences
    at h = 1e-4 and 5e-5 relative (the switch's ``max`` and ``where`` are piecewise smooth; a
    difference step that crossed one of their kinks would show). Both difference quotients
    sit at the round-off floor of the measure (the density error, 1.2e-3): they scatter by
    whole ulps of it over ``2 h`` between steps, and AD agrees with them to 12.6 / 32.4 such
    ulps for alpha_max (relative 3.4e-8 / 1.7e-7; at 4e-4 and 2e-4 1.3e-8 / 1.7e-8) and
    3.3 / 11.8 for the decay, whose derivative is 200 times smaller. Each is held to 2.6e-9
    relative plus 48 ulps over ``2 h`` (1.5x the largest). Started
    at ``alpha = 1`` instead, 25 particles keep ``alpha`` above ``alpha_max``
    through t = 0.03 (the decay's derivative is exactly 0). Without a floor under the shear
    limiter's denominator the gradient was NaN (0/0 at rest)."""
    from test_differentiable import _central_differences, _density_error, _value, _with

    sc = _sod_from_alpha_min(m.effects.CullenDehnen(), resolution=25)
    sc = sc.replace(config=sc.config.replace(cg_tol=1e-13))
    t_end = 0.03
    err = _density_error(sc, t_end)
    names = ("av_alpha", "av_decay")

    def loss(vals):
        p = sc.params
        for name, v in zip(names, vals):
            p = _with(p, name, v)
        return err(m.simulate(sc, t_end, params=p).state)

    ad = dict(zip(names, jax.grad(loss)(tuple(_value(sc.params, n) for n in names))))
    fd = _central_differences(sc, t_end, sc.params, names, 1e-4, err)
    values = tuple(_value(sc.params, n) for n in names)
    ulp = np.finfo(np.float64).eps * abs(float(loss(values)))
    for name, value in zip(names, values):
        g = float(ad[name])
        print(f"Sod, Cullen & Dehnen d/d{name}: AD {g:.10e} FD {fd[name]}")
        assert abs(fd[name][0]) > 0, name  # the measure does depend on it
        for f, h in zip(fd[name], (1e-4 * value, 5e-5 * value)):
            assert abs(g - f) <= 2.6e-9 * abs(f) + 48 * ulp / (2 * h), (name, g, f, h)
