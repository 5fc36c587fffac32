"""Physics terms a scene is composed of.

Each effect is a frozen (hashable) dataclass; its fields are *static* options, and the values a
user may differentiate come from :class:`mpsas_jax.state.Params`. The step
(:mod:`mpsas_jax.step`) calls the hooks of exactly the effects in ``Config.effects``, so the code
of an absent effect is never traced. Hooks that an effect does not override contribute nothing.

Hooks (``ctx`` is the per-step :class:`mpsas_jax.step.Context`):

* ``acceleration(ctx)``: explicit term of the prediction ``u* = u^n + dt a``, ``(N, d)``.
* ``heating(ctx)``: specific heating rate ``de/dt`` entering ``p*`` (gas), ``(N,)``.
* ``pressure_source(ctx)``: extra right-hand side of the pressure equation, ``(N,)``.
* ``dirichlet(ctx)``: particles held at ``p = 0`` (free surface), ``(N,)`` bool.
* ``after_correction(ctx, u)``: velocity fix after the projection (collisions), ``(N, d)``.

Materials (exactly one per scene) also give the density, the MPS-AS pressure variable
``p = P/rho``, the compressibility diagonal ``kappa`` and the explicit signal speed for the CFL
limit.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from . import operators as ops
from .kernel import weight
from .state import DUMMY

__all__ = [
    "Effect",
    "Material",
    "IdealGas",
    "Liquid",
    "Gravity",
    "Viscosity",
    "ArtificialViscosity",
    "HeatConduction",
    "FreeSurface",
    "Walls",
    "Collisions",
    "available_effects",
]


class Effect:
    """Base class of all physics terms (subclasses are frozen dataclasses)."""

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


class Material(Effect):
    """The equation of state and the compressibility term of the pressure equation."""

    #: use the minimum-pressure (stabilised) gradient for the projection
    stabilised_gradient: bool = False


@dataclasses.dataclass(frozen=True)
class IdealGas(Material):
    """Ideal gas ``P = (gamma - 1) rho e`` (Arai & Koshizuka, MPS-AS).

    * density by mass summation ``rho_i = sum_j m_j w_ij / (n0 l0^d)`` (default), or by the
      continuity equation ``D rho/Dt = -rho div u`` with the MPS divergence
      (``continuity=True``). The number density over-counts a 1D compression by
      ``re sum(1/r) / (2 n0)`` (1.42 at ``re = 2.1 l0``), which would make the explicit
      ``grad rho`` term too stiff and sound too fast (c = 1.14 instead of 1 in the acoustic
      test); the continuity density responds exactly to linear compression;
    * explicit term ``-(p/rho) grad rho`` with ``p = P/rho = (gamma-1) e``; together with the
      implicit part it carries sound at ``c^2 = gamma P / rho`` (``../shared/METHOD.md`` section 2);
    * pressure equation diagonal ``kappa = 1/(dt^2 (gamma-1) max(p*, eps))``;
    * energy ``e^{n+1} = p^{n+1}/(gamma - 1)`` (``p^{n+1} = p* - dt (gamma-1) p* div u^{n+1}``).

    Attributes:
      p_floor: the floor ``eps`` of ``p*`` in ``kappa``, relative to ``max(p*)`` (keeps the
        operator definite).
      continuity: evolve the density by the continuity equation (True) or sum it (False).
        True carries sound at the right speed (tests/test_acoustics.py); it is not yet the
        default because with equal-spacing, fixed-radius operators Sod then opens a void at
        the contact (the operators need per-particle volumes and radii first).
    """

    p_floor: float = 1e-10
    continuity: bool = False
    stabilised_gradient = False

    def density(self, ctx):
        if self.continuity:
            return ctx.state.density
        l0d = ctx.config.l0**ctx.config.dim
        return jnp.sum(ctx.w_n * ctx.pairs.gather(ctx.state.mass), -1) / (ctx.config.n0 * l0d)

    def update_density(self, ctx, u_new):
        """``rho^{n+1} = rho^n exp(-dt <div u^{n+1}>)`` (continuity; positive by construction).

        Only with ``continuity=True``; the summation density otherwise comes from positions.
        """
        if not self.continuity:
            return ctx.rho
        div = ops.divergence(ctx.pairs, ctx.w_g, u_new, ctx.config.n0)
        return ctx.rho * jnp.exp(-ctx.dt * div)

    def specific_pressure(self, ctx):
        return (ctx.params.gamma - 1.0) * ctx.state.energy

    def acceleration(self, ctx):
        grad_rho = ops.gradient(ctx.pairs, ctx.w_g, ctx.rho, ctx.config.n0)
        return -(ctx.p / ctx.rho)[:, None] * grad_rho

    def kappa(self, ctx, p_star):
        floor = self.p_floor * jnp.max(p_star)
        return 1.0 / (ctx.dt**2 * (ctx.params.gamma - 1.0) * jnp.maximum(p_star, floor))

    def signal_speed(self, state, params):
        rho = jnp.maximum(state.density, jnp.finfo(state.density.dtype).tiny)
        return jnp.sqrt(jnp.maximum(params.gamma * state.pressure / rho, 0.0))

    def admissible(self, ctx, p_new):
        """The pressure used in the correction: ``p >= 0``."""
        return jnp.maximum(p_new, 0.0)

    def finish(self, ctx, p_new, rho_new):
        energy = p_new / (ctx.params.gamma - 1.0)
        return rho_new * p_new, energy


@dataclasses.dataclass(frozen=True)
class Liquid(Material):
    """Liquid of density ``rho0`` and sound speed ``c``: the c -> inf limit of MPS-AS.

    The pressure equation for ``p = P/rho0`` is
    ``(lap - 1/(c^2 dt^2)) p = div u*/dt - p*/(c^2 dt^2) - gamma_r (n - n0)/(n0 dt^2)``
    (C-CUP form, Yabe & Wang 1991, with the mixed source of Tanaka & Masunaga 2010). Negative
    pressures are clipped to 0 after the solve, and the projection uses the stabilised gradient.

    Attributes:
      clip_negative: clip ``p < 0`` after the solve (standard MPS practice).
    """

    clip_negative: bool = True
    stabilised_gradient = True

    def density(self, ctx):
        return jnp.full(ctx.n.shape, ctx.params.rest_density, ctx.n.dtype)

    def specific_pressure(self, ctx):
        return ctx.state.pressure / ctx.params.rest_density

    def update_density(self, ctx, u_new):
        return ctx.rho

    def kappa(self, ctx, p_star):
        return jnp.full(p_star.shape, 1.0, p_star.dtype) / (ctx.dt * ctx.params.sound_speed) ** 2

    def pressure_source(self, ctx):
        """``gamma_r (n* - n0)/(n0 dt^2)`` with ``n*`` the number density at the predicted
        positions ``x* = x^n + dt u*`` (evaluated on the same pair table)."""
        c = ctx.config
        _, r2 = ctx.pairs.advanced(ctx.u_star, ctx.dt)
        w_star = jnp.where(ctx.pairs.valid, weight(r2, c.re_density * c.l0), 0.0)
        n_star = jnp.sum(w_star, -1)
        return ctx.params.relaxation * (n_star - c.n0) / (c.n0 * ctx.dt**2)

    def signal_speed(self, state, params):
        return jnp.zeros_like(state.density)

    def admissible(self, ctx, p_new):
        """The pressure used in the correction: negative values clipped to 0 if asked."""
        return jnp.maximum(p_new, 0.0) if self.clip_negative else p_new

    def finish(self, ctx, p_new, rho_new):
        return ctx.params.rest_density * p_new, jnp.zeros_like(p_new)


@dataclasses.dataclass(frozen=True)
class Gravity(Effect):
    """Body force ``a = g`` (``Params.gravity``, shape ``(d,)``)."""

    def acceleration(self, ctx):
        g = jnp.asarray(ctx.params.gravity, ctx.state.velocity.dtype)
        return jnp.broadcast_to(g, ctx.state.velocity.shape)


@dataclasses.dataclass(frozen=True)
class Viscosity(Effect):
    """Viscous term ``nu lap u`` with the MPS Laplacian (``Params.viscosity`` is ``nu``).

    Fixed wall particles (velocity 0) give a no-slip wall.
    """

    def acceleration(self, ctx):
        c = ctx.config
        lap = ops.laplacian(ctx.pairs, ctx.w_l, ctx.state.velocity, c.n0_laplacian, c.lam)
        return ctx.params.viscosity * lap


def _pair_factor(ctx):
    """``2 m_j/(m_i+m_j)``: makes pairwise terms momentum-conserving for unequal masses."""
    m = ctx.state.mass
    mj = ctx.pairs.gather(m)
    return 2.0 * mj / (m[:, None] + mj)


@dataclasses.dataclass(frozen=True)
class ArtificialViscosity(Effect):
    """Monaghan (1992) artificial viscosity in MPS gradient form.

    ``q_ij = -alpha cbar mu_ij + beta mu_ij^2`` for approaching pairs (``u_ij . r_ij < 0``), with
    ``mu_ij = h u_ij . r_ij / (r_ij^2 + 0.01 h^2)``, ``h = smoothing * l0`` and ``cbar`` the mean
    sound speed. It acts as a pairwise repulsion
    ``a_i = -(d/n0) sum_j f_ij q_ij (x_j - x_i) w_ij / r_ij^2`` with ``f_ij = 2 m_j/(m_i+m_j)``,
    and heats by ``de_i/dt = (d/(2 n0)) sum_j f_ij q_ij (-(u_ij . x_ij)) w_ij / r_ij^2``, so the
    total energy of the pair is conserved exactly. ``alpha`` and ``beta`` are traced params.
    """

    smoothing: float = 1.0

    def _q(self, ctx):
        st, pr = ctx.state, ctx.params
        h = self.smoothing * ctx.config.l0
        uij = st.velocity[:, None, :] - ctx.pairs.gather(st.velocity)  # u_i - u_j
        xij = -ctx.pairs.rij  # x_i - x_j
        ux = jnp.sum(uij * xij, -1)
        mu = h * ux / (ctx.pairs.r2 + 0.01 * h * h)
        c = ctx.sound_speed
        cbar = 0.5 * (c[:, None] + ctx.pairs.gather(c))
        q = jnp.where(ux < 0, -pr.av_alpha * cbar * mu + pr.av_beta * mu * mu, 0.0)
        pos = ctx.w_g > 0
        coef = jnp.where(pos, ctx.w_g / jnp.where(pos, ctx.pairs.r2, 1.0), 0.0)
        return q * _pair_factor(ctx) * coef, ux

    def acceleration(self, ctx):
        qc, _ = self._q(ctx)
        d = ctx.config.dim
        return -(d / ctx.config.n0) * jnp.einsum("nk,nkd->nd", qc, ctx.pairs.rij)

    def heating(self, ctx):
        qc, ux = self._q(ctx)
        d = ctx.config.dim
        return (d / (2 * ctx.config.n0)) * jnp.sum(qc * (-ux), -1)


@dataclasses.dataclass(frozen=True)
class HeatConduction(Effect):
    """Fourier conduction ``rho de/dt = div(kappa grad T)`` with ``T = e/c_v``, constant kappa.

    Discretised with the MPS Laplacian: ``de_i/dt = kappa/(rho_i c_v) <lap e>_i``.
    """

    def heating(self, ctx):
        c = ctx.config
        lap = ops.laplacian(ctx.pairs, ctx.w_l, ctx.state.energy, c.n0_laplacian, c.lam)
        return ctx.params.conductivity / (ctx.rho * ctx.params.heat_capacity) * lap


@dataclasses.dataclass(frozen=True)
class FreeSurface(Effect):
    """Free-surface particles get Dirichlet ``p = 0`` (Koshizuka & Oka 1996).

    A fluid or wall particle is on the surface when ``n_i < beta n0``, or when it has fewer than
    ``count_ratio * N0`` neighbours within ``re`` (``N0`` the lattice count); METHOD.md section 5.
    """

    beta: float = 0.97
    count_ratio: float = 0.85

    def dirichlet(self, ctx):
        from .kernel import lattice_constants

        c = ctx.config
        n_count0 = lattice_constants(c.dim, c.re_density)[2]
        count = jnp.sum(ctx.w_n > 0, axis=-1)
        low_n = ctx.n < self.beta * c.n0
        low_count = count < self.count_ratio * n_count0
        return (low_n | low_count) & (ctx.state.kind != DUMMY)


@dataclasses.dataclass(frozen=True)
class Walls(Effect):
    """Fixed wall (``WALL``) and dummy (``DUMMY``) particles.

    Wall particles take part in the pressure solve; dummies only fill the number density. Neither
    moves. Without this effect every particle must be ``FLUID``.
    """


@dataclasses.dataclass(frozen=True)
class Collisions(Effect):
    """Anti-clustering collision model (Koshizuka's MPS code; METHOD.md section 5).

    Pairs closer than ``distance * l0`` that approach each other exchange the impulse
    ``du_i = -(1 + e) m_j/(m_i + m_j) (u_ij . n) n`` (``e = Params.restitution``; fixed particles
    have infinite mass). Distances are evaluated at the end-of-step positions ``x + dt u``.
    """

    distance: float = 0.5

    def after_correction(self, ctx, u):
        pairs = ctx.pairs
        u_j = pairs.gather(u)
        rij, r2 = pairs.advanced(u, ctx.dt)  # x_j - x_i at the end of the step
        dc = self.distance * ctx.config.l0
        close = pairs.valid & (r2 < dc * dc) & (r2 > 0)
        inv_r = jnp.where(close, 1.0 / jnp.sqrt(jnp.where(close, r2, 1.0)), 0.0)
        nrm = rij * inv_r[..., None]
        approach = jnp.sum((u[:, None, :] - u_j) * nrm, -1)  # > 0: i moves towards j
        hit = close & (approach > 0)
        m = ctx.state.mass
        mj = pairs.gather(m)
        fixed_j = pairs.gather(ctx.fixed)
        share = jnp.where(fixed_j, 1.0, mj / (m[:, None] + mj))
        du = -(1.0 + ctx.params.restitution) * share * jnp.where(hit, approach, 0.0)
        du = jnp.sum(du[..., None] * nrm, axis=1)
        return u + jnp.where(ctx.moving[:, None], du, 0.0)


def available_effects() -> dict:
    """Name -> class of every effect a scene may list."""
    return {
        c.__name__: c
        for c in (
            IdealGas,
            Liquid,
            Gravity,
            Viscosity,
            ArtificialViscosity,
            HeatConduction,
            FreeSurface,
            Walls,
            Collisions,
        )
    }
