"""Exact solutions of the point blast (Sedov 1959; Taylor 1950) and of Noh's implosion (Noh 1987).

Sedov–Taylor: energy ``E`` released at a point of a cold uniform gas ``rho0`` in ``j``
dimensions drives a strong shock at ``R(t) = xi0 (E t^2/rho0)^(1/(j+2))``. With ``xi = r/R``,
``delta = 2/(j+2)`` (``R ~ t^delta``) and the profiles ``v = R' f(xi)``, ``rho = rho0 g(xi)``,
``P = rho0 R'^2 h(xi)``, mass, momentum and entropy conservation become the ODEs

    (f - xi) g' + g f'                 = -(j - 1) g f / xi
    (f - xi) f' + h'/g                 = -((delta - 1)/delta) f
    (f - xi) h' - gamma (h/g)(f - xi) g' = -2 ((delta - 1)/delta) h

with the strong-shock values ``f = h = 2/(gamma+1)``, ``g = (gamma+1)/(gamma-1)`` at ``xi = 1``.
They are integrated from the shock to the centre (RK4 in ``ln xi``), and the energy integral
``E = rho0 R'^2 R^j sigma_j I``, ``I = int_0^1 (g f^2/2 + h/(gamma-1)) xi^(j-1) dxi``
(``sigma_j = 2, 2 pi, 4 pi``) gives ``xi0 = (delta^2 sigma_j I)^(-1/(j+2))``
(Kamm & Timmes 2007 give the same constants: 1.00402 for ``j = 2``, ``gamma = 1.4``).

Noh: cold gas moving in at speed 1; a shock leaves the centre at ``(gamma - 1)/2``, behind it the
gas is at rest with ``rho = rho0 ((gamma+1)/(gamma-1))^j`` and ``e = 1/2``; ahead of it
``rho = rho0 (1 + t/r)^(j-1)``. Pure NumPy, float64.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

__all__ = [
    "SedovProblem",
    "NohProblem",
    "sedov_profiles",
    "sedov_xi0",
    "radial_profile",
    "shock_radius",
    "total_energy",
]


def _rhs(s, y, gamma, j, delta):
    """``d(f, g, h)/d ln xi`` of the similarity ODEs at ``xi = exp(s)``."""
    xi = np.exp(s)
    f, g, h = y
    a = f - xi
    k = (delta - 1.0) / delta
    mat = np.array([[g, a, 0.0], [a, 0.0, 1.0 / g], [0.0, -gamma * h * a / g, a]])
    rhs = np.array([-(j - 1) * g * f / xi, -k * f, -2.0 * k * h])
    return xi * np.linalg.solve(mat, rhs)


@functools.lru_cache(maxsize=16)
def _profiles(gamma: float, j: int, xi_min: float = 1e-6, steps: int = 4000):
    """``(xi, f, g, h)`` on a grid from 1 down to ``xi_min`` (RK4 in ``ln xi``)."""
    delta = 2.0 / (j + 2)
    y = np.array([2.0 / (gamma + 1), (gamma + 1) / (gamma - 1), 2.0 / (gamma + 1)])
    s_grid = np.linspace(0.0, np.log(xi_min), steps + 1)
    ds = s_grid[1] - s_grid[0]
    out = [y]
    for s in s_grid[:-1]:
        k1 = _rhs(s, y, gamma, j, delta)
        k2 = _rhs(s + ds / 2, y + ds / 2 * k1, gamma, j, delta)
        k3 = _rhs(s + ds / 2, y + ds / 2 * k2, gamma, j, delta)
        k4 = _rhs(s + ds, y + ds * k3, gamma, j, delta)
        y = y + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(y)
    f, g, h = np.array(out).T
    return np.exp(s_grid), f, g, h


def sedov_xi0(gamma: float = 1.4, dim: int = 2) -> float:
    """The constant ``xi0`` of ``R = xi0 (E t^2/rho0)^(1/(dim+2))`` (energy integral above)."""
    _check(gamma, dim)
    xi, f, g, h = _profiles(float(gamma), int(dim))
    integrand = (0.5 * g * f**2 + h / (gamma - 1.0)) * xi ** (dim - 1)
    # Simpson's rule in ln xi (uniform grid, ``dxi = xi ds``); below xi_min is below round-off
    y = integrand * xi
    ds = np.log(xi[0] / xi[1])
    integral = float(ds / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
    if not (np.isfinite(integral) and integral > 0):
        raise ValueError(
            f"no similarity solution for gamma = {gamma} in {dim}D (the energy integral is "
            f"{integral:.3g}); gamma in [1.1, 3] is supported"
        )
    sigma = {1: 2.0, 2: 2.0 * np.pi, 3: 4.0 * np.pi}[int(dim)]
    delta = 2.0 / (dim + 2)
    return float((delta**2 * sigma * integral) ** (-1.0 / (dim + 2)))


def sedov_profiles(gamma: float = 1.4, dim: int = 2):
    """The similarity profiles ``(xi, f, g, h)`` (increasing ``xi`` in ``(0, 1]``): velocity
    ``R' f``, density ``rho0 g`` and pressure ``rho0 R'^2 h`` at ``r = xi R``."""
    _check(gamma, dim)
    xi, f, g, h = _profiles(float(gamma), int(dim))
    return xi[::-1], f[::-1], g[::-1], h[::-1]


def _check(gamma, dim):
    if not (np.isfinite(gamma) and gamma > 1):
        raise ValueError(f"gamma must be > 1, got {gamma}")
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim}")


@dataclasses.dataclass(frozen=True)
class SedovProblem:
    """A point blast: energy ``energy`` (per unit length of the axis in 2D) at the origin of a
    gas ``density`` at rest with the background pressure ``pressure`` (negligible for the
    similarity solution, which assumes a cold gas)."""

    energy: float = 1.0
    density: float = 1.0
    gamma: float = 1.4
    pressure: float = 1e-5
    dim: int = 2
    t_end: float = 0.1

    @property
    def xi0(self) -> float:
        return sedov_xi0(self.gamma, self.dim)

    def shock_radius(self, t):
        """``R(t) = xi0 (E t^2/rho0)^(1/(j+2))``."""
        t = np.asarray(t, float)
        return self.xi0 * (self.energy * t**2 / self.density) ** (1.0 / (self.dim + 2))

    def sample(self, r, t):
        """Exact ``(rho, |v|, P)`` at radii ``r`` and time ``t > 0``."""
        r = np.asarray(r, float)
        big_r = float(self.shock_radius(t))
        speed = 2.0 / (self.dim + 2) * big_r / t
        xi, f, g, h = sedov_profiles(self.gamma, self.dim)
        x = r / big_r
        inside = x <= 1.0
        g = np.maximum(g, 0.0)  # the integration leaves round-off of either sign near 0
        rho = np.where(inside, self.density * np.interp(x, xi, g, left=0.0), self.density)
        vel = np.where(inside, speed * np.interp(x, xi, f, left=0.0), 0.0)
        p_in = self.density * speed**2 * np.interp(x, xi, h, left=h[0])
        return rho, vel, np.where(inside, p_in, self.pressure)


@dataclasses.dataclass(frozen=True)
class NohProblem:
    """Noh's implosion: gas of density ``density`` moving towards the origin at unit speed."""

    gamma: float = 5.0 / 3.0
    density: float = 1.0
    pressure: float = 1e-6
    dim: int = 2
    t_end: float = 0.6

    def shock_radius(self, t):
        """``R_s = (gamma - 1) t / 2``."""
        return 0.5 * (self.gamma - 1.0) * np.asarray(t, float)

    @property
    def post_shock_density(self) -> float:
        return self.density * ((self.gamma + 1.0) / (self.gamma - 1.0)) ** self.dim

    def sample(self, r, t):
        """Exact ``(rho, |v|, P)`` at radii ``r`` and time ``t``."""
        r = np.asarray(r, float)
        inside = r < self.shock_radius(t)
        ahead = self.density * (1.0 + t / np.maximum(r, 1e-300)) ** (self.dim - 1)
        rho = np.where(inside, self.post_shock_density, ahead)
        p = np.where(inside, 0.5 * (self.gamma - 1.0) * self.post_shock_density, self.pressure)
        return rho, np.where(inside, 0.0, 1.0), p


def _fluid(frame):
    from .state import FLUID

    return np.asarray(frame.kind) == FLUID


def radial_profile(frame, field: str, bin_width: float, r_max: float, sectors: int = 1):
    """Mean of ``field`` (a frame attribute, or ``"speed"``/``"radial_velocity"``) over fluid
    particles in rings ``[k w, (k+1) w)`` about the origin, ``w = bin_width``; with
    ``sectors > 1`` also split into that many equal angles from the +x axis. Returns
    ``(ring centres (K,), means (sectors, K))``, NaN in an empty bin."""
    fluid = _fluid(frame)
    x = np.asarray(frame.position, np.float64)[fluid]
    r = np.sqrt(np.sum(x**2, -1))
    if field in ("speed", "radial_velocity"):
        u = np.asarray(frame.velocity, np.float64)[fluid]
        if field == "speed":
            values = np.sqrt(np.sum(u**2, -1))
        else:
            values = np.sum(u * x, -1) / np.where(r > 0, r, 1.0)
    else:
        values = np.asarray(getattr(frame, field), np.float64)[fluid]
    k = int(np.ceil(r_max / bin_width))
    ring = np.minimum((r / bin_width).astype(int), k)  # k: beyond r_max, dropped below
    angle = np.mod(np.arctan2(x[:, 1], x[:, 0]), 2 * np.pi)
    sector = np.minimum((angle / (2 * np.pi / sectors)).astype(int), sectors - 1)
    flat = sector * (k + 1) + ring
    total = np.bincount(flat, values, minlength=sectors * (k + 1)).reshape(sectors, k + 1)
    count = np.bincount(flat, minlength=sectors * (k + 1)).reshape(sectors, k + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(count > 0, total / count, np.nan)[:, :k]
    return (np.arange(k) + 0.5) * bin_width, means


def _outer_crossing(r, values, level):
    """The outermost radius where ``values`` falls through ``level`` (linear in between)."""
    above = np.nonzero(values > level)[0]
    if len(above) == 0:
        return np.nan
    i = above[-1]
    if i + 1 >= len(r) or not np.isfinite(values[i + 1]):
        return float(r[i])
    frac = (values[i] - level) / (values[i] - values[i + 1])
    return float(r[i] + frac * (r[i + 1] - r[i]))


def shock_radius(frame, scene, sectors: int = 1, bin_width: float = 1.0):
    """The blast's shock radius: the outermost radius where the azimuthally averaged density
    (rings of ``bin_width l0``) is above the mean of the density just ahead of the exact shock
    and the profile's peak. With ``sectors > 1``, one radius per sector, ``(sectors,)``."""
    prob = scene.reference
    t = float(frame.time)
    l0 = scene.config.l0
    r_max = float(np.max(np.abs(np.asarray(scene.domain.lower))))
    r, dens = radial_profile(frame, "density", bin_width * l0, r_max, sectors)
    ahead = float(prob.sample(np.array([prob.shock_radius(t) * 1.05 + 1e-12]), t)[0][0])
    out = np.array([_outer_crossing(r, d, 0.5 * (ahead + np.nanmax(d))) for d in dens])
    return out if sectors > 1 else float(out[0])


def total_energy(frame, scene) -> float:
    """``sum_i m_i (e_i + |u_i|^2/2)`` over the fluid (the masses are the scene's)."""
    fluid = _fluid(frame)
    m = np.asarray(scene.state.mass, np.float64)[fluid]
    u = np.asarray(frame.velocity, np.float64)[fluid]
    e = np.asarray(frame.energy, np.float64)[fluid]
    return float(np.sum(m * (e + 0.5 * np.sum(u * u, -1))))
