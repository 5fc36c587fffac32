"""Heat sources of the gas's energy equation."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import jax.numpy as jnp

from .. import operators as ops
from ..state import FLUID
from .base import Effect

__all__ = ["ArtificialConductivity", "HeatConduction"]


@dataclasses.dataclass(frozen=True)
class ArtificialConductivity(Effect):
    """Price (2008) artificial conductivity: smooths the specific energy where the pressure jumps.

    ``de_i/dt = sum_j f_ij (alpha_u/2) v_ij (e_j - e_i) (rhat_ij . g_ij) w_ij / r_ij^2`` with the
    signal speed ``v_ij = sqrt(|P_i - P_j| / rhobar_ij)``, ``g_ij`` the (symmetric) gradient
    geometry of :class:`ArtificialViscosity` and the same ``f_ij``. It removes the
    start-up energy spike ("wall heating", the pressure blip) that a sharp initial contact leaves;
    ``v_ij`` vanishes where the pressure is continuous, so a settled contact is not smeared.
    Conservative: ``m_i de_i/dt`` is a sum of pair-antisymmetric fluxes. ``alpha_u`` is the
    traced ``params.av_conductivity``.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"av_conductivity": 1.0})

    def heating(self, ctx):
        st, pairs = ctx.state, ctx.pairs
        w = ctx.w_g if ctx.w_r is None else ctx.w_r
        pos = w > 0
        r2 = jnp.where(pos, pairs.r2, 1.0)
        rhat_g = jnp.sum(pairs.rij * ctx.pair_vectors, -1) / jnp.sqrt(r2)
        big_p = ctx.rho * ctx.p
        rho_bar = 0.5 * (ctx.rho[:, None] + pairs.gather(ctx.rho))
        dp = jnp.abs(big_p[:, None] - pairs.gather(big_p))
        v = jnp.sqrt(jnp.where(dp > 0, dp, 1.0) / rho_bar) * (dp > 0)
        de = pairs.gather(st.energy) - st.energy[:, None]
        coef = ops.pair_coefficients(pairs, w) * ctx.pair_factor
        return 0.5 * ctx.params.av_conductivity * jnp.sum(coef * v * de * rhat_g, axis=1)


@dataclasses.dataclass(frozen=True)
class HeatConduction(Effect):
    """Fourier conduction ``rho c_v DT/Dt = div(kappa grad T)``, ``T = e/c_v``, constant kappa.

    Discretised with the volume-weighted MPS Laplacian,
    ``de_i/dt = kappa/(rho_i c_v) (2d/(lambda n0)) sum_j v_j (e_j - e_i) w_ij``; since
    ``m_i de_i/dt`` is then a sum of pairwise-antisymmetric fluxes (``V_i V_j`` symmetric), the
    heat is conserved exactly. Explicit in time: ``dt <= viscous_number l0^2 / chi_max`` with
    ``chi = kappa/(rho c_v)``.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"conductivity": 0.0, "heat_capacity": 1.0}
    )

    def heating(self, ctx):
        c = ctx.config
        w = ctx.w_l * ctx.pairs.gather(ctx.volume)
        lap = ops.laplacian(ctx.pairs, w, ctx.state.energy, c.n0_laplacian, c.lam)
        return ctx.params.conductivity / (ctx.rho * ctx.params.heat_capacity) * lap

    def max_dt(self, config, state, params):
        rho = jnp.min(jnp.where(state.kind == FLUID, state.density, jnp.inf))
        chi = params.conductivity / (rho * params.heat_capacity)
        return ops.step_bound(config.viscous_number * config.l0**2, chi)
