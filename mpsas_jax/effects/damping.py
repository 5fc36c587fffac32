"""Pairwise damping of the liquid's corrected velocity: an artificial viscosity on the speed at
which neighbours approach or separate."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import jax.numpy as jnp

from .. import operators as ops
from .base import Effect

__all__ = ["PairDamping"]


@dataclasses.dataclass(frozen=True)
class PairDamping(Effect):
    """Linear pairwise damping of the velocity after the projection, over moving neighbours:

    ``u_i <- u_i + dt nu_d (d + 2) (2d/(lambda n0)) sum_j w_ij ((u_j - u_i) . r_ij) r_ij / r_ij^2``

    with the Laplacian's weights ``w_ij`` (``re_laplacian``), ``n0`` and ``lambda``, and
    ``nu_d = Params.damping_viscosity`` (m^2/s). It is the linear term of Monaghan's (1992)
    artificial viscosity, for receding as well as approaching pairs: only the component of
    the relative velocity along the pair acts. In the continuum it is
    ``nu_d (lap u + 2 grad div u)`` (the factor ``d + 2`` is the isotropic average of
    ``rhat rhat rhat rhat``): a shear viscosity ``nu_d`` and a bulk part that damps the
    divergence the projection leaves. Symmetric over each pair of equal masses, it conserves
    momentum and only removes kinetic energy; a rigid rotation does not feel it.

    Why it is there: the projection ``u* - dt G L^{-1} D u*`` is exact only when the
    pressure operator ``L`` is ``D G``. With the MPS operators it is not, and the map from
    ``u^n`` to ``u^{n+1}`` at fixed positions has eigenvalues above 1 (up to 1.003 per step in
    the quiet tank). The damping brings them below 1 (``docs/method.md``). Scenes set
    ``nu_d = alpha l0^2/dt_max`` (``damping=alpha``): with ``dt_max`` proportional to ``l0``,
    the damping's viscosity is proportional to ``l0`` and vanishes with it.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"damping_viscosity": 0.0})

    def after_correction(self, ctx, u):
        c = ctx.config
        pairs = ctx.pairs
        w = ctx.w_l * pairs.gather(ctx.moving.astype(u.dtype))
        r2 = jnp.where(w > 0, pairs.r2, 1.0)
        du = pairs.gather(u) - u[:, None, :]
        along = jnp.sum(du * pairs.rij, axis=-1) / r2
        scale = (c.dim + 2) * 2 * c.dim / (c.lam * c.n0_laplacian)
        a = scale * jnp.sum((w * along)[..., None] * pairs.rij, axis=1)
        return jnp.where(ctx.moving[:, None], u + ctx.dt * ctx.params.damping_viscosity * a, u)

    def max_dt(self, config, state, params):
        """Half the explicit update's stability limit: the operator's eigenvalues are at most
        ``2 (d + 2) (2d/(lambda n0)) sum_j w_ij = 4 d (d + 2)/lambda`` (Gershgorin, a full
        neighbourhood), so ``dt <= lambda / (4 d (d + 2) nu_d)``."""
        d = config.dim
        return ops.step_bound(config.lam / (4 * d * (d + 2)), params.damping_viscosity)
