"""Preconditioners of the pressure equation: Jacobi, and aggregation multigrid.

The pressure system ``A x = b`` (:class:`~mpsas_jax.pressure.PressureSystem`) is a particle
Laplacian with a compressibility diagonal. Jacobi-preconditioned CG needs iterations in
proportion to the number of particles across the domain. :class:`Multigrid` is one symmetric
V-cycle of aggregation multigrid, used as CG's preconditioner (Vanek, Mandel & Brezina 1996
for the aggregation idea; Trask, Maxey & Hu 2015 and Guo et al. 2018 for AMG in particle
pressure solves; Osaki, Morikawa & Asai 2023 for aggregating by background cells):

* the first coarse level aggregates the active particles (Dirichlet and excluded rows left
  out) by the cells of a regular grid of side ``cell l0``: the piecewise-constant
  prolongation ``P`` and the Galerkin operator ``A_1 = P^T A P``, formed from the pair table
  by segment sums into a ``(2 s + 1)^d``-point stencil per cell;
* each further level merges ``2^d`` cells (the Galerkin product on the grid, fixed shapes),
  down to a grid of at most ``coarsest`` cells, solved exactly by a Cholesky factorisation;
* every grid level smooths with damped Jacobi, ``smoothing`` sweeps before and after its
  coarse correction (the same sweeps, so the cycle is symmetric and CG's preconditioner stays
  SPD), and scales the correction by ``overcorrection`` (Braess 1995);
* on the particles the coarse correction is added to one Jacobi step (``additive``, default)
  or smoothed before and after like the grids.

Everything is built inside the step from the step's system, with fixed shapes, so it works
under ``jit``, ``vmap`` and ``grad``; the preconditioner carries no derivative (the solve's
derivative is the implicit one, :func:`~mpsas_jax.pressure.pcg`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

__all__ = ["Jacobi", "Multigrid", "Automatic", "Grid"]


@dataclasses.dataclass(frozen=True)
class Jacobi:
    """Diagonal preconditioner ``z = r / diag(A)``."""

    def build(self, system, position, domain, l0, radius):
        inv = 1.0 / jax.lax.stop_gradient(system.diagonal())
        return lambda r: inv * r


@dataclasses.dataclass(frozen=True)
class Grid:
    """The cell grids of a multigrid hierarchy (static): ``lower`` corner, the first level's
    cell ``spacing`` per axis, the ``shapes`` of every level (the first one's cells aggregate
    particles), the first level's stencil radius ``reach`` (cells) and the ``periodic`` axes."""

    lower: tuple[float, ...]
    spacing: tuple[float, ...]
    shapes: tuple[tuple[int, ...], ...]
    reach: int
    periodic: tuple[bool, ...]

    @classmethod
    def of(cls, domain, l0, radius, cell, coarsest, box=None) -> Grid:
        """Cells of side at most ``cell l0`` over ``box`` (``(lower, upper)``, default the
        domain; a periodic axis always spans its period), halved ``2^d`` at a time until the
        grid has at most ``coarsest`` cells."""
        lo = np.asarray(domain.lower if box is None else box[0], float)
        hi = np.asarray(domain.upper if box is None else box[1], float)
        per = np.asarray(domain.periodic)
        lo = np.where(per, domain.lower, lo)
        hi = np.where(per, domain.upper, hi)
        first = np.maximum(np.ceil((hi - lo) / (cell * l0)), 1).astype(int)
        levels = 1
        while (
            np.prod(np.ceil(first / 2 ** (levels - 1))) > coarsest
            and np.min(first / 2 ** (levels - 1)) >= 4
        ):
            levels += 1
        unit = 2 ** (levels - 1)
        n = (np.ceil(first / unit) * unit).astype(int)
        spacing = np.where(per, (hi - lo) / n, cell * l0)
        reach = int(math.ceil(radius * l0 / float(np.min(spacing)) - 1e-9))
        shapes = tuple(tuple(int(v) for v in n // 2**k) for k in range(levels))
        return cls(
            lower=tuple(float(v) for v in lo),
            spacing=tuple(float(v) for v in spacing),
            shapes=shapes,
            reach=max(reach, 1),
            periodic=tuple(bool(v) for v in per),
        )

    def cells(self, position):
        """``(N, d)`` integer cell of each particle (particles outside the grid go to its
        border cells)."""
        lo = jnp.asarray(self.lower, position.dtype)
        h = jnp.asarray(self.spacing, position.dtype)
        c = jnp.floor((position - lo) / h).astype(jnp.int32)
        return jnp.clip(c, 0, jnp.asarray(self.shapes[0], jnp.int32) - 1)


def _offsets(reach, dim):
    return list(itertools.product(range(-reach, reach + 1), repeat=dim))


def _pad(x, reach, periodic):
    """``x`` padded by ``reach`` cells on every side: wrapped on periodic axes, zeros on the
    others."""
    for axis, per in enumerate(periodic):
        width = [(0, 0)] * x.ndim
        width[axis] = (reach, reach)
        x = jnp.pad(x, width, mode="wrap" if per else "constant")
    return x


@dataclasses.dataclass(frozen=True)
class _Level:
    """One grid level: its stencil ``(*shape, S)`` over ``offsets``."""

    stencil: Any
    offsets: tuple
    periodic: tuple

    def apply(self, x):
        reach = max(max(o) for o in self.offsets)
        pad = _pad(x, reach, self.periodic)
        out = jnp.zeros_like(x)
        for s, o in enumerate(self.offsets):
            window = tuple(slice(reach + d, reach + d + n) for d, n in zip(o, x.shape))
            out = out + self.stencil[..., s] * pad[window]
        return out

    def diagonal(self):
        return self.stencil[..., self.offsets.index((0,) * len(self.offsets[0]))]


def _particle_stencil(system, cells, grid):
    """``A_1 = P^T A P`` ``(*shape, S)`` from the pair table: every active pair's ``-c_ij``
    and every active row's diagonal added at the offset between the two cells."""
    shape, dim, reach = grid.shapes[0], len(grid.shapes[0]), grid.reach
    width = 2 * reach + 1
    flat = jnp.ravel_multi_index(tuple(cells.T), shape, mode="clip")
    act = system.active
    dc = cells[system.j] - cells[:, None, :]
    n_axes = jnp.asarray(shape, jnp.int32)
    per = jnp.asarray(grid.periodic)
    wrapped = jnp.mod(dc + n_axes // 2, n_axes) - n_axes // 2
    dc = jnp.clip(jnp.where(per, wrapped, dc), -reach, reach) + reach
    slot = jnp.zeros(dc.shape[:-1], jnp.int32)
    for a in range(dim):
        slot = slot * width + dc[..., a]
    off = -system.coupling * act[:, None] * act[system.j]
    size = int(np.prod(shape))
    S = width**dim
    idx = flat[:, None] * S + slot
    A = jnp.zeros(size * S, off.dtype).at[idx.ravel()].add(off.ravel())
    centre = (S - 1) // 2
    A = A.at[flat * S + centre].add(system.diagonal() * act)
    return A.reshape(*shape, S)


def _coarsen(level: _Level, reach):
    """The Galerkin product of a grid level with the ``2^d``-cell aggregation."""
    dim = len(level.offsets[0])
    fine = level.stencil
    coarse_reach = (reach + 1) // 2
    offsets = _offsets(coarse_reach, dim)
    shape = tuple(n // 2 for n in fine.shape[:-1])
    out = [jnp.zeros(shape, fine.dtype) for _ in offsets]
    for child in itertools.product((0, 1), repeat=dim):
        index = tuple(slice(a, None, 2) for a in child)
        for s, o in enumerate(level.offsets):
            target = tuple((a + d) // 2 for a, d in zip(child, o))
            k = offsets.index(target)
            out[k] = out[k] + fine[index + (s,)]
    return _Level(jnp.stack(out, -1), tuple(offsets), level.periodic), coarse_reach


def _restrict(x):
    """Sum over each ``2^d`` block of cells."""
    shape = []
    for n in x.shape:
        shape += [n // 2, 2]
    return jnp.sum(x.reshape(shape), axis=tuple(range(1, 2 * x.ndim, 2)))


def _prolong(x):
    for axis in range(x.ndim):
        x = jnp.repeat(x, 2, axis=axis)
    return x


def _jacobi(apply, inv_diag, r, z, sweeps, omega):
    """``sweeps`` damped Jacobi sweeps on ``A z = r`` (``z`` None: from zero)."""
    for _ in range(sweeps):
        z = omega * inv_diag * r if z is None else z + omega * inv_diag * (r - apply(z))
    return z


def _safe_inverse(d):
    ok = d > 0
    return jnp.where(ok, 1.0 / jnp.where(ok, d, 1.0), 0.0)


def _coarsest_solver(level: _Level):
    """Cholesky factors of the coarsest grid's dense matrix (an empty cell is an identity
    row)."""
    shape = level.stencil.shape[:-1]
    size = int(np.prod(shape))
    eye = jnp.eye(size, dtype=level.stencil.dtype)
    dense = jax.vmap(lambda e: level.apply(e.reshape(shape)).ravel())(eye).T
    empty = level.diagonal().ravel() <= 0
    dense = dense + jnp.diag(empty.astype(dense.dtype))
    factors = jsl.cho_factor(dense, lower=True)
    return lambda r: jsl.cho_solve(factors, r.ravel()).reshape(shape)


@dataclasses.dataclass(frozen=True)
class Multigrid:
    """One symmetric V-cycle of aggregation multigrid as CG's preconditioner (module notes).

    Attributes:
      cell: side of the first level's aggregates, in ``l0``. At 3.2 (default) a coupling within
        ``re_laplacian = 3.1 l0`` is at most one cell away, so every level is a
        ``3^d``-point stencil (about ten particles a cell on the 2D lattice).
      smoothing: damped Jacobi sweeps before and after each coarse correction of the grids
        (and, with ``additive=False``, of the particles).
      damping: the Jacobi weight ``omega``.
      coarsest: the coarsest grid has at most this many cells (solved exactly).
      box: ``(lower, upper)`` the grid covers (None: the domain; a scene with an open sky sets
        its tank, and particles beyond it join the border cells).
      additive: on the particles, add the coarse correction to one Jacobi step,
        ``z = omega D^-1 r + P V(P^T r)`` (``V`` the grids' V-cycle), instead of smoothing
        before and after it (``False``: fewer iterations, two more matrix-vector products in
        each).
      overcorrection: the factor on every coarse correction of the V-cycle (and, with
        ``additive=False``, on the particles' one): a piecewise-constant prolongation makes
        the correction too small (Braess 1995). Between 1 and 2.
    """

    cell: float = 3.2
    smoothing: int = 1
    damping: float = 0.7
    coarsest: int = 256
    box: Any = None
    additive: bool = True
    overcorrection: float = 1.7

    def __post_init__(self):
        if not self.cell > 0 or int(self.smoothing) < 1 or not 0 < self.damping <= 1:
            raise ValueError(
                "Multigrid needs cell > 0, smoothing >= 1 and 0 < damping <= 1, got "
                f"cell={self.cell!r}, smoothing={self.smoothing!r}, damping={self.damping!r}"
            )
        if not 1.0 <= self.overcorrection < 2.0:
            raise ValueError(
                f"Multigrid.overcorrection must be in [1, 2), got {self.overcorrection!r}: "
                "at 2 or more the cycle is no longer a positive-definite preconditioner"
            )

    def grid(self, domain, l0, radius) -> Grid:
        return Grid.of(domain, l0, radius, self.cell, self.coarsest, self.box)

    def build(self, system, position, domain, l0, radius):
        """The preconditioner ``r -> z`` of ``system`` for particles at ``position``."""
        grid = self.grid(domain, l0, radius)
        system, position = jax.lax.stop_gradient((system, position))
        cells = grid.cells(position)
        flat = jnp.ravel_multi_index(tuple(cells.T), grid.shapes[0], mode="clip")
        levels = [
            _Level(
                _particle_stencil(system, cells, grid),
                tuple(_offsets(grid.reach, len(grid.shapes[0]))),
                grid.periodic,
            )
        ]
        reach = grid.reach
        for _ in grid.shapes[1:]:
            level, reach = _coarsen(levels[-1], reach)
            levels.append(level)
        inv_grid = [_safe_inverse(lv.diagonal()) for lv in levels]
        direct = _coarsest_solver(levels[-1])
        inv0 = 1.0 / system.diagonal()
        act = system.active
        size0 = int(np.prod(grid.shapes[0]))
        nu, omega = int(self.smoothing), float(self.damping)
        scale = float(self.overcorrection)

        def cycle(k, r):
            if k == len(levels) - 1:
                return direct(r)
            lv = levels[k]
            z = _jacobi(lv.apply, inv_grid[k], r, None, nu, omega)
            z = z + scale * _prolong(cycle(k + 1, _restrict(r - lv.apply(z))))
            return _jacobi(lv.apply, inv_grid[k], r, z, nu, omega)

        def additive(r):
            coarse = jax.ops.segment_sum(r * act, flat, num_segments=size0)
            e = cycle(0, coarse.reshape(grid.shapes[0])).ravel()
            return omega * inv0 * r + e[flat] * act

        if self.additive:
            return additive

        def apply(r):
            z = _jacobi(system.matvec, inv0, r, None, nu, omega)
            res = (r - system.matvec(z)) * act
            coarse = jax.ops.segment_sum(res, flat, num_segments=size0)
            e = cycle(0, coarse.reshape(grid.shapes[0])).ravel()
            z = z + scale * e[flat] * act
            return _jacobi(system.matvec, inv0, r, z, nu, omega)

        return apply


@dataclasses.dataclass(frozen=True)
class Automatic:
    """:class:`Multigrid` for systems of more than ``threshold`` rows in 2D (``threshold_3d``
    in 3D), :class:`Jacobi` below; Jacobi at every size for a material whose system multigrid
    does not pay for (the gas: :meth:`for_material`, which ``Config.pressure_preconditioner``
    applies).

    The 3D threshold is higher: a 3D hierarchy's first level holds a ``(2 s + 1)^3``-point
    stencil per cell, so building it costs more per row, while Jacobi's iterations grow with
    the particles across the domain, ``N^(1/3)`` rather than ``N^(1/2)``. On the 3D dam break
    (``experiments/benchmark.json``, ``three_d``; microseconds per particle-step, multigrid
    against Jacobi) Jacobi is the faster at 20,720 particles on both CPUs measured (12.8
    against 10.0 on the AMD EPYC, 13.1 against 9.3 on the Xeon); at 46,480 multigrid is the
    faster on the AMD EPYC (11.9 against 14.4) and within 4% on the Xeon (11.3 against 10.9),
    and at 95,570 the faster on both (10.8 against 11.7, 10.9 against 13.4).
    """

    threshold: int = 8000
    multigrid: Multigrid = Multigrid()
    threshold_3d: int = 40000

    def chooses_multigrid(self, rows: int, dim: int) -> bool:
        """Whether a system of ``rows`` rows in ``dim`` dimensions gets the multigrid."""
        return rows > (self.threshold_3d if dim >= 3 else self.threshold)

    def for_material(self, material):
        """The preconditioner for a scene of ``material``: :class:`Jacobi` where multigrid
        does not pay at any size (``Material.multigrid_pays`` False: the gas, whose system
        is dominated by its Helmholtz diagonal), else this rule."""
        return self if getattr(material, "multigrid_pays", True) else Jacobi()

    def build(self, system, position, domain, l0, radius):
        rows, dim = system.rhs.shape[0], position.shape[-1]
        chosen = self.multigrid if self.chooses_multigrid(rows, dim) else Jacobi()
        return chosen.build(system, position, domain, l0, radius)
