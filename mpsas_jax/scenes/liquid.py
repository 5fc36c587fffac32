"""Incompressible free-surface scenes: the liquid limit of MPS-AS (dam break, hydrostatic tank)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import effects as fx
from ..config import Config
from ..neighbors import Domain
from ..resources import check_memory
from ..state import FLUID, Params
from .base import Scene, make_state, tank_walls

__all__ = ["dam_break", "hydrostatic", "DamBreakReference", "HydrostaticReference"]

WALL_LAYERS = 3
DUMMY_LAYERS = 2


@dataclasses.dataclass(frozen=True)
class DamBreakReference:
    """Geometry of a dam break: column ``a x h`` against the back wall at ``x = 0``."""

    a: float
    column_height: float
    tank_width: float
    g: float


@dataclasses.dataclass(frozen=True)
class HydrostaticReference:
    """Water of depth ``depth`` at rest in a tank of width ``width``."""

    width: float
    depth: float
    g: float
    rho: float


def _liquid_config(l0, dt_max, viscosity_on=True):
    effects = [fx.Liquid(), fx.Gravity(), fx.FreeSurface(), fx.Walls(), fx.Collisions()]
    if viscosity_on:
        effects.insert(2, fx.Viscosity())
    return Config(
        dim=2,
        l0=l0,
        effects=tuple(effects),
        re_density=2.1,
        re_laplacian=3.1,
        cfl=0.2,
        dt_max=dt_max,
        cg_maxiter=3000,
    )


def _tank_count(width, height, l0):
    """Number of wall and dummy particles of a tank (for the memory check)."""
    layers = WALL_LAYERS + DUMMY_LAYERS
    nx, ny = int(round(width / l0)), int(round(height / l0))
    return (nx + 2 * layers) * (ny + layers) - nx * ny


def _check_positive(name, v):
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be > 0 and finite, got {v}")


def _tank_scene(name, fluid_pts, width, height, l0, config, params, t_end, reference, options):
    wall_pts, wall_kind = tank_walls(width, height, l0, WALL_LAYERS, DUMMY_LAYERS)
    pos = np.concatenate([fluid_pts, wall_pts])
    kind = np.concatenate([np.full(len(fluid_pts), FLUID, np.int32), wall_kind])
    layers = WALL_LAYERS + DUMMY_LAYERS
    margin = 2.0 * l0
    origin = (layers * l0 + margin, layers * l0 + margin)
    pos = pos + np.asarray(origin)
    # open sky above the tank (as tall again as the tank) so a splash stays inside the box
    box = (width + 2 * (layers * l0 + margin), 2 * height + layers * l0 + 2 * margin)
    domain = Domain(box=box, periodic=(False, False))
    n = len(pos)
    rho0 = float(params.rest_density)
    state = make_state(
        pos,
        np.zeros((n, 2)),
        np.full(n, rho0),
        np.zeros(n),
        np.zeros(n),
        np.full(n, rho0 * l0**2),
        kind,
    )
    return Scene(
        name=name,
        config=config,
        domain=domain,
        params=params,
        state=state,
        t_end=t_end,
        reference=reference,
        origin=origin,
        options=options,
    )


def dam_break(
    column=(0.146, 0.292),
    tank=(0.584, 0.438),
    resolution: int = 20,
    viscosity: float = 1e-6,
    g: float = 9.81,
    t_end: float | None = None,
) -> Scene:
    """Collapse of a water column (Martin & Moyce 1952; Koshizuka & Oka 1996).

    Args:
      column: ``(a, h)`` width and height of the column at the back wall (m); default
        ``(a, 2a)`` with ``a = 0.146 m``.
      tank: ``(width, height)`` of the open tank (m); default ``(4a, 3a)``.
      resolution: particles across the column width ``a`` (``l0 = a/resolution``).
      viscosity: kinematic viscosity (m^2/s).
      g: gravity (m/s^2).
      t_end: default end time: ``T = t sqrt(2g/a) = 6`` (through the impact on the far wall;
        runs to ``T = 10`` are not yet stable, see the README's limits).
    """
    a, h = (float(v) for v in column)
    width, height = (float(v) for v in tank)
    for nm, v in (
        ("column width", a),
        ("column height", h),
        ("tank width", width),
        ("tank height", height),
        ("g", g),
    ):
        _check_positive(nm, v)
    if not (isinstance(resolution, (int, np.integer)) and resolution > 0):
        raise ValueError(f"resolution must be an integer > 0, got {resolution!r}")
    if a > width or h > height:
        raise ValueError(
            f"the column {a} x {h} m does not fit in the tank {width} x {height} m; "
            "make the tank larger or the column smaller"
        )
    l0 = a / resolution
    nx, ny = int(round(a / l0)), int(round(h / l0))
    u_ref = np.sqrt(2 * g * h)
    config = _liquid_config(l0, dt_max=0.2 * l0 / u_ref, viscosity_on=viscosity > 0)
    check_memory(
        _tank_count(width, height, l0) + nx * ny, config, what=f"dam_break(resolution={resolution})"
    )
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    fluid = np.stack([(ii.ravel() + 0.5) * l0, (jj.ravel() + 0.5) * l0], -1)
    params = Params(gravity=(0.0, -g), viscosity=viscosity).astype(np.float64)
    t_end = 6.0 / np.sqrt(2 * g / a) if t_end is None else float(t_end)
    _check_positive("t_end", t_end)
    ref = DamBreakReference(a=a, column_height=h, tank_width=width, g=g)
    opts = dict(
        column=[a, h], tank=[width, height], resolution=int(resolution), viscosity=viscosity, g=g
    )
    return _tank_scene("dam_break", fluid, width, height, l0, config, params, t_end, ref, opts)


def hydrostatic(
    width: float = 0.2,
    depth: float = 0.2,
    resolution: int = 20,
    viscosity: float = 1e-6,
    g: float = 9.81,
    t_end: float = 1.0,
) -> Scene:
    """Water at rest in a tank: the bottom pressure must settle at ``rho g H``.

    Args:
      width, depth: tank width and water depth ``H`` (m); the tank is ``1.5 H`` high.
      resolution: particles across the depth (``l0 = depth/resolution``).
    """
    for nm, v in (("width", width), ("depth", depth), ("g", g), ("t_end", t_end)):
        _check_positive(nm, v)
    if not (isinstance(resolution, (int, np.integer)) and resolution > 0):
        raise ValueError(f"resolution must be an integer > 0, got {resolution!r}")
    l0 = depth / resolution
    nx, ny = int(round(width / l0)), int(round(depth / l0))
    u_ref = np.sqrt(g * depth)
    config = _liquid_config(l0, dt_max=0.2 * l0 / u_ref, viscosity_on=viscosity > 0)
    check_memory(
        _tank_count(width, 1.5 * depth, l0) + nx * ny,
        config,
        what=f"hydrostatic(resolution={resolution})",
    )
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    fluid = np.stack([(ii.ravel() + 0.5) * l0, (jj.ravel() + 0.5) * l0], -1)
    params = Params(gravity=(0.0, -g), viscosity=viscosity).astype(np.float64)
    ref = HydrostaticReference(width=width, depth=depth, g=g, rho=float(params.rest_density))
    opts = dict(width=width, depth=depth, resolution=int(resolution), viscosity=viscosity, g=g)
    return _tank_scene(
        "hydrostatic", fluid, width, 1.5 * depth, l0, config, params, t_end, ref, opts
    )
