"""Neighbour search (jax-md cell lists) and the per-step pair table.

The pattern follows jax-md's ``partition.neighbor_list``: :meth:`NeighborSearch.allocate` runs on
the host, outside ``jit`` (it sizes the buffer); :meth:`NeighborSearch.update` is pure and runs
inside the rollout. An update whose buffer is too small sets an overflow bit in the list's error
code; the host driver checks it after each chunk, reallocates with more capacity and redoes the
chunk, so no result is ever computed from an overflowed list.

Gradients never flow through the list: it holds integer indices only, and positions used to
*build* it pass through ``lax.stop_gradient``. The pair geometry (:class:`Pairs`) is recomputed
from the differentiable positions.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .caches import BoundedCache
from .jaxmd import partition as _partition

partition = _partition()

__all__ = ["Domain", "NeighborSearch", "Pairs", "build_pairs", "slot_sum"]


@dataclasses.dataclass(frozen=True)
class Domain:
    """Axis-aligned box ``[lower, lower + box)`` with per-axis periodicity (static, hashable).

    Positions everywhere (``State``, frames, files) are in the scene's own coordinates. jax-md's
    cell list needs positions inside ``[0, box)`` (jax-md issues 168 and 322), so the neighbour
    search alone works in the shifted frame :meth:`to_box`; differences of positions, and so
    every operator, are the same in both frames.

    Attributes:
      box: ``(d,)`` side lengths.
      periodic: ``(d,)`` bools, periodic axes.
      lower: ``(d,)`` lower corner of the box in scene coordinates (default the origin).
    """

    box: tuple[float, ...]
    periodic: tuple[bool, ...]
    lower: tuple[float, ...] = ()

    def __post_init__(self):
        if len(self.box) != len(self.periodic):
            raise ValueError(
                f"Domain.box has {len(self.box)} entries but periodic has {len(self.periodic)}"
            )
        if any(not (b > 0) for b in self.box):
            raise ValueError(f"Domain.box entries must be > 0, got {self.box}")
        lower = tuple(float(v) for v in self.lower) if self.lower else (0.0,) * len(self.box)
        if len(lower) != len(self.box):
            raise ValueError(f"Domain.lower has {len(lower)} entries but box has {len(self.box)}")
        object.__setattr__(self, "box", tuple(float(v) for v in self.box))
        object.__setattr__(self, "periodic", tuple(bool(v) for v in self.periodic))
        object.__setattr__(self, "lower", lower)

    @property
    def dim(self) -> int:
        return len(self.box)

    @property
    def upper(self) -> tuple[float, ...]:
        return tuple(lo + b for lo, b in zip(self.lower, self.box))

    def displacement(self, ra, rb, **unused_kwargs):
        """``ra - rb`` with the minimum-image convention on the periodic axes."""
        dr = ra - rb
        box = jnp.asarray(self.box, dr.dtype)
        per = jnp.asarray(self.periodic)
        wrapped = dr - box * jnp.round(dr / box)
        return jnp.where(per, wrapped, dr)

    def to_box(self, x):
        """Scene positions in the neighbour search's frame, ``x - lower`` (in ``[0, box)``)."""
        return x - jnp.asarray(self.lower, x.dtype)

    def wrap(self, x):
        """Map positions back into the box along periodic axes."""
        lo = jnp.asarray(self.lower, x.dtype)
        box = jnp.asarray(self.box, x.dtype)
        per = jnp.asarray(self.periodic)
        return jnp.where(per, lo + jnp.mod(x - lo, box), x)

    def outside(self, x):
        """``(N,)`` bool: the position lies outside the box on a non-periodic axis."""
        lo = jnp.asarray(self.lower, x.dtype)
        hi = lo + jnp.asarray(self.box, x.dtype)
        closed = ~jnp.asarray(self.periodic)
        return jnp.any(((x < lo) | (x >= hi)) & closed, axis=-1)


@dataclasses.dataclass(frozen=True)
class NeighborSearch:
    """A jax-md Dense neighbour list with cutoff ``cutoff`` and Verlet skin ``skin``.

    The list holds the pairs within ``cutoff + skin`` at its build and is rebuilt inside
    :meth:`update` once some particle moved more than ``skin / 2`` since then (jax-md's
    ``r_cutoff = cutoff``, ``dr_threshold = skin``). Two particles that each moved less than
    ``skin / 2`` came at most ``skin`` closer, so every pair within ``cutoff`` is listed until
    the rebuild, and no wider shell is needed: each slot of the list costs work in every pair
    operator of every step.
    """

    domain: Domain
    cutoff: float
    skin: float
    capacity_multiplier: float = 1.25

    def __post_init__(self):
        if not (self.cutoff > 0 and self.skin >= 0):
            raise ValueError(f"cutoff must be > 0 and skin >= 0, got {self.cutoff}, {self.skin}")
        for side, per in zip(self.domain.box, self.domain.periodic):
            if per and side < 2 * self.cutoff:
                raise ValueError(
                    f"a periodic side of {side:.4g} is shorter than twice the interaction "
                    f"radius {self.cutoff:.4g}, so a particle would meet two images of one "
                    f"neighbour (the minimum image counts only one); make the periodic side at "
                    f"least {2 * self.cutoff:.4g} (for a shock tube: more rows)"
                )

    def _fn(self, n: int):
        box = self.search_box if self.pads(n) else self.domain.box
        return _neighbor_fn(self.domain, box, self.cutoff, self.skin, self.capacity_multiplier)

    def pads(self, n: int) -> bool:
        """Whether a search of ``n`` particles bins on the padded :attr:`search_box`: some
        side of the box is shorter than three cells and ``n > PAD_MIN_PARTICLES``. A smaller
        search compares all pairs, as jax-md does on its own: on the 12-row Sod strip at
        1.3k particles a whole run costs the same either way, and at 2.5k the all-pairs run
        is 37% slower (``docs/performance.md``)."""
        return n > PAD_MIN_PARTICLES and self.search_box != self.domain.box

    @property
    def cell(self) -> float:
        """The radius jax-md lists pairs within, and its cell side: ``cutoff + skin``
        (``r_cutoff = cutoff`` plus ``dr_threshold = skin``)."""
        return self.cutoff + self.skin

    @property
    def search_box(self) -> tuple[float, ...]:
        """The box jax-md's cell list is given when the search :meth:`pads`: the domain's box,
        with every side shorter than three cells widened to three cells and a little.

        jax-md bins into a cell list only when every side holds at least three cells, and
        otherwise compares all ``N^2`` pairs (jax-md issue 195). A side padded to exactly three
        cells holds every particle of that axis in cells that are all neighbours of each other
        (the cell grid wraps), so every pair on that axis is still a candidate, and the pair
        distance comes from the domain's own displacement (the true box, with its minimum
        image): the list is the same, its cost linear in ``N`` along the other axes.
        """
        three = 3.0 * self.cell * (1.0 + 1e-6)
        return tuple(max(float(side), three) for side in self.domain.box)

    def allocate(self, position, extra_capacity: int = 0):
        """Build a new list on the host (not jittable): sizes the buffer from ``position``."""
        pos = jnp.asarray(jax.lax.stop_gradient(position))
        if pos.ndim != 2 or pos.shape[1] != self.domain.dim:
            raise ValueError(
                f"positions must have shape (N, {self.domain.dim}), got {tuple(pos.shape)}"
            )
        nbrs = self._fn(pos.shape[0]).allocate(
            self.domain.to_box(pos), extra_capacity=int(extra_capacity)
        )
        # jax-md builds a new (but identical) cell-list closure at every allocation; it is a
        # static field, so a fresh object would change the pytree and force a recompilation of
        # an otherwise identical program. Reuse the first one built for this search.
        if nbrs.cell_list_fn is not None:
            key = (self, nbrs.cell_size)
            cached = _CELL_FN_CACHE.setdefault(key, nbrs.cell_list_fn)
            nbrs = dataclasses.replace(nbrs, cell_list_fn=cached)
        return nbrs

    def grown_capacity(self, capacity: int, probes=()) -> int:
        """The capacity to reallocate with after a chunk overflowed a list of ``capacity``.

        At least ``1.25 capacity + 8`` (so that repeated overflows terminate), and at least
        the capacity :meth:`allocate` gives at each of ``probes``, the positions the overflowed
        chunk reached (a guess at the compression ahead; non-finite probes are skipped). The
        probe is capped at 4x ``capacity``: an overflowed chunk may have let particles clump.
        Sizing from the probe instead of doubling keeps the buffer near what the run needs
        (every pair slot costs work in every operator, forward and backward).
        """
        need = int(1.25 * capacity) + 8
        for probe in probes:
            probe = np.asarray(probe)
            if np.all(np.isfinite(probe)):
                got = int(self.allocate(probe).idx.shape[-1])
                need = max(need, min(got, 4 * capacity))
        return need

    def update(self, position, nbrs):
        """Update inside ``jit``; check ``overflowed(nbrs)`` on the host afterwards."""
        fn = self._fn(position.shape[0])
        return fn.update(self.domain.to_box(jax.lax.stop_gradient(position)), nbrs)

    def moved2(self, position, nbrs):
        """The largest squared distance a particle moved since the list was built."""
        dx = jax.vmap(self.domain.displacement)(
            self.domain.to_box(jax.lax.stop_gradient(position)), nbrs.reference_position
        )
        return jnp.max(jnp.sum(dx * dx, -1))

    @staticmethod
    def overflowed(nbrs) -> Any:
        return nbrs.did_buffer_overflow

    @staticmethod
    def capacity(nbrs) -> int:
        return int(nbrs.idx.shape[-1])


_FN_CACHE = BoundedCache(maxsize=64)

#: particle count above which a box with a side under three cells is searched on the padded
#: ``NeighborSearch.search_box`` (a cell list) instead of by all pairs
PAD_MIN_PARTICLES = 2048
_CELL_FN_CACHE = BoundedCache(maxsize=64)


def _as_int32(idx):
    return idx.astype(jnp.int32)


def _neighbor_fn(domain, search_box, cutoff, skin, capacity_multiplier):
    key = (domain, search_box, cutoff, skin, capacity_multiplier)
    fn = _FN_CACHE.get(key)
    if fn is None:
        # jax-md lists the pairs within ``r_cutoff + dr_threshold`` and rebuilds once a
        # particle moved ``dr_threshold / 2``; its cells are ``r_cutoff + dr_threshold`` wide,
        # and ``search_box`` has no side under three of them (so it never searches all pairs)
        fn = partition.neighbor_list(
            domain.displacement,
            np.asarray(search_box, dtype=np.float64),
            r_cutoff=cutoff,
            dr_threshold=skin,
            capacity_multiplier=capacity_multiplier,
            format=partition.NeighborListFormat.Dense,
            # jax-md's candidates are int64 under x64, and its pruning scatters them into an
            # int32 buffer (a FutureWarning now, an error in a later JAX): hand it int32
            custom_mask_function=_as_int32,
        )
        _FN_CACHE.put(key, fn)
    return fn


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Pairs:
    """Geometry of every listed pair ``(i, j)``, ``N`` rows of ``K`` neighbour slots.

    Attributes:
      j: ``(N, K)`` neighbour index (padding slots point at particle 0 and have ``valid=False``).
      rij: ``(N, K, d)`` vector ``x_j - x_i`` (minimum image on periodic axes).
      r2: ``(N, K)`` squared distance (0 on padding slots).
      valid: ``(N, K)`` bool, a real neighbour.
    """

    j: Any
    rij: Any
    r2: Any
    valid: Any

    def gather(self, field):
        """``field[j]`` for every slot: ``(N, K, ...)``."""
        return field[self.j]

    def advanced(self, velocity, dt):
        """``(rij, r2)`` after every particle moved by ``dt * velocity`` (same slots)."""
        rij = self.rij + dt * (self.gather(velocity) - velocity[:, None, :])
        return rij, jnp.sum(rij * rij, axis=-1)


#: the most neighbour slots one reduction of :func:`slot_sum` sums at once
SLOT_BLOCK = 32


def slot_sum(a, axis=1):
    """``sum_j a_ij`` over the neighbour-slot axis ``axis`` of ``a`` (``(N, K, ...)``), in
    blocks of at most :data:`SLOT_BLOCK` slots: the same sum as ``jnp.sum(a, axis)`` up to the
    order of the additions.

    XLA's CPU backend rewrites a reduction over more than 32 elements into a windowed pass of
    its own, which first writes every summand to memory; a sum over at most 32 slots fuses
    with the arithmetic that produces its summands. The pressure matrix-vector product, which
    runs in every CG iteration, uses it: at 59 slots it is 2.2-2.3x faster
    (``experiments/slot_sum.py``). Elsewhere the step keeps ``jnp.sum``, since the blocks lengthen
    the program and its compile by 15-25% for about a tenth of a step.
    """
    k = a.shape[axis]
    if k <= SLOT_BLOCK:
        return jnp.sum(a, axis=axis)
    out = None
    for s in range(0, k, SLOT_BLOCK):
        part = jnp.sum(jax.lax.slice_in_dim(a, s, min(s + SLOT_BLOCK, k), axis=axis), axis=axis)
        out = part if out is None else out + part
    return out


def build_pairs(position, idx, domain: Domain) -> Pairs:
    """Pair table from positions ``(N, d)`` and a jax-md Dense ``idx`` ``(N, K)`` (padding = N)."""
    n = position.shape[0]
    valid = idx < n
    j = jnp.where(valid, idx, 0)
    rij = domain.displacement(position[j], position[:, None, :])
    rij = jnp.where(valid[..., None], rij, 0.0)
    r2 = jnp.sum(rij * rij, axis=-1)
    return Pairs(j=j, rij=rij, r2=r2, valid=valid)
