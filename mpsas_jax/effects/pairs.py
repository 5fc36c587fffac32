"""Pair terms shared by the artificial viscosity and conductivity."""

from __future__ import annotations

__all__ = ["pair_factor", "pair_vectors"]


def pair_vectors(ctx):
    """``s_ij r_ij`` ``(N, K, d)`` with ``s_ij = d/n0`` or, for corrected materials,
    ``(s_i + s_j)/2`` (symmetric in ``ij``, so pair forces and fluxes stay antisymmetric);
    ``ctx.pair_vectors``."""
    if ctx.scale is None:
        return (ctx.config.dim / ctx.n0_w) * ctx.pairs.rij
    s_ij = 0.5 * (ctx.scale[0] + ctx.scale[1])
    return s_ij[..., None] * ctx.pairs.rij


def pair_factor(ctx):
    """Neighbour factor ``f_ij`` of the pairwise terms, symmetric in ``m_i f_ij``, so that the
    terms conserve momentum:

    * volume-weighted materials (the gas): ``f_ij = m_j / (rho_bar_ij l0^d)`` with
      ``rho_bar_ij = (rho_i + rho_j)/2``, SPH's ``m_j/rho_bar_ij`` (Monaghan 1992) in units of
      the lattice volume: a neighbour counts by its volume, so gas compressed to a quarter of
      its spacing does not count four times (it did with the mass-only factor below: behind a
      strong shock reflected from a closed end, the crowded gas out-voted the end block and
      its artificial viscosity drove the first gas particle into the block);
    * otherwise ``f_ij = 2 m_j/(m_i + m_j)``.

    Both are 1 between equal particles at the lattice density (``ctx.pair_factor``).
    """
    m = ctx.state.mass
    mj = ctx.pairs.gather(m)
    if ctx.volume is not None:
        rho_bar = 0.5 * (ctx.rho[:, None] + ctx.pairs.gather(ctx.rho))
        return mj / (rho_bar * ctx.config.l0**ctx.config.dim)
    return 2.0 * mj / (m[:, None] + mj)
