"""Forces: effects that add an acceleration to the prediction."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import jax.numpy as jnp

from .. import operators as ops
from .base import Effect
from .switches import MorrisMonaghan

__all__ = ["Gravity", "Viscosity", "ArtificialViscosity"]


@dataclasses.dataclass(frozen=True)
class Gravity(Effect):
    """Body force ``a = g`` (``params.gravity``, shape ``(d,)``)."""

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"gravity": (0.0, -9.81)})

    def uniform_acceleration(self, ctx):
        return jnp.asarray(ctx.params.gravity, ctx.state.velocity.dtype)

    def acceleration(self, ctx):
        return jnp.broadcast_to(self.uniform_acceleration(ctx), ctx.state.velocity.shape)


@dataclasses.dataclass(frozen=True)
class Viscosity(Effect):
    """Viscous term ``nu lap u`` with the MPS Laplacian (``Params.viscosity`` is ``nu``).

    Fixed wall particles (velocity 0) give a no-slip wall.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"viscosity": 0.0})

    def acceleration(self, ctx):
        c = ctx.config
        lap = ops.laplacian(ctx.pairs, ctx.w_l, ctx.state.velocity, c.n0_laplacian, c.lam)
        return ctx.params.viscosity * lap

    def max_dt(self, config, state, params):
        """Explicit diffusion limit ``dt <= viscous_number l0^2 / nu``."""
        return ops.step_bound(config.viscous_number * config.l0**2, params.viscosity)


@dataclasses.dataclass(frozen=True)
class ArtificialViscosity(Effect):
    """Monaghan (1992) artificial viscosity in MPS gradient form, with the Morris & Monaghan
    (1997) switch.

    ``q_ij = -alpha_ij cbar mu_ij + beta_ij mu_ij^2`` for approaching pairs
    (``u_ij . r_ij < 0``), with ``mu_ij = h u_ij . r_ij / (r_ij^2 + 0.01 h^2)``,
    ``h = smoothing * l0`` and ``cbar`` the mean sound speed. It acts as the pairwise repulsion
    ``a_i = -(d/n0) sum_j f_ij q_ij (x_j - x_i) w_ij / r_ij^2`` with ``f_ij`` the volume (gas) or
    mass pair factor ``ctx.pair_factor`` (``effects.pairs.pair_factor``) (antisymmetric in ``m_i a_i``), and heats by
    ``de_i/dt = (d/(2 n0)) sum_j f_ij q_ij (u_i - u_j)_mid . (x_j - x_i) w_ij / r_ij^2`` with the
    mid-step velocities, so that the kinetic energy it removes is the heat it adds, exactly.

    Switch (``switch``, default :class:`~mpsas_jax.effects.MorrisMonaghan`; ``True`` is the
    same, ``False`` or ``None`` a constant ``alpha``; or
    :class:`~mpsas_jax.effects.CullenDehnen`): each particle carries ``alpha_i``
    (``State.alpha``), which the switch advances after every step (``effects/switches.py``);
    ``alpha_ij = (alpha_i + alpha_j)/2`` and ``beta_ij = beta alpha_ij/alpha_max``. Params:
    ``av_alpha`` (``alpha_max``, or the constant ``alpha`` without switch), ``av_beta``,
    ``av_alpha_min``, ``av_decay``; all traced.
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"av_alpha": 0.90, "av_beta": 2.04, "av_alpha_min": 0.065, "av_decay": 0.110}
    )

    smoothing: float = 1.0
    switch: Any = True

    def __post_init__(self):
        switch = self.switch
        if switch is True:
            switch = MorrisMonaghan()
        elif switch is False:
            switch = None
        if switch is not None and not callable(getattr(switch, "advance", None)):
            raise TypeError(
                f"ArtificialViscosity(switch=...) takes True, False, None or a switch such as "
                f"effects.MorrisMonaghan() or effects.CullenDehnen(), got {self.switch!r}"
            )
        object.__setattr__(self, "switch", switch)

    def _coefficients(self, ctx):
        pr = ctx.params
        if self.switch is None:
            return pr.av_alpha, pr.av_beta
        a = jnp.clip(ctx.state.alpha, pr.av_alpha_min, pr.av_alpha)
        a_ij = 0.5 * (a[:, None] + ctx.pairs.gather(a))
        return a_ij, pr.av_beta * a_ij / pr.av_alpha

    def prepare(self, ctx):
        """``f_ij q_ij w_ij / r_ij^2`` ``(N, K)``, once a step (force and heating share it)."""
        st = ctx.state
        h = self.smoothing * ctx.config.l0
        uij = st.velocity[:, None, :] - ctx.pairs.gather(st.velocity)  # u_i - u_j
        xij = -ctx.pairs.rij  # x_i - x_j
        ux = jnp.sum(uij * xij, -1)
        mu = h * ux / (ctx.pairs.r2 + 0.01 * h * h)
        c = ctx.sound_speed
        cbar = 0.5 * (c[:, None] + ctx.pairs.gather(c))
        alpha, beta = self._coefficients(ctx)
        q = jnp.where(ux < 0, -alpha * cbar * mu + beta * mu * mu, 0.0)
        w = ctx.w_g if ctx.w_r is None else ctx.w_r
        return q * ctx.pair_factor * ops.pair_coefficients(ctx.pairs, w)

    def acceleration(self, ctx):
        return -jnp.sum(ctx.prepared[self][..., None] * ctx.pair_vectors, axis=1)

    def heating(self, ctx):
        qc, g = ctx.prepared[self], ctx.pair_vectors
        vij = ctx.u_mid[:, None, :] - ctx.pairs.gather(ctx.u_mid)  # (u_i - u_j)_mid
        return 0.5 * jnp.sum(qc * jnp.sum(vij * g, -1), axis=1)

    def update_state(self, ctx, new):
        if self.switch is None:
            return new
        a_new = self.switch.advance(ctx, self.smoothing * ctx.config.l0)
        return new.replace(alpha=jnp.where(ctx.moving, a_new, ctx.state.alpha))
