"""Physics terms a scene is composed of.

Each effect is a frozen (hashable) dataclass; its fields are *static* options, and the values a
user may differentiate come from :class:`mpsas_jax.state.Params`. The step
(:mod:`mpsas_jax.step`) calls the hooks of exactly the effects in ``Config.effects``, so the code
of an absent effect is never traced. Hooks that an effect does not override contribute nothing.

Hooks (``ctx`` is the per-step :class:`mpsas_jax.step.Context`):

* ``acceleration(ctx)``: explicit term of the prediction ``u* = u^n + dt a``, ``(N, d)``.
* ``heating(ctx)``: specific heating rate ``de/dt`` (gas), ``(N,)``, evaluated after the
  correction (``ctx.u_mid`` is the mid-step velocity, so pairwise work terms conserve energy).
* ``pressure_source(ctx)``: extra right-hand side of the pressure equation, ``(N,)``.
* ``dirichlet(ctx)``: particles held at ``p = 0`` (free surface), ``(N,)`` bool.
* ``after_correction(ctx, u)``: velocity fix after the projection (collisions), ``(N, d)``.
* ``update_state(ctx, new)``: advance fields the effect owns (the switch's ``alpha``).
* ``max_dt(config, state, params)``: a step bound the effect needs (explicit diffusion).

Materials (exactly one per scene) also give the density, the MPS-AS pressure variable
``p = P/rho``, the compressibility diagonal ``kappa`` and the explicit signal speed for the CFL
limit.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from . import operators as ops
from .kernel import lattice_constants, weight
from .state import DUMMY, FLUID

__all__ = [
    "Effect",
    "Material",
    "IdealGas",
    "Liquid",
    "Gravity",
    "Viscosity",
    "ArtificialViscosity",
    "ArtificialConductivity",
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


@dataclasses.dataclass(frozen=True)
class IdealGas(Material):
    """Ideal gas ``P = (gamma - 1) rho e`` (Arai & Koshizuka, MPS-AS), in conservative form.

    Density follows the particles by the continuity equation ``D rho/Dt = -rho div u``
    (``rho^{n+1} = rho^n exp(-dt <div u^{n+1}>)``, positive by construction); the per-particle
    volume ``V_i = m_i/rho_i`` enters every operator as the factor ``v_j = V_j/l0^d`` on the
    neighbour's weight (``w^v_ij = w_ij v_j``), so that a contact (a density jump at uniform
    pressure, hence at smooth volume) carries no spurious force.

    The MPS-AS split of the pressure force ``-(1/rho) grad P = -grad p - (p/rho) grad rho``
    (``p = P/rho = (gamma-1) e``) is kept, with each part in a pairwise form:

    * prediction (explicit): ``-(p/rho) grad rho`` discretised as
      ``F(rho p^n) + <grad p^n>``, where ``F(Pi)_i = -(1/rho_i) <grad Pi>^s_i`` is the symmetric
      (momentum-conserving) pressure force and ``<grad>`` the MPS gradient (both with ``w^v``);
      in the continuum this is exactly ``-(p/rho) grad rho``;
    * pressure equation (implicit, the seed's Helmholtz form):
      ``(lap - kappa) p^{n+1} = div u*/dt - kappa p*``, ``kappa = 1/(dt^2 (gamma-1) p*)``;
    * correction: ``u^{n+1} = u* - dt [F(rho p^n) + <grad p^n>] + dt F(rho p^{n+1})``, i.e. the
      whole step applies ``F(rho^n p^{n+1}) = -grad p^{n+1} - (p^{n+1}/rho) grad rho^n`` in
      conservative form (the implicit ``-grad p`` of the seed's correction, with the explicit
      density part at the new pressure);
    * energy: ``e^{n+1} = e^n - dt p^{n+1} <div u_mid> + dt sum(heating)`` with
      ``u_mid = (u^n + u^{n+1})/2``. The work term uses the divergence that is the adjoint of
      ``F``, so with the pairwise heating terms total energy is conserved to round-off
      (``../shared/METHOD.md`` section 2: strong shocks need a conservative energy update).

    Linearised, the explicit ``grad rho`` part and the implicit ``(gamma-1) p`` part together
    carry sound at ``c^2 = gamma P / rho`` (tests/test_acoustics.py).

    Attributes:
      p_floor: the floor of ``p*`` in ``kappa``, relative to ``max(p*)`` (keeps the operator
        definite).
      e_floor: floor of the specific energy after the update, relative to ``max(e)`` (only a
        near-vacuum cell ever reaches it; it is the one place energy is not conserved).
      answering_walls: fixed particles (the end blocks of a shock tube) take the Shepard
        average of the pressure of the gas within the kernel after every step, at their own
        fixed density and volume (``e_w = P_w/((gamma - 1) rho_w)``), so that a closed end
        answers the gas against it like a mirror. With False they keep their initial state;
        LeBlanc's light gas (P = 1e-10 initially) then heats and pushes against a block still
        at 1e-10 until a particle crosses it.
      continuity: evolve the density by the continuity equation (True, default) or sum it as
        ``rho_i = sum_j m_j w_ij / (n0 l0^d)`` (False). The number density over-counts a 1D
        compression by ``re sum(1/r)/(2 n0)`` (1.42 at ``re = 2.1 l0``), so summation density
        carries sound 14% too fast; it is kept for comparison.
    """

    p_floor: float = 1e-10
    e_floor: float = 1e-12
    continuity: bool = True
    corrected: bool = True
    conservative: bool = True
    radius: float = 3.5
    answering_walls: bool = True
    adaptive: bool = False
    max_radius: float = 4.5
    stabilised_gradient = False
    volume_weighted = True

    @property
    def cutoff_radius(self) -> float:
        return self.max_radius if self.adaptive else self.radius

    def n0(self, dim) -> float:
        """Lattice number density of the gas's kernel (normalises the uncorrected operators)."""
        return lattice_constants(dim, self.radius)[0]

    def pair_weights(self, ctx):
        """The gas's own kernel ``w(r_ij; re)``: ``re = radius l0`` (default 3.5 l0: a gas
        expanded 2.35x along the tube, as behind Sod's rarefaction, keeps a neighbour each side;
        at 2.1 l0 it has none and the corrected operators turn unstable), or with
        ``adaptive=True`` ``re_ij = (re_i + re_j)/2``,
        ``re_i = min(radius (m_i/rho_i)^(1/d), max_radius l0)`` (METHOD.md section 4, ii)."""
        c = ctx.config
        if self.adaptive:
            spacing = (ctx.state.mass / ctx.rho) ** (1.0 / c.dim)
            re_i = jnp.minimum(self.radius * spacing, self.max_radius * c.l0)
            re = 0.5 * (re_i[:, None] + ctx.pairs.gather(re_i))
        else:
            re = self.radius * c.l0
        w = jnp.where(ctx.pairs.valid, weight(ctx.pairs.r2, re), 0.0)
        return w if ctx.include is None else w * ctx.pairs.gather(ctx.include)

    def density(self, ctx):
        if self.continuity:
            return ctx.state.density
        l0d = ctx.config.l0**ctx.config.dim
        return jnp.sum(ctx.w_n * ctx.pairs.gather(ctx.state.mass), -1) / (ctx.config.n0 * l0d)

    def specific_pressure(self, ctx):
        return (ctx.params.gamma - 1.0) * ctx.state.energy

    @staticmethod
    def _geometry(ctx):
        """The gas's gradient geometry (volume-weighted weights, central scales), once a step."""
        return ctx.cached(
            "gas_geometry",
            lambda: ops.gradient_geometry(ctx.pairs, ctx.w_v, ctx.n0_w, scale=ctx.scale),
        )

    def _force(self, ctx, big_p):
        """``F(Pi)_i = -(1/rho_i) (d/n0) sum_j v_j (Pi_i + Pi_j) r_ij w_ij / r_ij^2``."""
        g = self._geometry(ctx)
        if self.conservative:
            sg = ops.symmetric_gradient_from_geometry(ctx.pairs, g, big_p)
        else:
            sg = ops.gradient_from_geometry(ctx.pairs, g, big_p)
        return -sg / ctx.rho[:, None]

    def acceleration(self, ctx):
        grad_p = ops.gradient_from_geometry(ctx.pairs, self._geometry(ctx), ctx.p)
        force = self._force(ctx, ctx.rho * ctx.p)
        ctx.pressure_force = force  # the whole -grad P/rho at t^n, for the force step limit
        return force + grad_p

    def kappa(self, ctx, p_star):
        floor = self.p_floor * jnp.max(p_star)
        return 1.0 / (ctx.dt**2 * (ctx.params.gamma - 1.0) * jnp.maximum(p_star, floor))

    def divergence(self, ctx, u):
        # the same field is asked for more than once a step (u^{n+1}: the continuity density
        # and the viscosity switch); the memo keeps u itself, so its id cannot be reused
        key = ("gas_divergence", id(u))
        hit = ctx.memo.get(key)
        if hit is None or hit[0] is not u:
            hit = (u, ops.divergence_from_geometry(ctx.pairs, self._geometry(ctx), u))
            ctx.memo[key] = hit
        return hit[1]

    def signal_speed(self, state, params):
        rho = jnp.maximum(state.density, jnp.finfo(state.density.dtype).tiny)
        return jnp.sqrt(jnp.maximum(params.gamma * state.pressure / rho, 0.0))

    def admissible(self, ctx, p_new):
        """The pressure used in the correction: ``p >= 0``."""
        return jnp.maximum(p_new, 0.0)

    def correct(self, ctx, u_star, p_new):
        explicit = ctx.accelerations[self]
        return u_star + ctx.dt * (self._force(ctx, ctx.rho * p_new) - explicit)

    def finish(self, ctx, p_new, u_new, heat):
        st, dt = ctx.state, ctx.dt
        u_mid = 0.5 * (st.velocity + u_new)
        de = -p_new * self.divergence(ctx, u_mid) + heat
        floor = self.e_floor * jnp.max(st.energy)
        energy = jnp.where(ctx.moving, jnp.maximum(st.energy + dt * de, floor), st.energy)
        if self.continuity:
            div = self.divergence(ctx, u_new)
            rho = jnp.where(ctx.moving, ctx.rho * jnp.exp(-dt * div), ctx.rho)
        else:
            rho = ctx.rho
        gm1 = ctx.params.gamma - 1.0
        if self.answering_walls:
            energy = self._wall_energy(ctx, rho, energy)
        return rho, gm1 * rho * energy, energy

    def _wall_energy(self, ctx, rho, energy):
        """Fixed (wall) particles take the Shepard average of the gas pressure around them,
        ``P_w = sum_f w_wf P_f / sum_f w_wf`` over moving neighbours ``f`` (the gas's own kernel),
        at their own (fixed) density and volume: ``e_w = P_w / ((gamma - 1) rho_w)``. A wall out
        of reach of the gas keeps its state."""
        gm1 = ctx.params.gamma - 1.0
        w = ctx.w_r * ctx.pairs.gather(ctx.moving.astype(rho.dtype))
        big_p = gm1 * rho * energy
        den = jnp.sum(w, -1)
        ok = ctx.fixed & (den > 0)
        p_w = jnp.sum(w * ctx.pairs.gather(big_p), -1) / jnp.where(ok, den, 1.0)
        return jnp.where(ok, p_w / (gm1 * rho), energy)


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

    def finish(self, ctx, p_new, u_new, heat):
        return ctx.rho, ctx.params.rest_density * p_new, jnp.zeros_like(p_new)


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

    def max_dt(self, config, state, params):
        """Explicit diffusion limit ``dt <= viscous_number l0^2 / nu``."""
        return ops.step_bound(config.viscous_number * config.l0**2, params.viscosity)


def _pair_geometry(ctx):
    """``s_ij r_ij`` ``(N, K, d)`` with ``s_ij = d/n0`` or, for corrected materials,
    ``(s_i + s_j)/2`` (symmetric in ``ij``, so pair forces and fluxes stay antisymmetric)."""
    return ctx.cached("pair_geometry", lambda: _pair_geometry_of(ctx))


def _pair_geometry_of(ctx):
    if ctx.scale is None:
        return (ctx.config.dim / ctx.n0_w) * ctx.pairs.rij
    s_ij = 0.5 * (ctx.scale[0] + ctx.scale[1])
    return s_ij[..., None] * ctx.pairs.rij


def _pair_factor(ctx):
    """Neighbour factor ``f_ij`` of the pairwise terms, symmetric in ``m_i f_ij``, so that the
    terms conserve momentum:

    * volume-weighted materials (the gas): ``f_ij = m_j / (rho_bar_ij l0^d)`` with
      ``rho_bar_ij = (rho_i + rho_j)/2``, SPH's ``m_j/rho_bar_ij`` (Monaghan 1992) in units of
      the lattice volume: a neighbour counts by its volume, so gas compressed to a quarter of
      its spacing does not count four times (it did with the mass-only factor below: behind a
      strong shock reflected from a closed end, the crowded gas out-voted the end block and
      its artificial viscosity drove the first gas particle into the block);
    * otherwise ``f_ij = 2 m_j/(m_i + m_j)``.

    Both are 1 between equal particles at the lattice density.
    """
    return ctx.cached("pair_factor", lambda: _pair_factor_of(ctx))


def _pair_factor_of(ctx):
    m = ctx.state.mass
    mj = ctx.pairs.gather(m)
    if ctx.volume is not None:
        rho_bar = 0.5 * (ctx.rho[:, None] + ctx.pairs.gather(ctx.rho))
        return mj / (rho_bar * ctx.config.l0**ctx.config.dim)
    return 2.0 * mj / (m[:, None] + mj)


@dataclasses.dataclass(frozen=True)
class ArtificialViscosity(Effect):
    """Monaghan (1992) artificial viscosity in MPS gradient form, with the Morris & Monaghan
    (1997) switch.

    ``q_ij = -alpha_ij cbar mu_ij + beta_ij mu_ij^2`` for approaching pairs
    (``u_ij . r_ij < 0``), with ``mu_ij = h u_ij . r_ij / (r_ij^2 + 0.01 h^2)``,
    ``h = smoothing * l0`` and ``cbar`` the mean sound speed. It acts as the pairwise repulsion
    ``a_i = -(d/n0) sum_j f_ij q_ij (x_j - x_i) w_ij / r_ij^2`` with ``f_ij`` the volume (gas) or
    mass pair factor of ``_pair_factor`` (antisymmetric in ``m_i a_i``), and heats by
    ``de_i/dt = (d/(2 n0)) sum_j f_ij q_ij (u_i - u_j)_mid . (x_j - x_i) w_ij / r_ij^2`` with the
    mid-step velocities, so that the kinetic energy it removes is the heat it adds, exactly.

    Switch (``switch=True``): each particle carries ``alpha_i`` (``State.alpha``), with
    ``D alpha/Dt = -(alpha - alpha_min)/tau + max(-div u, 0) (alpha_max - alpha)``,
    ``tau = h/(decay c_i)``, integrated implicitly (unconditionally stable);
    ``alpha_ij = (alpha_i + alpha_j)/2`` and ``beta_ij = beta alpha_ij/alpha_max``. Params:
    ``av_alpha`` (``alpha_max``, or the constant ``alpha`` without switch), ``av_beta``,
    ``av_alpha_min``, ``av_decay``; all traced.
    """

    smoothing: float = 1.0
    switch: bool = True

    def _coefficients(self, ctx):
        pr = ctx.params
        if not self.switch:
            return pr.av_alpha, pr.av_beta
        a = jnp.clip(ctx.state.alpha, pr.av_alpha_min, pr.av_alpha)
        a_ij = 0.5 * (a[:, None] + ctx.pairs.gather(a))
        return a_ij, pr.av_beta * a_ij / pr.av_alpha

    def _q(self, ctx):
        """``(f_ij q_ij w_ij / r_ij^2, s_ij r_ij)``, once a step (force and heating share it)."""
        return ctx.cached(("av_q", self), lambda: self._q_of(ctx))

    def _q_of(self, ctx):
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
        pos = w > 0
        coef = jnp.where(pos, w / jnp.where(pos, ctx.pairs.r2, 1.0), 0.0)
        qc = q * _pair_factor(ctx) * coef
        return qc, _pair_geometry(ctx)

    def acceleration(self, ctx):
        qc, g = self._q(ctx)
        return -jnp.einsum("nk,nkd->nd", qc, g)

    def heating(self, ctx):
        qc, g = self._q(ctx)
        vij = ctx.u_mid[:, None, :] - ctx.pairs.gather(ctx.u_mid)  # (u_i - u_j)_mid
        return 0.5 * jnp.sum(qc * jnp.sum(vij * g, -1), -1)

    def update_state(self, ctx, new):
        if not self.switch:
            return new
        pr, dt = ctx.params, ctx.dt
        h = self.smoothing * ctx.config.l0
        div = ctx.config.material.divergence(ctx, new.velocity)
        source = jnp.maximum(-div, 0.0)
        inv_tau = pr.av_decay * ctx.sound_speed / h
        a = ctx.state.alpha
        a_new = (a + dt * (pr.av_alpha_min * inv_tau + source * pr.av_alpha)) / (
            1.0 + dt * (inv_tau + source)
        )
        return new.replace(alpha=jnp.where(ctx.moving, a_new, a))


@dataclasses.dataclass(frozen=True)
class ArtificialConductivity(Effect):
    """Price (2008) artificial conductivity: smooths the specific energy where the pressure jumps.

    ``de_i/dt = sum_j f_ij (alpha_u/2) v_ij (e_j - e_i) (rhat_ij . g_ij) w_ij / r_ij^2`` with the
    signal speed ``v_ij = sqrt(|P_i - P_j| / rhobar_ij)``, ``g_ij`` the (symmetric) gradient
    geometry of :class:`ArtificialViscosity` and the same ``f_ij``. It removes the
    start-up energy spike ("wall heating", the pressure blip) that a sharp initial contact leaves;
    ``v_ij`` vanishes where the pressure is continuous, so a settled contact is not smeared.
    Conservative: ``m_i de_i/dt`` is a sum of pair-antisymmetric fluxes. ``alpha_u`` is the
    traced ``Params.av_conductivity``.
    """

    def heating(self, ctx):
        st, pairs = ctx.state, ctx.pairs
        w = ctx.w_g if ctx.w_r is None else ctx.w_r
        g = _pair_geometry(ctx)
        pos = w > 0
        r2 = jnp.where(pos, pairs.r2, 1.0)
        rhat_g = jnp.sum(pairs.rij * g, -1) / jnp.sqrt(r2)
        big_p = ctx.rho * ctx.p
        rho_bar = 0.5 * (ctx.rho[:, None] + pairs.gather(ctx.rho))
        dp = jnp.abs(big_p[:, None] - pairs.gather(big_p))
        v = jnp.sqrt(jnp.where(dp > 0, dp, 1.0) / rho_bar) * (dp > 0)
        de = pairs.gather(st.energy) - st.energy[:, None]
        coef = jnp.where(pos, w / r2, 0.0) * _pair_factor(ctx)
        return 0.5 * ctx.params.av_conductivity * jnp.sum(coef * v * de * rhat_g, -1)


@dataclasses.dataclass(frozen=True)
class HeatConduction(Effect):
    """Fourier conduction ``rho c_v DT/Dt = div(kappa grad T)``, ``T = e/c_v``, constant kappa.

    Discretised with the volume-weighted MPS Laplacian,
    ``de_i/dt = kappa/(rho_i c_v) (2d/(lambda n0)) sum_j v_j (e_j - e_i) w_ij``; since
    ``m_i de_i/dt`` is then a sum of pairwise-antisymmetric fluxes (``V_i V_j`` symmetric), the
    heat is conserved exactly. Explicit in time: ``dt <= viscous_number l0^2 / chi_max`` with
    ``chi = kappa/(rho c_v)``.
    """

    def heating(self, ctx):
        c = ctx.config
        w = ctx.w_l * ctx.pairs.gather(ctx.volume)
        lap = ops.laplacian(ctx.pairs, w, ctx.state.energy, c.n0_laplacian, c.lam)
        return ctx.params.conductivity / (ctx.rho * ctx.params.heat_capacity) * lap

    def max_dt(self, config, state, params):
        rho = jnp.min(jnp.where(state.kind == FLUID, state.density, jnp.inf))
        chi = params.conductivity / (rho * params.heat_capacity)
        return ops.step_bound(config.viscous_number * config.l0**2, chi)


@dataclasses.dataclass(frozen=True)
class FreeSurface(Effect):
    """Free-surface particles get Dirichlet ``p = 0`` (Koshizuka & Oka 1996).

    A fluid or wall particle is on the surface when ``n_i < beta n0``, or when it has fewer than
    ``count_ratio * N0`` neighbours within ``re`` (``N0`` the lattice count); METHOD.md section 5.
    """

    beta: float = 0.97
    count_ratio: float = 0.85

    def flags(self, config, w_n, kind):
        """``(N,)`` bool surface mask from the density-radius weights ``w_n`` ``(N, K)``."""
        n_count0 = lattice_constants(config.dim, config.re_density, config.hexagonal)[2]
        low_n = jnp.sum(w_n, axis=-1) < self.beta * config.n0
        low_count = jnp.sum(w_n > 0, axis=-1) < self.count_ratio * n_count0
        return (low_n | low_count) & (kind != DUMMY)

    def dirichlet(self, ctx):
        return self.flags(ctx.config, ctx.w_n, ctx.state.kind)


def _gravity(ctx, dtype):
    """``g`` ``(d,)`` if the scene has :class:`Gravity`, else zeros."""
    if ctx.config.has(Gravity):
        return jnp.asarray(ctx.params.gravity, dtype)
    return jnp.zeros(ctx.state.velocity.shape[-1], dtype)


@dataclasses.dataclass(frozen=True)
class Walls(Effect):
    """Fixed wall (``WALL``) and dummy (``DUMMY``) particles.

    Wall particles take part in the pressure solve; dummies only fill the number density. Neither
    moves. Without this effect every particle must be ``FLUID``. A wall's row couples it to the
    fluid only (no wall-wall edges), so walls do not conduct pressure among themselves.

    Attributes:
      neumann: the wall rows impose the no-penetration condition of the projection,
        ``dp/dn = (u*/dt) . n`` at a resting wall (``p = P/rho``), instead of the fluid's own
        pressure equation. Each wall row reads

            sum_f c_wf (p_w - p_f) + kappa_w p_w = kappa_w p*_w
                + sum_f c_wf [g . (x_w - x_f) + ((u*_f/dt - g) . n_w)((x_w - x_f) . n_w)]

        (``c`` the Laplacian couplings to the wall's fluid neighbours ``f``, ``n_w`` the wall's
        normal into the fluid), so that, solved together with the fluid rows, ``p_w`` is the
        coupling-weighted average of the fluid's pressure carried into the wall: along the
        hydrostatic gradient (exact, in every direction: a resting liquid is in balance at
        corners too) plus, along the normal only, the part of ``u*/dt`` beyond gravity that the
        wall must stop (an impact). This is the wall pressure of Adami, Hu & Adams (2012),
        ``p_w = sum_f W_wf (p_f + (g - a_w) . (x_w - x_f)) / sum_f W_wf``, made implicit (the
        wall answers the same step's fluid pressure; the matrix stays symmetric) and with the
        projection's ``u*/dt`` in place of the wall acceleration. Only the normal component of
        the dynamic part enters: its tangential part would turn a flow along the floor into a
        pressure jump between neighbouring wall particles (``u dx/dt``, many ``rho g l0``) that
        launched the surge off the floor (a one-off dam-break run: a particle left the box at
        ``T = 4.7``). Since the wall rows carry the boundary condition, the walls are left out
        of the fluid's divergence (their zero velocity would add the wall flux a second time:
        the resting tank's pressure gradient then came out 1.47 ``rho g``, one-off), and a wall
        couples only to wet fluid (not to free-surface particles, whose ``p = 0`` would pull the
        wall below the hydrostatic value near the surface). ``n_w`` is the normalised
        ``-sum_j w_ij (x_j - x_w)`` over the wall's fixed neighbours (walls and dummies), a
        property of the wall's shape only.

        With ``neumann=False`` a wall row is the fluid's equation (its ``div u*`` and sources),
        which gives the deeper wall layers, with only a few fluid neighbours, far too low a
        pressure (measured on the square-lattice resting tank at 10 particles over the depth:
        9.4 and 9.2 ``rho g l0`` in the second and third layers below the floor against 11.5 and
        12.5 hydrostatic, a one-off diagnosis), so the fluid at the floor and in the corners is
        pulled into the wall (23% of g at the corners). The shock tube's end blocks use it
        (default ``False``).
    """

    neumann: bool = False

    def couple(self, ctx, coupling, dirichlet):
        """Pressure-equation couplings ``(N, K)`` with the wall rules applied: no wall-wall
        edges, and (``neumann``) wall-fluid edges to wet fluid only."""
        moving = ctx.moving.astype(coupling.dtype)
        coupling = coupling * jnp.maximum(moving[:, None], ctx.pairs.gather(moving))
        if not self.neumann:
            return coupling
        wet = (ctx.moving & ~dirichlet).astype(coupling.dtype)
        keep = jnp.where(
            ctx.fixed[:, None],
            ctx.pairs.gather(wet),
            jnp.where(ctx.pairs.gather(ctx.fixed), wet[:, None], 1.0),
        )
        return coupling * keep

    def divergence(self, ctx, u):
        """The pressure equation's ``div u*``: the material's, without the walls if ``neumann``."""
        material = ctx.config.material
        if not self.neumann:
            return material.divergence(ctx, u)
        fluid_only = ctx.w_g * ctx.pairs.gather(ctx.moving.astype(ctx.w_g.dtype))
        return material.divergence(dataclasses.replace(ctx, w_g=fluid_only), u)

    def normals(self, ctx):
        """Unit normal ``(N, d)`` of every particle's fixed surroundings, pointing away from the
        fixed neighbours (into the fluid, for a wall particle)."""
        fixed_j = ctx.pairs.gather(ctx.fixed.astype(ctx.w_n.dtype))
        wf = ctx.w_n * fixed_j
        nw = -jnp.einsum("nk,nkd->nd", wf, ctx.pairs.rij)
        # a particle deep in a wall has fixed neighbours all round: its sum cancels to
        # round-off, and the direction of that remainder is noise (it changed with the
        # summation order between two compilations of the same step). Such a particle has no
        # normal (0), so its row carries the hydrostatic head only.
        scale = jnp.sum(wf * jnp.sqrt(ctx.pairs.r2), -1)
        has_normal = ops.safe_norm(nw) > 1e-6 * scale
        return jnp.where(has_normal[:, None], ops.unit(nw), 0.0)

    def wall_rows(self, ctx, coupling, kappa, p_star):
        """Right-hand side of the wall rows (``None``: the fluid's equation, ``neumann=False``)."""
        if not self.neumann:
            return None
        pairs = ctx.pairs
        g = _gravity(ctx, coupling.dtype)
        nw = self.normals(ctx)
        # x_w - x_f = -rij for wall row w and fluid neighbour f
        hydro = -jnp.einsum("nkd,d->nk", pairs.rij, g)
        extra = jnp.einsum("nkd,nd->nk", pairs.gather(ctx.u_star) / ctx.dt - g, nw)
        normal_gap = -jnp.einsum("nkd,nd->nk", pairs.rij, nw)
        head = jnp.sum(coupling * (hydro + extra * normal_gap), -1)
        return kappa * p_star + head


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
            ArtificialConductivity,
            HeatConduction,
            FreeSurface,
            Walls,
            Collisions,
        )
    }
