"""The exact Riemann solver against Toro's published star states and against a second,
independent formulation (bisection on the pressure function, wave speeds from the jump
conditions).

Toro, "Riemann Solvers and Numerical Methods for Fluid Dynamics", 3rd ed. (2009): the initial
data of tests 1-5 (table 4.1) and the exact star values of table 4.3 (p*, u*, rho*_L, rho*_R),
typed from the book, gamma = 1.4.
"""

import numpy as np
import pytest

from mpsas_jax import riemann

TORO = {
    # name: (left (rho, u, p), right (rho, u, p), (p*, u*, rho*_L, rho*_R) as printed)
    "test1": ((1.0, 0.0, 1.0), (0.125, 0.0, 0.1), ("0.30313", "0.92745", "0.42632", "0.26557")),
    "test2": ((1.0, -2.0, 0.4), (1.0, 2.0, 0.4), ("0.00189", "0.00000", "0.02185", "0.02185")),
    "test3": ((1.0, 0.0, 1000.0), (1.0, 0.0, 0.01), ("460.894", "19.5975", "0.57506", "5.99924")),
    "test4": ((1.0, 0.0, 0.01), (1.0, 0.0, 100.0), ("46.0950", "-6.19633", "5.99242", "0.57511")),
    "test5": (
        (5.99924, 19.5975, 460.894),
        (5.99242, -6.19633, 46.0950),
        ("1691.64", "8.68975", "14.2823", "31.0426"),
    ),
}


def _unit(printed: str) -> float:
    """One unit in the last printed digit of a table entry."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 10.0**-decimals


@pytest.mark.parametrize("name", list(TORO))
def test_star_states_match_toro_table_4_3(name):
    left, right, table = TORO[name]
    prob = riemann.RiemannProblem(left=left, right=right, gamma=1.4)
    p, u = riemann.star_state(left, right, 1.4)
    t = 0.1
    # the star densities: sample just either side of the contact
    eps = 1e-9
    rho_l = riemann.sample(prob, np.array([prob.x0 + (u - eps) * t]), t)[0][0]
    rho_r = riemann.sample(prob, np.array([prob.x0 + (u + eps) * t]), t)[0][0]
    # half a unit of the last printed digit (the book's rounding); test 5's initial data are
    # themselves the rounded star states of tests 3 and 4, which moves its u* by 2.4 units
    # (measured), so there the bound is 3 units
    k = 3.0 if name == "test5" else 0.5
    for got, printed in zip((p, u, rho_l, rho_r), table):
        assert abs(got - float(printed)) <= k * _unit(printed), (name, got, printed)


def _f_side(p, rho, pk, g):
    """One side's part of Toro's pressure function, written out again: the Rankine-Hugoniot
    relation for a shock, the isentropic one for a rarefaction."""
    if p > pk:
        return (p - pk) * np.sqrt(2.0 / ((g + 1) * rho) / (p + (g - 1) / (g + 1) * pk))
    a = np.sqrt(g * pk / rho)
    return 2 * a / (g - 1) * ((p / pk) ** ((g - 1) / (2 * g)) - 1)


def _waves_by_bisection(left, right, g, x0, t):
    """Star pressure by bisection of ``f_L + f_R + du`` (no Newton), the star velocity from
    the left wave alone, and the wave positions from the jump conditions: a shock's speed from
    mass conservation across it, ``S = (rho* u* - rho u)/(rho* - rho)``, with the shock
    density from the Hugoniot; a rarefaction's head and tail from ``u -+ a``."""
    rl, ul, pl = left
    rr, ur, pr = right

    def f(p):
        return _f_side(p, rl, pl, g) + _f_side(p, rr, pr, g) + ur - ul

    lo, hi = 1e-12, 10 * max(pl, pr) + 1e3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(mid) > 0 else (mid, hi)
    p = 0.5 * (lo + hi)
    u = ul - _f_side(p, rl, pl, g)
    al, ar = np.sqrt(g * pl / rl), np.sqrt(g * pr / rr)
    out = {}
    out["contact"] = x0 + u * t
    for side, (rho, uk, pk, a, sign) in {
        "left": (rl, ul, pl, al, -1),
        "right": (rr, ur, pr, ar, +1),
    }.items():
        if p > pk:
            ratio = p / pk
            mu = (g - 1) / (g + 1)
            rho_s = rho * (ratio + mu) / (mu * ratio + 1)
            speed = (rho_s * u - rho * uk) / (rho_s - rho)
            out[f"{side}_shock"] = x0 + speed * t
        else:
            a_s = a * (p / pk) ** ((g - 1) / (2 * g))
            out[f"{side}_head"] = x0 + (uk + sign * a) * t
            out[f"{side}_tail"] = x0 + (u + sign * a_s) * t
    return p, u, out


@pytest.mark.parametrize("name", list(TORO))
def test_wave_positions_agree_with_an_independent_formulation(name):
    left, right = TORO[name][:2]
    prob = riemann.RiemannProblem(left=left, right=right, gamma=1.4)
    t = 0.05
    p, u, waves = _waves_by_bisection(left, right, 1.4, prob.x0, t)
    p_n, u_n = riemann.star_state(left, right, 1.4)
    got = riemann.wave_positions(prob, t)
    # two exact solutions in float64: Newton stops at a relative change of 1e-12, bisection
    # after 200 halvings; the positions agree to round-off of the star state (~1e-10)
    assert p == pytest.approx(p_n, rel=1e-9)
    assert u == pytest.approx(u_n, rel=1e-9, abs=1e-10)
    assert set(got) == set(waves)
    for key, x in waves.items():
        assert got[key] == pytest.approx(x, rel=1e-9, abs=1e-10), key


def test_sampled_solution_is_piecewise_constant_between_the_waves():
    """Sod at t = 0.2: the sampled solution takes the far states outside the waves and the
    star states of table 4.3 between the rarefaction's tail and the shock."""
    prob = riemann.RiemannProblem(left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1))
    w = riemann.wave_positions(prob, 0.2)
    x = np.array([0.01, w["left_tail"] + 0.01, w["contact"] + 0.01, 0.99])
    rho, u, p = riemann.sample(prob, x, 0.2)
    np.testing.assert_allclose(rho, [1.0, 0.42632, 0.26557, 0.125], atol=5e-6)
    np.testing.assert_allclose(u, [0.0, 0.92745, 0.92745, 0.0], atol=5e-6)
    np.testing.assert_allclose(p, [1.0, 0.30313, 0.30313, 0.1], atol=5e-6)
