"""The MPS weight function and the lattice constants ``n0`` and ``lambda``.

Koshizuka & Oka (1996), Nucl. Sci. Eng. 123, 421-434:

    w(r) = re / r - 1   for 0 < r < re,   0 otherwise.

``n0 = sum_j w(|r_j|)`` and ``lambda = sum_j |r_j|^2 w(|r_j|) / sum_j w(|r_j|)`` are measured once
on a perfect square (2D) or cubic (3D) lattice of spacing ``l0`` around a particle at the origin.

The gas may use another weight for its own operators: :class:`MPSWeight` (the one above) or
:class:`WendlandWeight`, the MPS weight whose gradient is the SPH gradient of Wendland's C2
kernel (smooth, zero at ``r = 0``).
"""

from __future__ import annotations

import dataclasses
import functools

import jax.numpy as jnp
import numpy as np

__all__ = [
    "weight",
    "MPSWeight",
    "WendlandWeight",
    "lattice_constants",
    "compression_response",
    "surface_rows",
]


def weight(r2, re):
    """MPS weight ``w = re/r - 1`` from the squared distance ``r2``; 0 for ``r >= re`` or ``r = 0``.

    Args:
      r2: squared distances, any shape.
      re: kernel radius (same length unit as ``sqrt(r2)``).

    The division is guarded with a double ``where`` so that the value *and* its derivative stay
    finite at ``r -> 0`` (padding entries and coincident particles).
    """
    inside = (r2 > 0) & (r2 < re * re)
    safe_r2 = jnp.where(inside, r2, 1.0)
    return jnp.where(inside, re / jnp.sqrt(safe_r2) - 1.0, 0.0)


@dataclasses.dataclass(frozen=True)
class MPSWeight:
    """The MPS weight ``w = re/r - 1`` (Koshizuka & Oka 1996) as a gas kernel: :func:`weight`.
    Singular at ``r = 0``, so that close pairs repel strongly."""

    def __call__(self, r2, re):
        return weight(r2, re)

    def lattice_sum(self, dim: int, re_over_l0: float) -> float:
        """``n0``: the weights' sum on the square (cubic) lattice of unit spacing."""
        return lattice_constants(dim, re_over_l0)[0]


@dataclasses.dataclass(frozen=True)
class WendlandWeight:
    """``w = (r/re)^2 (1 - r/re)^3``: the MPS weight whose gradient is SPH's with Wendland's
    C2 kernel ``W = (1 - q)^4 (1 + 4q)`` (Wendland 1995; Dehnen & Aly 2012), ``q = r/re``.

    Every first-derivative MPS operator sums ``(phi_j - phi_i) r_ij w_ij / r_ij^2``; SPH's
    gradient sums ``V_j (phi_j - phi_i) W'(r_ij) r_ij / r_ij``, so the two agree for
    ``w = -r W'(r)`` up to a constant, here ``w = -r W'(r)/20``. The constant cancels
    in the corrected operators and in ``n0``. Unlike ``re/r - 1`` the weight is smooth and
    vanishes at ``r = 0`` and ``r = re``: a compressed lattice has no stiff close-range
    repulsion to buckle against. The gas's transverse instability behind Sod's shock goes
    with it (``docs/validation.md``).
    """

    def __call__(self, r2, re):
        inside = (r2 > 0) & (r2 < re * re)
        q = jnp.sqrt(jnp.where(inside, r2, 1.0)) / re
        return jnp.where(inside, q * q * (1.0 - q) ** 3, 0.0)

    def lattice_sum(self, dim: int, re_over_l0: float) -> float:
        """``n0``: the weights' sum on the square (cubic) lattice of unit spacing."""
        return _wendland_sum(dim, float(re_over_l0))


@functools.lru_cache(maxsize=64)
def _wendland_sum(dim: int, re_over_l0: float) -> float:
    m = int(np.ceil(re_over_l0)) + 1
    axes = [np.arange(-m, m + 1, dtype=np.float64)] * dim
    r = np.sqrt((np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim) ** 2).sum(-1))
    q = r[(r > 0) & (r < re_over_l0)] / re_over_l0
    return float(np.sum(q * q * (1.0 - q) ** 3))


#: the close-packed 3D lattice's plane spacing in units of ``l0``: face-centred cubic points
#: ``h (i, j, k)`` with ``i + j + k`` even have ``2 h^3`` of volume each, so ``l0 = 2^(1/3) h``
FCC_SPACING = 2.0 ** (-1.0 / 3.0)


def lattice_points(dim: int, hexagonal: bool, m: int):
    """Points ``(M, dim)`` of a perfect lattice of unit ``l0`` around a lattice point at the
    origin, ``m`` rows (planes) each way.

    ``hexagonal=False``: the square (cubic) lattice of spacing ``l0``. ``hexagonal=True``, the
    close-packed lattice of the same particle volume: in 2D the hexagonal (triangular) one, rows
    ``dy = dx sqrt(3)/2`` apart, every other row shifted by ``dx/2``, ``dx = (4/3)^(1/4) l0``;
    in 3D the face-centred cubic one, ``h (i, j, k)`` with ``i + j + k`` even and
    ``h = 2^(-1/3) l0`` (:data:`FCC_SPACING`; 12 nearest neighbours at ``sqrt(2) h = 1.1225
    l0``).
    """
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got {dim}")
    if hexagonal and dim == 1:
        raise ValueError("a close-packed (hexagonal) lattice needs dim=2 or 3, got dim=1")
    idx = np.arange(-m, m + 1)
    grid = np.stack(np.meshgrid(*[idx] * dim, indexing="ij"), -1).reshape(-1, dim)
    if not hexagonal:
        return grid.astype(np.float64)
    if dim == 2:
        dx = (4.0 / 3.0) ** 0.25
        ii, jj = grid[:, 0], grid[:, 1]
        return np.stack([(ii + 0.5 * (jj % 2)) * dx, jj * dx * np.sqrt(3.0) / 2.0], -1)
    keep = grid.sum(-1) % 2 == 0
    return grid[keep].astype(np.float64) * FCC_SPACING


@functools.lru_cache(maxsize=64)
def lattice_constants(
    dim: int, re_over_l0: float, hexagonal: bool = False
) -> tuple[float, float, int]:
    """``(n0, lambda/l0^2, neighbour count)`` on a perfect lattice of unit spacing.

    Example (``docs/method.md``, lattice constants): ``lattice_constants(2, 2.1)`` is
    ``(6.5397, 1.3884, 12)`` to four decimals.

    With ``hexagonal=True`` the lattice is the close-packed one of :func:`lattice_points`: in 2D
    hexagonal (triangular), with the unit ``l0`` the spacing of the square lattice of the same
    particle area, ``l0 = sqrt(dx dy)`` (``dx = (4/3)^(1/4) l0 = 1.0746 l0``), as the shock
    tube's and the hexagonal tank's lattices use it; in 3D face-centred cubic, ``l0`` the cube
    root of the particle volume.
    """
    if not re_over_l0 > 0:
        raise ValueError(f"kernel radius re/l0 must be > 0, got {re_over_l0}")
    m = int(np.ceil(re_over_l0 / (FCC_SPACING if hexagonal and dim == 3 else 1.0))) + 2
    pts = lattice_points(dim, hexagonal, m)
    r = np.sqrt((pts**2).sum(-1))
    sel = (r > 0) & (r < re_over_l0)
    w = re_over_l0 / r[sel] - 1.0
    n0 = float(w.sum())
    lam = float((r[sel] ** 2 * w).sum() / w.sum())
    return n0, lam, int(sel.sum())


@functools.lru_cache(maxsize=64)
def compression_response(dim: int, re_over_l0: float, hexagonal: bool = False) -> float:
    """``chi = (dn/n0) / (drho/rho)``: how the number density answers a uniform compression,
    on a perfect lattice of unit spacing.

    Compressing the lattice by ``x -> (1 - eps) x`` raises the density by ``drho/rho = d eps``
    and the number density by ``dn = sum_j -r_j w'(r_j) eps = eps sum_j re/r_j`` (``w = re/r -
    1``), so ``chi = sum_j (re/r_j) / (d n0) = (n0 + N)/(d n0)`` with ``N`` the neighbour count.
    A density taken as ``rho0 n/n0`` overstates a compression by ``chi``. Example:
    ``compression_response(2, 2.1)`` is ``(6.5397 + 12)/(2 * 6.5397) = 1.4175`` on the square
    lattice, and 1.4237 on the hexagonal one (``hexagonal=True``).
    """
    n0, _, count = lattice_constants(dim, re_over_l0, hexagonal)
    return (n0 + count) / (dim * n0)


@functools.lru_cache(maxsize=64)
def surface_rows(
    dim: int, re_laplacian: float, re_density: float, hexagonal: bool = False
) -> tuple[tuple[float, float, float], ...]:
    """The rows of a perfect lattice (unit ``l0``) below a flat free surface.

    The lattice fills the half-space below its top row and the surface lies half a row spacing
    above that row. For each row ``k = 0, 1, ...`` down to the first with a complete Laplacian
    neighbourhood, returns ``(phi_k, depth_k, n_k)``:

    * ``phi_k = 1 - sum_j w(r_j; re_laplacian) / n0_laplacian``, the share of the Laplacian's
      weight that lies above the surface (missing);
    * ``depth_k = (k + 1/2) dy``, the row's depth below the surface (``dy`` the row spacing:
      ``sqrt(3)/2 dx`` on the hexagonal lattice, ``l0`` on the square and cubic ones);
    * ``n_k``, the row's number density over ``n0`` (density radius ``re_density``).

    Example: on the hexagonal lattice with ``re = 3.1 l0`` (Laplacian) and ``2.1 l0`` (density)
    the top row misses ``phi_0 = 0.378`` of its weight and has ``n_0 = 0.647 n0``, the second
    ``0.100`` and ``0.980 n0`` (``docs/method.md``, free surface).
    """
    if hexagonal and dim == 3:
        return _fcc_surface_rows(re_laplacian, re_density)
    if hexagonal and dim != 2:
        raise ValueError(f"a close-packed (hexagonal) lattice needs dim=2 or 3, got dim={dim}")
    if hexagonal:
        dx = (4.0 / 3.0) ** 0.25
        dy = dx * np.sqrt(3.0) / 2.0
    else:
        dx = dy = 1.0
    reach = max(re_laplacian, re_density)
    m_row, m_col = int(np.ceil(reach / dy)) + 2, int(np.ceil(reach / dx)) + 2
    cols = np.arange(-m_col, m_col + 1)
    if dim == 1:
        lateral = np.zeros((1, 0))
    else:
        grid = np.meshgrid(*[cols] * (dim - 1), indexing="ij")
        lateral = np.stack(grid, -1).reshape(-1, dim - 1)
    n0_l = lattice_constants(dim, re_laplacian, hexagonal)[0]
    n0_n = lattice_constants(dim, re_density, hexagonal)[0]
    rows = []
    for k in range(m_row + 1):
        pts = []
        for j in range(2 * m_row + 2):  # row j of the half lattice, below the surface
            shift = 0.5 * ((j % 2) - (k % 2)) if hexagonal else 0.0
            height = np.full((len(lateral), 1), (k - j) * dy)
            pts.append(np.concatenate([(lateral + shift) * dx, height], -1))
        r = np.sqrt((np.concatenate(pts) ** 2).sum(-1))
        rows.append(_surface_row(r, (k + 0.5) * dy, re_laplacian, re_density, n0_l, n0_n))
        if rows[-1][0] < 1e-12:
            break
    return tuple(rows)


def _fcc_surface_rows(re_laplacian, re_density):
    """:func:`surface_rows` on the face-centred cubic lattice, planes ``h = 2^(-1/3) l0`` apart
    across its cube axis (the last one taken as vertical)."""
    h = FCC_SPACING
    m = int(np.ceil(max(re_laplacian, re_density) / h)) + 2
    pts = lattice_points(3, True, m)
    r_all = np.sqrt((pts**2).sum(-1))
    n0_l = lattice_constants(3, re_laplacian, True)[0]
    n0_n = lattice_constants(3, re_density, True)[0]
    rows = []
    for k in range(m + 1):
        below = pts[:, -1] <= k * h + 1e-9  # the particle sits k planes under the top one
        rows.append(_surface_row(r_all[below], (k + 0.5) * h, re_laplacian, re_density, n0_l, n0_n))
        if rows[-1][0] < 1e-12:
            break
    return tuple(rows)


def _surface_row(r, depth, re_laplacian, re_density, n0_l, n0_n):
    """``(phi, depth, n/n0)`` of a particle whose neighbours below the surface lie at ``r``."""
    w_l = np.where((r > 0) & (r < re_laplacian), re_laplacian / np.where(r > 0, r, 1) - 1, 0)
    w_n = np.where((r > 0) & (r < re_density), re_density / np.where(r > 0, r, 1) - 1, 0)
    phi = max(0.0, 1.0 - w_l.sum() / n0_l)
    return float(phi), float(depth), float(w_n.sum() / n0_n)
