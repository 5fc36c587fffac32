"""The resting tank: water at rest under gravity, from the incompressible limit to a finite
sound speed."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..resources import check_memory
from ..state import FLUID, State
from .base import Scene, check_flag, lattice_rows
from .liquid import (
    DAMPING,
    FCC_L0_PER_PLANE,
    _check_dim,
    _check_positive,
    _check_resolution,
    _check_surface,
    _liquid_config,
    _liquid_params,
    _spacing,
    _span_planes,
    _tank_count,
    _tank_scene,
)

__all__ = ["hydrostatic", "HydrostaticReference", "preload"]


@dataclasses.dataclass(frozen=True)
class HydrostaticReference:
    """Water of depth ``depth`` at rest in a tank of width ``width``."""

    width: float
    depth: float
    g: float
    rho: float


def preload(state: State, reference: HydrostaticReference, sound_speed: float) -> State:
    """The resting tank's state in hydrostatic equilibrium at sound speed ``c``.

    A particle that sits at height ``Y`` on the unloaded lattice carries the weight of the water
    above it, ``p = P/rho0 = g (H - Y)`` (``H`` the depth; the mass above does not change as
    the column compresses). The liquid's equation of state ``rho/rho0 = 1 + p/c^2`` (the one
    its density-error relaxation holds, ``Liquid.state_relaxation``) then compresses each row
    toward the floor (``y = 0``): ``dy/dY = 1/(1 + g (H - Y)/c^2)``, so that
    ``y = (c^2/g) ln((1 + g H/c^2)/(1 + g (H - Y)/c^2))``. The number density of a lattice
    compressed along one axis rises as under a uniform compression of the same density on the
    hexagonal and face-centred cubic lattices, whose second moments are isotropic
    (:func:`~mpsas_jax.kernel.compression_response`).

    Fluid particles move to ``y`` and take ``P = rho0 g (H - Y)``; walls and dummies keep their
    places and take ``rho0 g (H - y)`` below the surface, 0 above. At ``c = 30`` m/s the
    default tank's column is 0.2% shorter.
    """
    g, depth, rho0 = reference.g, reference.depth, reference.rho
    pos = np.array(state.position, dtype=np.float64)
    fluid = np.asarray(state.kind) == FLUID
    y = pos[:, 1]
    s = g / float(sound_speed) ** 2
    head = g * np.maximum(depth - y, 0.0)  # the fluid lies below the surface, y < H
    pos[fluid, 1] = np.log((1.0 + s * depth) / (1.0 + s * (depth - y[fluid]))) / s
    dtype = np.asarray(state.position).dtype
    return state.replace(
        position=pos.astype(dtype), pressure=(rho0 * head).astype(np.asarray(state.pressure).dtype)
    )


def hydrostatic(
    width: float = 0.2,
    depth: float = 0.2,
    resolution: int = 20,
    viscosity: float = 1e-6,
    g: float = 9.81,
    t_end: float = 1.0,
    hexagonal: bool = True,
    surface: str = "extrapolated",
    corrected_projection: bool = False,
    dim: int = 2,
    span: float | None = None,
    periodic_span: bool = False,
    sound_speed: float = 1500.0,
    preloaded: bool = False,
    damping: float = DAMPING,
    conservative_projection: bool | None = None,
) -> Scene:
    """Water at rest in a tank: the bottom pressure must settle at ``rho g H``.

    Args:
      width, depth: tank width and water depth ``H`` (m); the tank is ``1.5 H`` high.
      resolution: particle rows over the depth (``dy = depth/resolution``; the width is rounded
        to whole columns of ``dx``).
      hexagonal: hexagonal lattice (default) or square (see :func:`dam_break`).
      surface, corrected_projection, conservative_projection: the free-surface model and the
        projection's gradient (see :func:`dam_break`). The defaults (the extrapolated surface,
        the conservative projection, ``damping=DAMPING``) keep still water still: below 2e-4
        ``sqrt(g H)`` after the first second, over 20 s at 20 rows and in a wide shallow tank
        and over 10 s at 40 rows (``docs/validation.md``). ``surface="flagged",
        conservative_projection=False, damping=0`` (plain MPS) boils from about 1 s.
      dim, span, periodic_span: a 3D tank (``dim=3``) on the face-centred cubic lattice, with
        ``resolution`` planes over the depth, ``span`` across (default ``width``) and walls on
        every side unless ``periodic_span`` (see :func:`dam_break`).
      sound_speed: the liquid's sound speed ``c`` (m/s, ``params.sound_speed``).
      preloaded: start in the hydrostatic equilibrium of ``sound_speed`` (:func:`preload`:
        hydrostatic pressure, the rows compressed by their load) instead of unloaded at
        ``p = 0`` with gravity switched on at ``t = 0``. At a finite sound speed the unloaded
        column falls by what its weight compresses it and rings: at 30 m/s the quiet tank's
        bottom pressure swings from 0.12 to 1.53 of hydrostatic in the first 0.5 s, and
        within 0.7% of it preloaded (``docs/validation.md``). A preloaded scene run at another
        ``params.sound_speed`` starts out of balance.
      damping: the pair damping's number ``alpha``: :class:`~mpsas_jax.effects.PairDamping`,
        an artificial viscosity ``nu_d = alpha l0^2/dt_max`` that vanishes with ``l0``; 0
        leaves the term out. The default, ``DAMPING`` (0.05), is the measured choice: with
        the corrected projection the quiet tank stays still for 20 s at 20 rows only, with the
        conservative one at 40 rows and in the shallow tank too (``docs/validation.md``).
    """
    for nm, v in (("width", width), ("depth", depth), ("g", g), ("t_end", t_end)):
        _check_positive(nm, v)
    _check_positive("sound_speed", sound_speed)
    _check_resolution(resolution)
    hexagonal = check_flag("hexagonal", hexagonal)
    preloaded = check_flag("preloaded", preloaded)
    surface, corrected_projection, conservative_projection = _check_surface(
        surface, corrected_projection, conservative_projection
    )
    dim, periodic_span = _check_dim(dim, hexagonal, periodic_span)
    dy = depth / resolution
    if dim == 3:
        dx, l0 = dy, dy * FCC_L0_PER_PLANE
    else:
        ratio, l0_dx = _spacing(hexagonal)
        dx = dy / ratio
        l0 = dx * l0_dx
    _, w_tank = lattice_rows(width, dx)
    _, h_tank = lattice_rows(1.5 * depth, dy)
    u_ref = np.sqrt(g * depth)
    config = _liquid_config(
        l0, 0.2 * l0 / u_ref, viscosity > 0, hexagonal, surface, corrected_projection, dim,
        damping, conservative_projection,
    )  # fmt: skip
    z = _span_planes(span, width, dx, config, periodic_span)
    check_memory(
        _tank_count(width, 1.5 * depth, l0, z, periodic_span)
        + int(np.ceil(width * depth * (1.0 if z is None else z) / l0**dim)),
        config,
        what=f"hydrostatic(resolution={resolution}, dim={dim})",
    )
    params = _liquid_params(config, g, viscosity, sound_speed=float(sound_speed), damping=damping)
    ref = HydrostaticReference(width=w_tank, depth=depth, g=g, rho=float(params.rest_density))
    opts = dict(
        width=width, depth=depth, resolution=int(resolution), viscosity=viscosity, g=g,
        hexagonal=bool(hexagonal), surface=surface, corrected_projection=corrected_projection,
        dim=dim, span=z, periodic_span=periodic_span, sound_speed=float(sound_speed),
        preloaded=preloaded, damping=damping, conservative_projection=conservative_projection,
    )  # fmt: skip
    tank, fluid = (w_tank, h_tank), (w_tank, depth)
    if dim == 3:
        tank, fluid = tank + (z,), fluid + (z,)
    scene = _tank_scene(
        "hydrostatic", tank=tank, fluid=fluid, dx=dx, hexagonal=hexagonal, config=config,
        params=params, t_end=t_end, reference=ref, options=opts, periodic_span=periodic_span,
    )  # fmt: skip
    if preloaded:
        scene = scene.replace(state=preload(scene.state, ref, sound_speed))
    return scene
