"""Exact solution of the 1D Riemann problem for an ideal gas (Toro 2009, chapter 4).

Given left/right states ``(rho, u, p)`` and ``gamma``, :func:`star_state` finds the star pressure
and velocity by Newton iteration on Toro's pressure function (eq. 4.5), and :func:`sample`
evaluates the self-similar solution ``(rho, u, p)(x, t)`` (section 4.5). Pure NumPy, float64.
"""

from __future__ import annotations

import csv
import dataclasses
from importlib import resources

import numpy as np

__all__ = ["RiemannProblem", "star_state", "sample", "wave_positions", "standard_problems"]


@dataclasses.dataclass(frozen=True)
class RiemannProblem:
    """A Riemann problem: states ``(rho, u, p)`` either side of ``x0`` on ``x_range``."""

    left: tuple[float, float, float]
    right: tuple[float, float, float]
    gamma: float = 1.4
    x0: float = 0.5
    x_range: tuple[float, float] = (0.0, 1.0)
    t_end: float = 0.2
    name: str = "custom"

    def __post_init__(self):
        for side, st in (("left", self.left), ("right", self.right)):
            if len(st) != 3:
                raise ValueError(f"{side} state must be (rho, u, p), got {st!r}")
            rho, u, p = (float(v) for v in st)
            if not (np.isfinite(rho) and rho > 0):
                raise ValueError(f"{side} state density must be > 0 and finite, got {rho}")
            if not (np.isfinite(p) and p > 0):
                raise ValueError(f"{side} state pressure must be > 0 and finite, got {p}")
            if not np.isfinite(u):
                raise ValueError(f"{side} state velocity must be finite, got {u}")
        if not (np.isfinite(self.gamma) and self.gamma > 1):
            raise ValueError(f"gamma must be > 1, got {self.gamma}")
        lo, hi = self.x_range
        if not lo < hi:
            raise ValueError(
                f"x_range must be (x_min, x_max) with x_min < x_max, got {self.x_range}"
            )
        if not lo < self.x0 < hi:
            raise ValueError(f"diaphragm x0 must lie inside x_range {self.x_range}, got {self.x0}")

    def star(self):
        return star_state(self.left, self.right, self.gamma)

    def sample(self, x, t):
        return sample(self, x, t)


def _sound(rho, p, g):
    return np.sqrt(g * p / rho)


def _f(p, rho, pk, g):
    """Toro eq. (4.6)-(4.7): f_K and its derivative."""
    a = _sound(rho, pk, g)
    if p > pk:  # shock
        A = 2.0 / ((g + 1) * rho)
        B = (g - 1) / (g + 1) * pk
        s = np.sqrt(A / (p + B))
        return (p - pk) * s, s * (1 - 0.5 * (p - pk) / (B + p))
    pr = p / pk  # rarefaction
    return (
        2 * a / (g - 1) * (pr ** ((g - 1) / (2 * g)) - 1),
        1.0 / (rho * a) * pr ** (-(g + 1) / (2 * g)),
    )


def star_state(left, right, gamma, tol=1e-12, maxiter=200):
    """``(p*, u*)`` of the exact solution; raises if a vacuum is generated."""
    rl, ul, pl = (float(v) for v in left)
    rr, ur, pr = (float(v) for v in right)
    g = float(gamma)
    al, ar = _sound(rl, pl, g), _sound(rr, pr, g)
    if 2 * (al + ar) / (g - 1) <= ur - ul:
        raise ValueError("the initial data generate a vacuum (pressure positivity condition fails)")
    # two-rarefaction initial guess (Toro eq. 4.46), robust across the standard tests
    z = (g - 1) / (2 * g)
    p = ((al + ar - 0.5 * (g - 1) * (ur - ul)) / (al / pl**z + ar / pr**z)) ** (1 / z)
    p = max(p, 1e-14 * min(pl, pr))
    for _ in range(maxiter):
        fl, dfl = _f(p, rl, pl, g)
        fr, dfr = _f(p, rr, pr, g)
        p_new = p - (fl + fr + ur - ul) / (dfl + dfr)
        p_new = max(p_new, 1e-3 * p)
        if abs(p_new - p) <= tol * 0.5 * (p_new + p):
            p = p_new
            break
        p = p_new
    fl, _ = _f(p, rl, pl, g)
    fr, _ = _f(p, rr, pr, g)
    u = 0.5 * (ul + ur) + 0.5 * (fr - fl)
    return p, u


def _sample_point(s, left, right, g, ps, us):
    """State at similarity coordinate ``s = (x - x0)/t`` (Toro section 4.5)."""
    rl, ul, pl = left
    rr, ur, pr = right
    if s <= us:  # left of contact
        al = _sound(rl, pl, g)
        if ps > pl:  # left shock
            sl = ul - al * np.sqrt((g + 1) / (2 * g) * ps / pl + (g - 1) / (2 * g))
            if s <= sl:
                return rl, ul, pl
            r = rl * (ps / pl + (g - 1) / (g + 1)) / ((g - 1) / (g + 1) * ps / pl + 1)
            return r, us, ps
        shl = ul - al
        if s <= shl:
            return rl, ul, pl
        ast = al * (ps / pl) ** ((g - 1) / (2 * g))
        stl = us - ast
        if s > stl:
            return rl * (ps / pl) ** (1 / g), us, ps
        c = 2 / (g + 1) + (g - 1) / ((g + 1) * al) * (ul - s)
        return (
            rl * c ** (2 / (g - 1)),
            2 / (g + 1) * (al + (g - 1) / 2 * ul + s),
            pl * c ** (2 * g / (g - 1)),
        )
    ar = _sound(rr, pr, g)
    if ps > pr:  # right shock
        sr = ur + ar * np.sqrt((g + 1) / (2 * g) * ps / pr + (g - 1) / (2 * g))
        if s >= sr:
            return rr, ur, pr
        r = rr * (ps / pr + (g - 1) / (g + 1)) / ((g - 1) / (g + 1) * ps / pr + 1)
        return r, us, ps
    shr = ur + ar
    if s >= shr:
        return rr, ur, pr
    ast = ar * (ps / pr) ** ((g - 1) / (2 * g))
    str_ = us + ast
    if s < str_:
        return rr * (ps / pr) ** (1 / g), us, ps
    c = 2 / (g + 1) - (g - 1) / ((g + 1) * ar) * (ur - s)
    return (
        rr * c ** (2 / (g - 1)),
        2 / (g + 1) * (-ar + (g - 1) / 2 * ur + s),
        pr * c ** (2 * g / (g - 1)),
    )


def sample(problem: RiemannProblem, x, t):
    """Exact ``(rho, u, p)`` arrays at positions ``x`` and time ``t > 0``."""
    x = np.asarray(x, np.float64)
    if t <= 0:
        raise ValueError(f"t must be > 0 to sample the Riemann solution, got {t}")
    g = float(problem.gamma)
    left = tuple(float(v) for v in problem.left)
    right = tuple(float(v) for v in problem.right)
    ps, us = star_state(left, right, g)
    out = np.array(
        [_sample_point((xi - problem.x0) / t, left, right, g, ps, us) for xi in x.ravel()]
    )
    return tuple(out[:, k].reshape(x.shape) for k in range(3))


def wave_positions(problem: RiemannProblem, t):
    """Positions of the contact and of the shock(s)/rarefaction edges at time ``t``.

    Returns a dict with ``contact`` and, for each side, ``left_shock`` or
    ``left_head``/``left_tail`` and ``right_shock`` or ``right_head``/``right_tail``.
    """
    g = float(problem.gamma)
    rl, ul, pl = (float(v) for v in problem.left)
    rr, ur, pr = (float(v) for v in problem.right)
    ps, us = star_state(problem.left, problem.right, g)
    x0 = problem.x0
    out = {"contact": x0 + us * t}
    al, ar = _sound(rl, pl, g), _sound(rr, pr, g)
    if ps > pl:
        out["left_shock"] = x0 + t * (
            ul - al * np.sqrt((g + 1) / (2 * g) * ps / pl + (g - 1) / (2 * g))
        )
    else:
        out["left_head"] = x0 + t * (ul - al)
        out["left_tail"] = x0 + t * (us - al * (ps / pl) ** ((g - 1) / (2 * g)))
    if ps > pr:
        out["right_shock"] = x0 + t * (
            ur + ar * np.sqrt((g + 1) / (2 * g) * ps / pr + (g - 1) / (2 * g))
        )
    else:
        out["right_head"] = x0 + t * (ur + ar)
        out["right_tail"] = x0 + t * (us + ar * (ps / pr) ** ((g - 1) / (2 * g)))
    return out


def standard_problems() -> dict[str, tuple[RiemannProblem, float, float]]:
    """The problems of ``data/riemann_problems.csv``: name -> (problem, p_star, u_star)."""
    text = resources.files("mpsas_jax").joinpath("data/riemann_problems.csv").read_text()
    rows = [r for r in text.splitlines() if r and not r.startswith("#")]
    out = {}
    for rec in csv.DictReader(rows):
        f = {k: float(v) for k, v in rec.items() if k != "name"}
        prob = RiemannProblem(
            left=(f["rho_L"], f["u_L"], f["p_L"]),
            right=(f["rho_R"], f["u_R"], f["p_R"]),
            gamma=f["gamma"],
            x0=f["x0"],
            x_range=(f["x_min"], f["x_max"]),
            t_end=f["t_end"],
            name=rec["name"],
        )
        out[rec["name"]] = (prob, f["p_star"], f["u_star"])
    return out
