"""The :class:`Scene`: initial particles, static config, default params and reference data."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..config import Config
from ..neighbors import Domain
from ..state import DUMMY, FLUID, WALL, Params, State, params_for

__all__ = [
    "Scene",
    "make_state",
    "tank_lattice",
    "tank_lattice_3d",
    "strip_lattice",
    "duct_lattice",
    "check_flag",
]


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A ready-to-run problem. Every position (``state``, and what a run returns) is in the
    scene's own coordinates; ``domain`` spans ``[domain.lower, domain.upper)`` in them.

    Attributes:
      name: scene name (as listed by :func:`mpsas_jax.scenes.available`).
      config: static :class:`~mpsas_jax.config.Config` (effects, radii, tolerances).
      domain: the box and its periodic axes.
      params: default traced :class:`~mpsas_jax.state.Params`: exactly the parameters the
        effects of ``config`` declare (missing ones take the effects' defaults; a name no
        effect uses is a ``ValueError``). ``scene.replace(config=...)`` with other effects
        keeps the values of the parameters still used.
      state: initial :class:`~mpsas_jax.state.State`.
      t_end: conventional end time (used when ``simulate`` is given none, and by the CLI).
      reference: scene-specific reference data (a ``RiemannProblem``, a dam-break or
        hydrostatic description) used by validation, plots and ``summary.json``.
      options: the builder's arguments, for records.
    """

    name: str
    config: Config
    domain: Domain
    params: Params
    state: State
    t_end: float
    reference: Any = None
    options: dict = dataclasses.field(default_factory=dict)

    def replace(self, **changes) -> Scene:
        """A copy with fields replaced; names of ``Params`` fields update ``params`` instead."""
        fields = {f.name for f in dataclasses.fields(self)}
        pnames = set(self.params.names())
        pchanges = {k: changes.pop(k) for k in list(changes) if k in pnames and k not in fields}
        unknown = set(changes) - fields
        if unknown:
            raise ValueError(
                f"unknown Scene field(s) {sorted(unknown)}; valid names are {sorted(fields)} "
                f"and the parameter names {self.params.names()}"
            )
        if "config" in changes and "params" not in changes:
            # other effects, other parameters: keep the values of those still used
            used = params_for(changes["config"].effects).names()
            kept = {k: v for k, v in self.params.items() if k in used}
            changes["params"] = Params(**kept)
        new = dataclasses.replace(self, **changes)
        if pchanges:
            new = dataclasses.replace(new, params=new.params.replace(**pchanges))
        return new

    def __post_init__(self):
        # the params of exactly the scene's effects: their defaults, the given values, and an
        # error for a name no effect uses
        params = params_for(self.config.effects, self.params, f"scene {self.name!r}")
        object.__setattr__(self, "params", params)

    @property
    def num_particles(self) -> int:
        return int(self.state.position.shape[0])

    @property
    def num_fluid(self) -> int:
        return int(np.sum(np.asarray(self.state.kind) == FLUID))

    def physical_position(self, position):
        """Removed: every position a user sees is in the scene's own coordinates."""
        raise AttributeError(
            "Scene.physical_position is gone: State, Frame, final.npz and checkpoints hold "
            "positions in the scene's own coordinates, so use them as they are (the neighbour "
            "search's shifted box is internal; Scene.domain.lower is its corner)"
        )


def make_state(position, velocity, density, pressure, energy, mass, kind, alpha=1.0) -> State:
    """Assemble a host ``State`` of float64 NumPy arrays (``simulate`` casts it to the run's
    dtype, so a scene is built once and runs in float32 or float64).

    ``alpha`` is the initial artificial-viscosity coefficient of the switch (scalar or ``(N,)``;
    1 = full dissipation until the switch has seen the flow)."""
    f = np.float64
    n = np.asarray(position).shape[0]
    return State(
        position=np.asarray(position, f),
        velocity=np.asarray(velocity, f),
        density=np.asarray(density, f),
        pressure=np.asarray(pressure, f),
        energy=np.asarray(energy, f),
        mass=np.asarray(mass, f),
        alpha=np.broadcast_to(np.asarray(alpha, f), (n,)).copy(),
        kind=np.asarray(kind, np.int32),
        time=np.asarray(0.0, f),
    )


def strip_lattice(columns, rows: int, dx: float, hexagonal: bool = True):
    """Lattice points of a 2D strip: column indices ``columns`` along x, ``rows`` rows.

    Hexagonal (default): rows ``dy = dx sqrt(3)/2`` apart, even rows at ``x = (i + 1/4) dx`` and
    odd rows at ``(i + 3/4) dx`` (``rows`` must be even for a strip periodic across); square:
    ``dy = dx``, ``x = (i + 1/2) dx``. Returns ``(points (M, 2), column index (M,), dy)``; the
    square lattice of the same particle volume has spacing ``sqrt(dx dy)``.
    """
    ii, jj = (a.ravel() for a in np.meshgrid(np.asarray(columns), np.arange(rows), indexing="ij"))
    dy = dx * np.sqrt(3.0) / 2.0 if hexagonal else dx
    shift = 0.25 + 0.5 * (jj % 2) if hexagonal else 0.5
    return np.stack([(ii + shift) * dx, (jj + 0.5) * dy], -1), ii, dy


def tank_lattice(
    tank: tuple[float, float],
    fluid: tuple[float, float],
    dx: float,
    wall_thickness: float,
    dummy_thickness: float,
    hexagonal: bool = True,
):
    """Fluid, wall and dummy particles of an open-top 2D tank on one lattice.

    The tank's inside is ``[0, tank[0]] x [0, tank[1]]``; the fluid fills the block
    ``[0, fluid[0]] x [0, fluid[1]]`` in its bottom-left corner. The lattice is hexagonal
    (default: rows ``dy = dx sqrt(3)/2`` apart, even rows at ``x = (i + 1/4) dx`` and odd rows at
    ``(i + 3/4) dx``, as :func:`strip_lattice`) or square (``dy = dx``, ``x = (i + 1/2) dx``),
    and runs on through the walls, so that the fluid next to a wall sees the lattice it would
    see inside. A lattice point outside the tank at distance ``d`` (the largest of its
    distances beyond the side walls and below the floor) is ``WALL`` for
    ``d <= wall_thickness`` and ``DUMMY`` for ``d <= wall_thickness + dummy_thickness``
    (both in units of ``l0``). All sizes are in the lattice's own rows and columns: pass
    ``fluid`` and ``tank`` as multiples of ``dx`` across and of ``dy`` up (see
    :func:`lattice_rows`).

    Returns ``(points (M, 2), kind (M,), l0)`` with ``l0 = sqrt(dx dy)``, the square lattice of
    the same particle area (``dx`` itself on the square lattice). On the square lattice with
    integer thicknesses the walls are whole layers: the first sits ``l0/2`` outside the wall
    line, continuing the fluid lattice.
    """
    dy = dx * np.sqrt(3.0) / 2.0 if hexagonal else dx
    l0 = float(np.sqrt(dx * dy))
    outer = (wall_thickness + dummy_thickness) * l0
    nx, ny = int(round(tank[0] / dx)), int(round(tank[1] / dy))
    mx, my = int(np.ceil(outer / dx)) + 1, int(np.ceil(outer / dy)) + 1
    ii, jj = (a.ravel() for a in np.meshgrid(np.arange(-mx, nx + mx), np.arange(-my, ny)))
    shift = 0.25 + 0.5 * (jj % 2) if hexagonal else 0.5
    x, y = (ii + shift) * dx, (jj + 0.5) * dy
    d = np.maximum.reduce([-x, x - nx * dx, -y])
    is_fluid = (x > 0) & (x < fluid[0]) & (y > 0) & (y < fluid[1])
    is_wall = (d > 0) & (d <= wall_thickness * l0 * (1 + 1e-9))
    is_dummy = (d > 0) & ~is_wall & (d <= outer * (1 + 1e-9))
    keep = is_fluid | is_wall | is_dummy
    kind = np.where(is_fluid, FLUID, np.where(is_wall, WALL, DUMMY))[keep].astype(np.int32)
    return np.stack([x, y], -1)[keep], kind, l0


def fcc_block(counts, offset=(0, 0, 0)):
    """Index triples ``(M, 3)`` of the face-centred cubic lattice in the block of planes
    ``offset[a] <= i_a < offset[a] + counts[a]``: the points ``i + j + k`` even of the cubic
    grid (its planes ``h`` apart give ``2 h^3`` of volume per point; ``l0 = 2^(1/3) h``)."""
    axes = [np.arange(o, o + c) for o, c in zip(offset, counts, strict=True)]
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return idx[idx.sum(-1) % 2 == 0]


def tank_lattice_3d(
    tank: tuple[float, float, float],
    fluid: tuple[float, float, float],
    h: float,
    wall_thickness: float,
    dummy_thickness: float,
    periodic_span: bool = False,
):
    """Fluid, wall and dummy particles of an open-top 3D tank on the face-centred cubic lattice.

    As :func:`tank_lattice` in 3D: the tank's inside is ``[0, W] x [0, H] x [0, D]`` for
    ``tank = (W, H, D)`` (``y`` up), the fluid fills ``[0, a] x [0, b] x [0, c]`` for
    ``fluid = (a, b, c)``, and the lattice, planes ``h`` apart with points at
    ``((i + 1/2) h, (j + 1/2) h, (k + 1/2) h)`` for ``i + j + k`` even, runs on through the
    walls. A point outside the tank at distance ``d`` (beyond the side walls, below the floor,
    and beyond the front and back walls unless ``periodic_span``) is ``WALL`` for
    ``d <= wall_thickness`` and ``DUMMY`` for ``d <= wall_thickness + dummy_thickness`` (in
    ``l0``). With ``periodic_span`` the span ``D`` is periodic: it must hold an even number of
    planes so that the lattice joins itself. Sizes are whole planes (:func:`lattice_rows`).

    Returns ``(points (M, 3), kind (M,), l0)`` with ``l0 = 2^(1/3) h``.
    """
    l0 = float(2.0 ** (1.0 / 3.0) * h)
    outer = (wall_thickness + dummy_thickness) * l0
    n = [int(round(t / h)) for t in tank]
    if periodic_span and n[2] % 2:
        raise ValueError(
            f"a periodic span needs an even number of lattice planes, got {n[2]} (span "
            f"{tank[2]} with planes {h} apart); change the span or the resolution"
        )
    mo = int(np.ceil(outer / h)) + 1
    lo = (-mo, -mo, 0 if periodic_span else -mo)
    counts = (n[0] + 2 * mo, n[1] + mo, n[2] + (0 if periodic_span else 2 * mo))
    pts = (fcc_block(counts, lo) + 0.5) * h
    x, y, z = pts.T
    outside = [-x, x - n[0] * h, -y]
    if not periodic_span:
        outside += [-z, z - n[2] * h]
    d = np.maximum.reduce(outside)
    is_fluid = (x > 0) & (x < fluid[0]) & (y > 0) & (y < fluid[1]) & (z > 0) & (z < fluid[2])
    is_wall = (d > 0) & (d <= wall_thickness * l0 * (1 + 1e-9))
    is_dummy = (d > 0) & ~is_wall & (d <= outer * (1 + 1e-9))
    keep = is_fluid | is_wall | is_dummy
    kind = np.where(is_fluid, FLUID, np.where(is_wall, WALL, DUMMY))[keep].astype(np.int32)
    return pts[keep], kind, l0


def duct_lattice(columns, rows: int):
    """Index triples ``(M, 3)`` and plane index along x ``(M,)`` of a square duct on the
    face-centred cubic lattice: planes ``columns`` along the tube and ``rows`` planes across in
    each of ``y`` and ``z`` (even, for a duct periodic across). Points sit at
    ``(i + 1/2) h`` (times the spacing, applied by the caller)."""
    columns = np.asarray(columns)
    idx = fcc_block((len(columns), rows, rows), (int(columns[0]), 0, 0))
    return idx, idx[:, 0]


def lattice_rows(length: float, spacing: float) -> tuple[int, float]:
    """``(count, count * spacing)``: the whole number of lattice rows (or columns) of
    ``spacing`` nearest to ``length``, at least one, and the length they fill."""
    count = max(int(round(length / spacing)), 1)
    return count, float(count * spacing)


def check_flag(name: str, value) -> bool:
    """``value`` if it is a bool (``numpy.bool_`` too), else ``ValueError`` naming the field."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(
        f"{name} must be True or False, got {value!r} (on the command line: --set {name}=false)"
    )
