"""Shock tubes: a 2D strip (or a 3D square duct) of ideal gas, periodic across, closed at both
ends."""

from __future__ import annotations

import dataclasses
import types

import numpy as np

from .. import effects as fx
from ..config import Config
from ..kernel import MPSWeight, WendlandWeight
from ..neighbors import Domain
from ..resources import check_memory
from ..riemann import RiemannProblem
from ..state import FLUID, WALL, Params
from .base import Scene, check_flag, duct_lattice, make_state, strip_lattice

__all__ = ["shock_tube", "shock_tube_for", "GAS_KERNELS", "GAS_SWITCHES", "gas_material", "MPS_GAS"]

#: the gas kernels a scene may use (``kernel=``): the weight and its radius in ``l0``
GAS_KERNELS = {"mps": (MPSWeight(), 3.5), "wendland": (WendlandWeight(), 3.0)}

#: the artificial-viscosity switches a tube may use (``switch=``)
GAS_SWITCHES = types.MappingProxyType(
    {"cullen_dehnen": fx.CullenDehnen(), "morris_monaghan": fx.MorrisMonaghan()}
)


#: the MPS scheme of the tube's gas, ``shock_tube(**MPS_GAS)``: the MPS weight at 3.5 l0 from a
#: sharp start with Price's conductivity, the continuity density everywhere, Morris &
#: Monaghan's switch and no particle shift (Sod's L1(rho) 0.0112 / 0.0102 / 0.0083 at 100 /
#: 200 / 400, against the default's 0.0074 / 0.0040 / 0.0024)
MPS_GAS = types.MappingProxyType(
    dict(
        kernel="mps",
        smoothing=0.0,
        count_above=0.0,
        conductivity=True,
        switch="morris_monaghan",
        shifting=False,
    )
)


def gas_material(kernel: str = "mps", count_above: float = 0.0) -> fx.IdealGas:
    """``IdealGas`` with the kernel named ``kernel`` (:data:`GAS_KERNELS`): ``"mps"`` is
    ``re/r - 1`` at 3.5 l0 (the blasts' default), ``"wendland"`` the Wendland weight at 3.0 l0
    (the shock tube's); and
    the density counted through shocks whose pressure ratio exceeds ``count_above``
    (:meth:`~mpsas_jax.effects.IdealGas.counted_density`; 0: never)."""
    if kernel not in GAS_KERNELS:
        raise ValueError(
            f"kernel must be one of {sorted(GAS_KERNELS)}, got {kernel!r} (on the command "
            "line: --set kernel=wendland)"
        )
    weight, radius = GAS_KERNELS[kernel]
    return fx.IdealGas(kernel=weight, radius=radius, count_above=float(count_above))


def shock_tube(
    left=(1.0, 0.0, 1.0),
    right=(0.125, 0.0, 0.1),
    gamma: float = 1.4,
    x0: float = 0.5,
    x_range=(0.0, 1.0),
    resolution: int = 100,
    rows: int = 12,
    hexagonal: bool = True,
    wall_layers: int = 4,
    t_end: float | None = None,
    heat_conduction: bool = False,
    kernel: str = "wendland",
    smoothing: float = 1.0,
    name: str = "shock_tube",
    dim: int = 2,
    count_above: float | None = None,
    conductivity: bool = False,
    switch: str = "cullen_dehnen",
    shifting: bool = True,
) -> Scene:
    """A Riemann problem as a 2D particle strip or a 3D duct (defaults: Sod 1978).

    Particles sit on a hexagonal lattice (rows ``dy = dx sqrt(3)/2`` apart, odd rows shifted
    ``dx/2``), ``dx = (x_max - x_min)/resolution``, equal on both sides, mass ``m = rho dx dy``
    and kernel unit ``l0 = sqrt(dx dy)`` (``docs/method.md``). The strip is ``rows`` particles
    high and periodic across.
    Each end is a block of ``wall_layers`` layers of gas particles holding that side's
    initial density and moving at its velocity: a closed wall when the side is at rest, a
    piston that sends no wave otherwise (Einfeldt 123 and Toro 5 are then the infinite-tube
    problem until a wave reaches an end).

    The default scheme is the Wendland weight at 3.0 l0, a start smoothed over one spacing, the
    density counted through shocks of pressure ratio above 20, Cullen & Dehnen's switch,
    particle shifting and no artificial conductivity; every shock tube of
    ``data/riemann_problems.csv`` converges (``docs/validation.md``). The MPS scheme is
    ``shock_tube(**MPS_GAS)``.

    Args:
      left, right: ``(rho, u, p)`` either side of the diaphragm.
      gamma: ratio of specific heats (> 1).
      x0: diaphragm position, inside ``x_range``.
      x_range: ``(x_min, x_max)`` of the tube.
      resolution: particles along the tube (> 0).
      rows: particles across the strip (even for the hexagonal lattice; the strip must be at
        least twice the interaction radius high, since it is periodic across).
      hexagonal: hexagonal (default) or square lattice (on which the pairwise pressure force
        shears the gas away and carries sound 4% fast, ``tests/test_acoustics.py``).
      t_end: end time (default 0.2, the Sod convention).
      heat_conduction: add the ``HeatConduction`` effect.
      kernel: the gas's kernel, ``"wendland"`` (default: the Wendland weight at 3.0 l0) or
        ``"mps"`` (``re/r - 1`` at 3.5 l0; :func:`gas_material`).
      smoothing: width ``s`` of the initial jump in spacings ``dx`` (default 1; 0: sharp).
        With ``s > 0`` each particle takes ``q_L + (q_R - q_L)(1 + tanh((x - x0)/(s dx)))/2``
        of ``rho`` and ``P``, and of ``u`` where the jump converges (``u_L > u_R``); a
        diverging velocity jump (two rarefactions, continuous for ``t > 0``) stays sharp.
      dim: 2 (default) or 3: a square duct periodic across ``y`` and ``z`` on the face-centred
        cubic lattice, its nearest neighbours about ``dx`` apart: ``round(sqrt(2) resolution)``
        planes ``h`` along the tube, ``rows`` planes across each way (even), ``l0 = 2^(1/3) h``
        and end blocks ``ceil(sqrt(2) wall_layers)`` planes thick.
      count_above: where the pressures within the kernel span more than this factor and the
        gas is compressing, the density follows the kernel count instead of the continuity
        equation (:meth:`~mpsas_jax.effects.IdealGas.counted_density`; 0: never). Default:
        20 with the Wendland weight, whose blast waves' errors then fall with resolution
        (``counted_density.json``), and 0 with the MPS weight, which it hurts.
      conductivity: add Price's ``ArtificialConductivity`` (default False; it costs the
        blast waves most of the count's gain, ``docs/limitations.md``).
      switch: the artificial viscosity's switch (:data:`GAS_SWITCHES`): ``"cullen_dehnen"``
        (default; :class:`~mpsas_jax.effects.CullenDehnen`) or ``"morris_monaghan"``.
      shifting: add :class:`~mpsas_jax.effects.ParticleShifting` (default True), so that a
        contact rests at uniform pressure (Sod's contact 4.2% off ``p*`` at 100 particles,
        14.5% without).
    """
    prob = RiemannProblem(
        left=tuple(left), right=tuple(right), gamma=float(gamma), x0=float(x0),
        x_range=tuple(x_range), t_end=float(0.2 if t_end is None else t_end), name=name,
    )  # fmt: skip
    hexagonal = _check_tube(prob, resolution, rows, hexagonal, smoothing, dim)
    geo = _TubeGeometry.of(prob, resolution, rows, hexagonal, wall_layers, dim)
    effects = _tube_effects(kernel, count_above, conductivity, heat_conduction, switch, shifting)
    config = Config(dim=dim, l0=geo.l0, effects=effects, cfl=0.25, dt_max=1.0)
    check_memory(geo.count, config, what=f"shock_tube(resolution={resolution}, dim={dim})")
    # the lattice only after the memory check: a too-fine request must fail before allocating
    state, domain = _tube_particles(prob, geo, hexagonal, float(smoothing))
    params = Params(gamma=float(gamma)).astype(np.float64)
    return Scene(
        name="shock_tube",
        config=config,
        domain=domain,
        params=params,
        state=state,
        t_end=prob.t_end,
        reference=prob,
        options=_tube_options(prob, resolution, rows, hexagonal, kernel, smoothing, dim)
        | dict(count_above=effects[0].count_above, conductivity=bool(conductivity))
        | dict(switch=switch, shifting=bool(shifting)),
    )


def _tube_effects(kernel, count_above, conductivity, heat_conduction, switch, shifting) -> tuple:
    """The tube's terms: the gas, artificial viscosity with the named switch, the conductivity
    if asked, the end walls, Fourier conduction and particle shifting if asked.
    ``count_above=None``: 20 with the Wendland weight, 0 with the MPS weight."""
    if count_above is None:
        count_above = 20.0 if kernel == "wendland" else 0.0
    if not (isinstance(switch, str) and switch in GAS_SWITCHES):
        raise ValueError(
            f"switch must be one of {sorted(GAS_SWITCHES)}, got {switch!r} (on the command "
            "line: --set switch=morris_monaghan)"
        )
    av = fx.ArtificialViscosity(switch=GAS_SWITCHES[switch])
    effects = [gas_material(kernel, count_above), av]
    if check_flag("conductivity", conductivity):
        effects.append(fx.ArtificialConductivity())
    effects.append(fx.Walls())
    if check_flag("heat_conduction", heat_conduction):
        effects.append(fx.HeatConduction())
    if check_flag("shifting", shifting):
        effects.append(fx.ParticleShifting())
    return tuple(effects)


@dataclasses.dataclass(frozen=True)
class _TubeGeometry:
    """The tube's lattice: ``spacing`` of the columns (2D) or planes (3D) along it, ``rows``
    across, ``columns`` of gas (inflow included, ``ext_l`` and ``ext_r`` of them upstream of
    each end), ``layers`` per end block, the nearest-neighbour distance ``dx`` (the unit of
    ``smoothing``), ``l0`` and the particle ``volume``."""

    dim: int
    spacing: float
    dx: float
    rows: int
    columns: int
    layers: int
    ext_l: int
    ext_r: int
    l0: float
    volume: float

    @classmethod
    def of(cls, prob, resolution, rows, hexagonal, wall_layers, dim):
        length = prob.x_range[1] - prob.x_range[0]
        if dim == 3:
            planes = max(int(round(np.sqrt(2.0) * resolution)), 2)
            spacing, layers = length / planes, int(np.ceil(np.sqrt(2.0) * wall_layers))
            dx, volume, along = np.sqrt(2.0) * spacing, 2.0 * spacing**3, planes
        else:
            spacing = dx = length / resolution
            dy = dx * np.sqrt(3.0) / 2.0 if hexagonal else dx  # row spacing (strip_lattice)
            layers, volume, along = wall_layers, dx * dy, resolution
        # Inflow: gas moving into the tube must already be there (upstream of x_min / x_max),
        # so that at t_end the particles still cover [x_min, x_max] (the infinite tube).
        ext_l = int(np.ceil(max(prob.left[1], 0.0) * prob.t_end / spacing))
        ext_r = int(np.ceil(max(-prob.right[1], 0.0) * prob.t_end / spacing))
        return cls(
            dim=dim, spacing=float(spacing), dx=float(dx), rows=int(rows),
            columns=along + ext_l + ext_r, layers=int(layers), ext_l=ext_l, ext_r=ext_r,
            l0=float(volume ** (1.0 / dim)), volume=float(volume),
        )  # fmt: skip

    @property
    def count(self) -> int:
        """Particles of the tube, end blocks included."""
        across = self.rows if self.dim == 2 else self.rows**2 // 2
        return (self.columns + 2 * self.layers) * across


def _tube_options(prob, resolution, rows, hexagonal, kernel, smoothing, dim) -> dict:
    """The scene's builder options (JSON-friendly), as :func:`shock_tube` takes them."""
    return dict(
        left=list(map(float, prob.left)),
        right=list(map(float, prob.right)),
        gamma=float(prob.gamma),
        x0=float(prob.x0),
        x_range=list(map(float, prob.x_range)),
        resolution=int(resolution),
        rows=int(rows),
        hexagonal=bool(hexagonal),
        kernel=str(kernel),
        smoothing=float(smoothing),
        dim=int(dim),
    )


def _check_tube(prob, resolution, rows, hexagonal, smoothing, dim=2) -> bool:
    """Validate the tube's sizes and smoothing; returns ``hexagonal`` as a bool."""
    if dim not in (2, 3) or isinstance(dim, bool):
        raise ValueError(f"dim must be 2 or 3, got {dim!r} (on the command line: --set dim=3)")
    number = isinstance(smoothing, (int, float, np.number)) and not isinstance(smoothing, bool)
    if not (number and np.isfinite(smoothing) and smoothing >= 0):
        raise ValueError(
            f"smoothing must be a width >= 0 in spacings (0: a sharp jump), got {smoothing!r}"
        )
    if not (isinstance(resolution, (int, np.integer)) and resolution > 0):
        raise ValueError(f"resolution must be an integer > 0, got {resolution!r}")
    if not (isinstance(rows, (int, np.integer)) and rows >= 1):
        raise ValueError(f"rows must be an integer >= 1, got {rows!r}")
    if prob.t_end <= 0:
        raise ValueError(f"t_end must be > 0, got {prob.t_end}")
    hexagonal = check_flag("hexagonal", hexagonal)
    if dim == 3 and not hexagonal:
        raise ValueError(
            "the 3D duct starts on the face-centred cubic lattice only; leave hexagonal=True"
        )
    if hexagonal and rows % 2:
        raise ValueError(
            f"rows must be even for a hexagonal lattice (periodic across), got {rows}; "
            "pass an even number or hexagonal=False"
        )
    return hexagonal


def _tube_particles(prob, geo, hexagonal, smoothing):
    """The strip's (duct's) particles (gas, inflow and the end blocks) and the box that holds
    them until ``t_end``: ``(state, domain)``. ``smoothing`` is the initial jump's width in
    ``geo.dx`` (0: sharp)."""
    x_min, h = prob.x_range[0], geo.spacing
    i = np.arange(geo.columns + 2 * geo.layers) - geo.layers - geo.ext_l
    if geo.dim == 3:
        idx, ii = duct_lattice(i, geo.rows)
        pos = (idx + 0.5) * h
        width, dy = geo.rows * h, None
    else:
        pos, ii, dy = strip_lattice(i, geo.rows, h, hexagonal)
        width = geo.rows * dy
    pos[:, 0] += x_min
    sharp = (pos[:, 0] >= prob.x0).astype(float)
    if smoothing > 0:
        right = 0.5 * (1.0 + np.tanh((pos[:, 0] - prob.x0) / (smoothing * geo.dx)))
    else:
        right = sharp
    # a diverging velocity jump (two rarefactions, continuous for t > 0) stays sharp
    blend = (right, right if prob.left[1] > prob.right[1] else sharp, right)
    rho, u, p = (  # the right state exactly where f = 1 (a + (b - a) rounds)
        np.where(f >= 1.0, b, a + (b - a) * f)
        for a, b, f in zip(prob.left, prob.right, blend, strict=True)
    )
    gas_end = geo.columns - geo.ext_l
    kind = np.where((ii < -geo.ext_l) | (ii >= gas_end), WALL, FLUID).astype(np.int32)
    vel = np.zeros((len(pos), geo.dim))
    vel[:, 0] = u
    energy = p / ((prob.gamma - 1) * rho)
    mass = rho * geo.volume if geo.dim == 3 else rho * h * dy  # rho dx dy

    # The end blocks move with their side's velocity (a piston moving with the far-field gas
    # sends no wave), so the box must hold where they will be at t_end.
    travel_l = max(-prob.left[1] * prob.t_end, 0.0)
    travel_r = max(prob.right[1] * prob.t_end, 0.0)
    margin = 2.0 * h
    lower = (x_min - (geo.layers + geo.ext_l) * h - margin - travel_l,) + (0.0,) * (geo.dim - 1)
    length = (geo.columns + 2 * geo.layers) * h + 2 * margin + travel_l + travel_r
    box = (length,) + (width,) * (geo.dim - 1)
    domain = Domain(box=box, periodic=(False,) + (True,) * (geo.dim - 1), lower=lower)
    return make_state(pos, vel, rho, p, energy, mass, kind), domain


def shock_tube_for(problem, resolution: int = 100, **options) -> Scene:
    """The shock-tube scene of a :class:`~mpsas_jax.riemann.RiemannProblem`, or of the name of
    one in ``data/riemann_problems.csv`` (see :func:`mpsas_jax.riemann.standard_problems`).

    ``options`` go to :func:`shock_tube` (``rows``, ``wall_layers``, ``heat_conduction``...).
    """
    if isinstance(problem, str):
        from ..riemann import standard_problems

        probs = standard_problems()
        if problem not in probs:
            raise ValueError(
                f"unknown Riemann problem {problem!r}; valid names are {sorted(probs)}"
            )
        problem = probs[problem][0]
        options.setdefault("name", problem.name)
    return shock_tube(
        left=problem.left,
        right=problem.right,
        gamma=problem.gamma,
        x0=problem.x0,
        x_range=problem.x_range,
        t_end=problem.t_end,
        resolution=resolution,
        **options,
    )
