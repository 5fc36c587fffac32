"""The effect and material interfaces: the hooks the step calls."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

from .. import operators as ops

__all__ = ["Effect", "Material"]


class Effect:
    """Base class of all physics terms (subclasses are frozen dataclasses).

    ``params`` (a class attribute) declares the effect's traced parameters and their defaults,
    ``{name: value}``; a scene's :class:`~mpsas_jax.state.Params` are the union over its
    effects, and a hook reads them as ``ctx.params.<name>``.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({})

    def acceleration(self, ctx):
        return None

    def heating(self, ctx):
        return None

    def pressure_source(self, ctx):
        return None

    def dirichlet(self, ctx):
        return None

    def after_correction(self, ctx, u):
        return u

    def update_state(self, ctx, new):
        """Advance state fields the effect owns (e.g. the switch's ``alpha``)."""
        return new

    def max_dt(self, config, state, params):
        """An upper bound on the step this effect needs (None: no limit)."""
        return None


class Material(Effect):
    """The equation of state and the compressibility term of the pressure equation."""

    #: use the minimum-pressure (stabilised) gradient for the projection
    stabilised_gradient: bool = False
    #: operators carry the per-particle volume factor ``V_j / l0^d`` (``ctx.w_v``)
    volume_weighted: bool = False
    #: gradient and divergence corrected by the moment matrix (``ctx.scale``)
    corrected: bool = False
    #: largest kernel radius the material may use, in ``l0`` (enters the neighbour cutoff)
    cutoff_radius: float = 0.0

    def divergence(self, ctx, u):
        """The divergence of the pressure equation's source ``div u* / dt``."""
        return ops.divergence(ctx.pairs, ctx.w_g, u, ctx.config.n0)

    def correct(self, ctx, u_star, p_new):
        """Projection ``u^{n+1} = u* - dt <grad p^{n+1}>`` (moving particles)."""
        grad_p = ops.gradient(
            ctx.pairs, ctx.w_g, p_new, ctx.config.n0, stabilise=self.stabilised_gradient
        )
        return u_star - ctx.dt * grad_p

    def finish(self, ctx, p_new, u_new, heat):
        """``(rho, P, e)`` at the end of the step."""
        raise NotImplementedError
