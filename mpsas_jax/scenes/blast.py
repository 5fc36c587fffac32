"""Two-dimensional blasts: the Sedov–Taylor point explosion and Noh's implosion."""

from __future__ import annotations

import numpy as np

from .. import effects as fx
from ..blast import NohProblem, SedovProblem
from ..config import Config
from ..neighbors import Domain
from ..resources import check_memory
from ..state import FLUID, Params
from .base import Scene, make_state, strip_lattice
from .gas import gas_material

__all__ = ["sedov", "noh"]


def _gas_config(l0: float, n: int, what: str, kernel: str) -> Config:
    """The gas effects of the shock tubes, without walls, checked against the memory."""
    effects = (gas_material(kernel), fx.ArtificialViscosity(), fx.ArtificialConductivity())
    config = Config(dim=2, l0=l0, effects=effects, cfl=0.25, dt_max=1.0)
    check_memory(n, config, what=what)
    return config


def _centred_lattice(columns: int, rows: int, dx: float):
    """A hexagonal lattice of ``columns x rows`` points, shifted so that the point nearest the
    box centre sits on the origin; returns ``(points, lower corner, box)``."""
    pts, _, dy = strip_lattice(np.arange(columns), rows, dx, hexagonal=True)
    box = np.array([columns * dx, rows * dy])
    centre = pts[np.argmin(np.sum((pts - box / 2) ** 2, -1))]
    return pts - centre, -centre, box


def _scene(name, config, domain, state, prob, options) -> Scene:
    """The blast's :class:`Scene` (float64 params; ``options`` recorded as plain values)."""
    plain = {
        k: (v if isinstance(v, str) else int(v) if k == "resolution" else float(v))
        for k, v in options.items()
    }
    return Scene(
        name=name,
        config=config,
        domain=domain,
        params=Params(gamma=float(prob.gamma)).astype(np.float64),
        state=state,
        t_end=float(prob.t_end),
        reference=prob,
        options=plain,
    )


def _check_resolution(resolution, least: int):
    if not (isinstance(resolution, (int, np.integer)) and resolution >= least):
        raise ValueError(f"resolution must be an integer >= {least}, got {resolution!r}")


def sedov(
    energy: float = 1.0,
    density: float = 1.0,
    gamma: float = 1.4,
    resolution: int = 100,
    pressure: float = 1e-5,
    deposit_radius: float = 2.0,
    t_end: float = 0.1,
    kernel: str = "mps",
) -> Scene:
    """Sedov–Taylor blast: energy deposited at the origin of a uniform gas at rest, in 2D.

    The gas fills the periodic square ``[-1/2, 1/2]^2`` (as close as a hexagonal lattice of
    ``resolution`` columns, an even number of rows and a particle on the origin allows) at
    ``density`` and ``pressure``. The blast's energy goes into the internal energy of the
    particles within ``r_d = deposit_radius l0`` of the origin: particle ``i`` gets
    ``E w_i / sum_j m_j w_j`` per unit mass, ``w_i = (1 - (r_i/r_d)^2)^2``. The shock radius
    then follows ``R = xi0 (E t^2/rho0)^(1/4)`` (:class:`mpsas_jax.blast.SedovProblem`).

    Args:
      energy: the blast's energy per unit length of the axis (> 0).
      density, pressure: the gas at rest (> 0; the similarity solution assumes a cold gas).
      gamma: ratio of specific heats (> 1).
      resolution: particles across the box (>= 16).
      deposit_radius: radius of the deposit in ``l0`` (>= 1; 1 puts it all on one particle).
      t_end: end time (default 0.1: ``R = 0.32``); the shock must stay within ``r = 0.45``.
      kernel: the gas's kernel, ``"mps"`` (default) or ``"wendland"``.
    """
    _check_resolution(resolution, 16)
    for name, v in (("energy", energy), ("density", density), ("pressure", pressure)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be > 0 and finite, got {v!r}")
    if not deposit_radius >= 1.0:
        raise ValueError(f"deposit_radius must be >= 1 (in l0), got {deposit_radius!r}")
    prob = SedovProblem(float(energy), float(density), float(gamma), float(pressure), 2, t_end)
    if not t_end > 0:
        raise ValueError(f"t_end must be > 0, got {t_end!r}")
    if prob.shock_radius(t_end) > 0.45:
        raise ValueError(
            f"the shock reaches r = {float(prob.shock_radius(t_end)):.3f} by t_end = {t_end}, "
            "past r = 0.45 (the periodic box's half-width is 0.5): pass a smaller t_end or "
            "energy"
        )
    dx = 1.0 / resolution
    rows = 2 * int(round(1.0 / (dx * np.sqrt(3.0))))  # even, so that the box is periodic
    pos, lower, box = _centred_lattice(resolution, rows, dx)
    l0 = float(np.sqrt(dx * dx * np.sqrt(3.0) / 2.0))
    n = len(pos)
    config = _gas_config(l0, n, f"sedov(resolution={resolution})", kernel)
    mass = np.full(n, density * l0**2)
    r = np.sqrt(np.sum(pos**2, -1))
    profile = np.clip(1.0 - (r / (deposit_radius * l0)) ** 2, 0.0, None) ** 2
    e0 = pressure / ((gamma - 1.0) * density)
    e = e0 + energy * profile / np.sum(mass * profile)
    rho = np.full(n, float(density))
    state = make_state(
        pos, np.zeros_like(pos), rho, (gamma - 1) * rho * e, e, mass, np.full(n, FLUID)
    )
    domain = Domain(box=tuple(box), periodic=(True, True), lower=tuple(lower))
    options = dict(energy=energy, density=density, gamma=gamma, resolution=resolution)
    options.update(pressure=pressure, deposit_radius=deposit_radius, t_end=t_end, kernel=kernel)
    return _scene("sedov", config, domain, state, prob, options)


def noh(
    gamma: float = 5.0 / 3.0,
    resolution: int = 50,
    radius: float = 1.0,
    pressure: float = 1e-6,
    t_end: float = 0.6,
    kernel: str = "mps",
) -> Scene:
    """Noh's implosion in 2D: cold gas (``rho = 1``) moving towards the origin at unit speed.

    The gas fills the disc of ``radius`` on a hexagonal lattice of ``resolution`` spacings per
    unit length with a particle on the origin (at rest); every other particle moves at
    ``-r/|r|``. Its outer edge is free: the gas is cold, so nothing travels in from it. The
    gas that reaches the shock (at ``(gamma - 1) t/2``) by ``t_end`` starts within
    ``(gamma + 1) t_end/2`` of the centre, so the default ``t_end = 0.6`` leaves the exact
    solution intact out to beyond the shock (:class:`mpsas_jax.blast.NohProblem`).

    Args:
      gamma: ratio of specific heats (> 1; default 5/3).
      resolution: lattice spacings per unit length (>= 10).
      radius: the disc's radius (> 0).
      pressure: the cold gas's pressure (> 0, small).
      t_end: end time (> 0), with ``(gamma + 1) t_end/2`` at least 2 spacings inside the disc.
      kernel: the gas's kernel, ``"mps"`` (default) or ``"wendland"``.
    """
    _check_resolution(resolution, 10)
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be > 0, got {radius!r}")
    if not (np.isfinite(pressure) and pressure > 0):
        raise ValueError(f"pressure must be > 0 and finite, got {pressure!r}")
    if not (np.isfinite(gamma) and gamma > 1):
        raise ValueError(f"gamma must be > 1, got {gamma!r}")
    prob = NohProblem(gamma=float(gamma), pressure=float(pressure), t_end=float(t_end))
    dx = 1.0 / resolution
    reach = 0.5 * (gamma + 1.0) * t_end + 2.0 * dx  # the gas the shock meets by t_end, a margin
    if not (t_end > 0 and reach <= radius):
        raise ValueError(
            f"t_end must be > 0 with (gamma + 1) t_end/2 + 2 spacings <= radius, got t_end = "
            f"{t_end!r} (that needs radius >= {reach:.3g}): the gas the shock meets by t_end "
            "must start inside the disc; pass a larger radius or a smaller t_end"
        )
    cols = 2 * int(np.ceil(radius / dx)) + 3
    rows = 2 * int(np.ceil(radius / (dx * np.sqrt(3.0) / 2.0))) + 4
    pts, _, _ = _centred_lattice(cols, rows, dx)
    r = np.sqrt(np.sum(pts**2, -1))
    pos, r = pts[r <= radius], r[r <= radius]
    n = len(pos)
    l0 = float(np.sqrt(dx * dx * np.sqrt(3.0) / 2.0))
    config = _gas_config(l0, n, f"noh(resolution={resolution})", kernel)
    vel = -pos / np.where(r > 0, r, 1.0)[:, None]
    rho = np.ones(n)
    e = np.full(n, pressure / (gamma - 1.0))
    state = make_state(pos, vel, rho, (gamma - 1) * rho * e, e, rho * l0**2, np.full(n, FLUID))
    margin = 4.0 * l0
    domain = Domain(
        box=(2 * (radius + margin),) * 2, periodic=(False, False), lower=(-radius - margin,) * 2
    )
    options = dict(gamma=gamma, resolution=resolution, radius=radius, pressure=pressure)
    options.update(t_end=t_end, kernel=kernel)
    return _scene("noh", config, domain, state, prob, options)
