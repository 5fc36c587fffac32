"""The extrapolated free surface: the surface half a row above the top particles."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import operators as ops
from ..kernel import surface_rows
from .base import Effect

__all__ = ["ExtrapolatedSurface"]


@dataclasses.dataclass(frozen=True)
class ExtrapolatedSurface(Effect):
    """Free surface with ``p = 0`` half a row spacing above the top particles, exact for a
    linear pressure (replaces :class:`~mpsas_jax.effects.FreeSurface`; ``docs/method.md``).

    Each moving particle measures the share ``phi_i = 1 - sum_j c_ij / C0`` of its Laplacian
    weight that is missing (``c_ij`` the pressure equation's couplings, ``C0`` their lattice
    sum) and the missing first moment ``M_i = -sum_j c_ij r_ij`` (pointing out of the liquid).
    The rows of a flat surface on the scene's lattice (:func:`~mpsas_jax.kernel.surface_rows`)
    map ``phi`` to the depth ``delta(phi)`` below the surface and to the rest number density
    ``n_ref(phi)``, piecewise linearly.

    * Particles with ``phi`` beyond the midpoint of the top two rows are the surface: Dirichlet
      rows held at ``p_s = delta_0 max(0, -grad p^n . M_i/|M_i|)``, the pressure a depth
      ``delta_0`` (the top row's) below the surface along the previous step's pressure gradient
      (corrected, :func:`~mpsas_jax.operators.corrected_gradient`). At rest this is
      ``rho g delta_0``; with ``p = 0`` on the top row instead the whole column carries half a
      row too little head (2.5% at 20 rows).
    * The rows below carry the missing neighbours as a Robin term: a neighbour beyond the
      surface holds the linear continuation of the pressure, which vanishes at depth ``delta``,
      so ``sum_ghost c_ig (p_g - p_i) = -(|M_i|/delta_i) p_i``: the pressure equation gains the
      diagonal ``|M_i|/delta_i`` (the operator stays symmetric and definite).
    * The liquid's density-error source is measured against ``n_ref`` (a surface row is not
      compressed because it misses neighbours above).

    On the resting lattice the hydrostatic pressure then solves every row exactly.

    Attributes:
      body_force_head: take the surface value from the body force instead of the last step's
        pressure gradient, ``p_s = delta_0 max(0, -a . M_i/|M_i|)`` with ``a`` the uniform
        acceleration (gravity: ``rho g delta_0``). Exact at rest and free of the pressure's
        step-to-step noise, but blind to the liquid's own acceleration: for still water, not
        for a surge.
    """

    body_force_head: bool = False

    def _table(self, config):
        rows = surface_rows(config.dim, config.re_laplacian, config.re_density, config.hexagonal)
        phi, depth, n = (np.array(v) for v in zip(*rows))
        # Python floats (weakly typed): a numpy scalar would promote a float32 run to float64
        return phi[::-1], depth[::-1], n[::-1], float(0.5 * (phi[0] + phi[1])), float(depth[0])

    def prepare(self, ctx):
        """``(robin, surface, p_s, n_ref, carried)`` ``(N,)`` each; ``carried = sum_s c_is p_s``
        (the pressure equation's couplings ``c``)."""
        c = ctx.config
        phi_t, depth_t, n_t, phi_mid, depth_0 = self._table(c)
        full = 2 * c.dim / c.lam
        coef = (full / c.n0_laplacian) * ctx.w_l
        phi = 1.0 - jnp.sum(coef, axis=1) / full
        moment = -jnp.sum(coef[..., None] * ctx.pairs.rij, axis=1)
        phi_t, depth_t, n_t = (jnp.asarray(v, phi.dtype) for v in (phi_t, depth_t, n_t))
        depth = jnp.interp(phi, phi_t, depth_t) * c.l0
        n_ref = jnp.interp(phi, phi_t, n_t) * c.n0
        surface = ctx.moving & (phi >= phi_mid)
        normal_gradient = jnp.sum(self._gradient(ctx) * ops.unit(moment), -1)
        p_s = jnp.where(surface, depth_0 * c.l0 * jnp.maximum(0.0, -normal_gradient), 0.0)
        inner = ctx.moving & ~surface
        robin = jnp.where(inner, ops.safe_norm(moment) / jnp.where(inner, depth, 1.0), 0.0)
        carried = jnp.where(ctx.moving, jnp.sum(coef * ctx.pairs.gather(p_s), axis=1), 0.0)
        return robin, surface, p_s, n_ref, carried

    def _gradient(self, ctx):
        """The pressure gradient that sets the surface value: the body force's
        (``body_force_head``, the sum of the effects' uniform accelerations ``a``: ``grad p = a``
        at rest) or the corrected gradient of the last step's pressure."""
        if not self.body_force_head:
            return ops.corrected_gradient(ctx.pairs, ctx.w_g, ctx.p, ctx.config.n0)
        forces = [e.uniform_acceleration(ctx) for e in ctx.config.effects]
        a = sum(f for f in forces if f is not None)
        return jnp.broadcast_to(jnp.asarray(a, ctx.p.dtype), ctx.state.position.shape)

    def dirichlet(self, ctx):
        return ctx.prepared[self][1]

    def diagonal(self, ctx):
        return ctx.prepared[self][0]

    def pressure_source(self, ctx):
        """The surface values carried into the rows next to them: ``sum_s c_is p_s``."""
        return ctx.prepared[self][4]

    def number_density_reference(self, ctx):
        return ctx.prepared[self][3]

    def after_solve(self, ctx, p_new, active, dirichlet):
        _, surface, p_s, _, _ = ctx.prepared[self]
        return jnp.where(surface, p_s, p_new)
