"""Materials: the equation of state and the compressibility term (exactly one per scene)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import jax.numpy as jnp
import numpy as np

from .. import operators as ops
from ..kernel import MPSWeight, compression_response, weight
from .base import Material

__all__ = ["IdealGas", "Liquid"]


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
      (strong shocks need a conservative energy update; ``docs/method.md``).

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
      kernel: the weight of the gas's own operators, ``w(r; re)`` with ``re = radius l0``:
        :class:`~mpsas_jax.kernel.MPSWeight` (``re/r - 1``, default) or
        :class:`~mpsas_jax.kernel.WendlandWeight` (smooth, zero at ``r = 0``; with
        ``radius=3.0`` Sod's L1(rho) is 0.0090 / 0.0055 / 0.0035 at 100 / 200 / 400 particles
        along the tube against 0.0112 / 0.0102 / 0.0083, but LeBlanc's light gas then runs
        through the closed end: ``experiments/gas_kernels.json``). The pressure equation's
        Laplacian keeps the MPS weight of ``Config.re_laplacian``.
      continuity: evolve the density by the continuity equation (True, default) or sum it as
        ``rho_i = sum_j m_j w_ij / (n0 l0^d)`` (False). The number density over-counts a 1D
        compression by ``re sum(1/r)/(2 n0)`` (1.42 at ``re = 2.1 l0``), so summation density
        carries sound 14% too fast; it is kept for comparison.
      count_above: where the pressures within the kernel span more than this factor (a strong
        shock; Sod's is 3) and the particle is compressing, its density follows the kernel
        count instead of the continuity equation (0, default: never; see
        :meth:`counted_density`). With the Wendland weight at 3.0 l0 and ``count_above=20``
        Toro 3's L1(rho) falls with resolution (0.61 / 0.36 / 0.21 at 50 / 100 / 200
        particles) where without the count it grows (0.39 / 0.46 / 0.62).
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType({"gamma": 1.4})
    #: the Helmholtz diagonal ``1/(dt^2 (gamma-1) p*)`` dominates the gas's pressure system:
    #: Jacobi-preconditioned CG converges in 2-3 iterations at every size, multigrid needs 4-5
    #: and each costs more (``experiments/benchmark.json``), so ``Automatic`` keeps Jacobi
    multigrid_pays: ClassVar[bool] = False

    p_floor: float = 1e-10
    e_floor: float = 1e-12
    continuity: bool = True
    corrected: bool = True
    conservative: bool = True
    radius: float = 3.5
    answering_walls: bool = True
    adaptive: bool = False
    max_radius: float = 4.5
    kernel: Any = MPSWeight()
    count_above: float = 0.0
    stabilised_gradient = False
    volume_weighted = True

    def __post_init__(self):
        if not (self.count_above == 0 or self.count_above > 1):
            raise ValueError(
                f"IdealGas's count_above is a pressure ratio above 1 (e.g. 20), or 0 to keep "
                f"the continuity density everywhere; got {self.count_above!r}"
            )

    @property
    def cutoff_radius(self) -> float:
        return self.max_radius if self.adaptive else self.radius

    def n0(self, dim) -> float:
        """Lattice number density of the gas's kernel (normalises the uncorrected operators)."""
        return self.kernel.lattice_sum(dim, self.radius)

    def pair_weights(self, ctx):
        """The gas's own kernel ``w(r_ij; re)``: ``re = radius l0`` (default 3.5 l0: a gas
        expanded 2.35x along the tube, as behind Sod's rarefaction, keeps a neighbour each side;
        at 2.1 l0 it has none and the corrected operators turn unstable), or with
        ``adaptive=True`` ``re_ij = (re_i + re_j)/2``,
        ``re_i = min(radius (m_i/rho_i)^(1/d), max_radius l0)`` (``docs/method.md``)."""
        c = ctx.config
        if self.adaptive:
            spacing = (ctx.state.mass / ctx.rho) ** (1.0 / c.dim)
            re_i = jnp.minimum(self.radius * spacing, self.max_radius * c.l0)
            re = 0.5 * (re_i[:, None] + ctx.pairs.gather(re_i))
        else:
            re = self.radius * c.l0
        w = jnp.where(ctx.pairs.valid, self.kernel(ctx.pairs.r2, re), 0.0)
        return w if ctx.include is None else w * ctx.pairs.gather(ctx.include)

    def density(self, ctx):
        if self.continuity:
            return ctx.state.density
        l0d = ctx.config.l0**ctx.config.dim
        return jnp.sum(ctx.w_n * ctx.pairs.gather(ctx.state.mass), axis=1) / (ctx.config.n0 * l0d)

    def specific_pressure(self, ctx):
        return (ctx.params.gamma - 1.0) * ctx.state.energy

    def geometry(self, ctx, include=None):
        """The gas's operator geometry: its own volume-weighted weights ``w_v`` over its
        lattice density, with the central scales (``ctx.geometry``)."""
        w = ctx.w_v if include is None else ctx.w_v * ctx.pairs.gather(include)
        return ops.PairGeometry.of(ctx.pairs, w, ctx.n0_w, scale=ctx.scale)

    def _force(self, ctx, big_p):
        """``F(Pi)_i = -(1/rho_i) (d/n0) sum_j v_j (Pi_i + Pi_j) r_ij w_ij / r_ij^2``."""
        if self.conservative:
            sg = ctx.geometry.symmetric_gradient(big_p)
        else:
            sg = ctx.geometry.gradient(big_p)
        return -sg / ctx.rho[:, None]

    def prepare(self, ctx):
        """The explicit parts at ``t^n``: ``(F(rho p^n), <grad p^n>)``."""
        return self._force(ctx, ctx.rho * ctx.p), ctx.geometry.gradient(ctx.p)

    def acceleration(self, ctx):
        force, grad_p = ctx.prepared[self]
        return force + grad_p

    def limited_acceleration(self, ctx, a):
        """``a`` plus the whole pressure force ``-grad P/rho = F(rho p^n)`` at ``t^n``."""
        return a + ctx.prepared[self][0]

    def kappa(self, ctx, p_star):
        floor = self.p_floor * jnp.max(p_star)
        return 1.0 / (ctx.dt**2 * (ctx.params.gamma - 1.0) * jnp.maximum(p_star, floor))

    def signal_speed(self, state, params):
        rho = jnp.maximum(state.density, jnp.finfo(state.density.dtype).tiny)
        return jnp.sqrt(jnp.maximum(params.gamma * state.pressure / rho, 0.0))

    def admissible(self, ctx, p_new):
        """The pressure used in the correction: ``p >= 0``."""
        return jnp.maximum(p_new, 0.0)

    def correct(self, ctx, u_star, p_new):
        explicit = self.acceleration(ctx)
        return u_star + ctx.dt * (self._force(ctx, ctx.rho * p_new) - explicit)

    def finish(self, ctx, p_new, heat):
        st, dt = ctx.state, ctx.dt
        de = -p_new * self.divergence(ctx, ctx.u_mid) + heat
        floor = self.e_floor * jnp.max(st.energy)
        energy = jnp.where(ctx.moving, jnp.maximum(st.energy + dt * de, floor), st.energy)
        if self.continuity:
            rho = jnp.where(ctx.moving, ctx.rho * jnp.exp(-dt * ctx.div_u_new), ctx.rho)
            if self.count_above:
                rho = self.counted_density(ctx, rho)
        else:
            rho = ctx.rho
        gm1 = ctx.params.gamma - 1.0
        if self.answering_walls:
            energy = self._wall_energy(ctx, rho, energy)
        return rho, gm1 * rho * energy, energy

    def counted_density(self, ctx, rho):
        """``rho`` where no strong shock is in reach, else ``rho^n N_i(x^{n+1}) / N_i(x^n)``.

        ``N_i = 1 + sum_j W(r_ij / (radius l0))`` with Wendland's C2 kernel
        ``W = (1 - q)^4 (1 + 4q)``, at the positions before and after the step
        (``x^{n+1} = x^n + dt u^{n+1}``, without an effect's ``displacement``: the shift acts
        where the pressure is smooth, the count where it spans a factor ``count_above``). A particle counted through a whole shock gains the
        ratio of the counts on either side, which is the compression when the kernel holds
        the same lattice at both ends: the density then follows the particle spacing. The
        continuity equation integrates the kernel-smoothed divergence along the path instead,
        and behind a strong shock, where the gas is slow, a particle lingers within the
        kernel of the shock's compression and counts it more than once (with the Wendland
        weight Toro 3's shell ends up 10% / 29% too dense at 100 / 200 particles;
        ``docs/limitations.md``). "Strong": the
        largest pressure within the gas kernel over the smallest exceeds ``count_above``;
        "compressing": the count grows. Elsewhere (contacts, rarefactions, smooth flow) the
        continuity density is kept, which holds a contact's density jump sharp.
        """
        pairs = ctx.pairs
        h = self.radius * ctx.config.l0

        def count(r2):
            inside = pairs.valid & (r2 < h * h)
            q = jnp.sqrt(jnp.where(inside, r2, h * h)) / h  # no sqrt(0) in a gradient
            return 1.0 + jnp.sum(jnp.where(inside, (1.0 - q) ** 4 * (1.0 + 4.0 * q), 0.0), axis=1)

        before = count(pairs.r2)
        after = count(pairs.advanced(ctx.u_new, ctx.dt)[1])
        near = pairs.valid & (pairs.r2 < h * h)
        big_p = ctx.state.pressure
        high, low = ops.neighbourhood_range(pairs, near, big_p)
        strong = high > self.count_above * jnp.maximum(low, jnp.finfo(big_p.dtype).tiny)
        counted = ctx.moving & strong & (after > before)
        return jnp.where(counted, ctx.rho * after / before, rho)

    def _wall_energy(self, ctx, rho, energy):
        """Fixed (wall) particles take the Shepard average of the gas pressure around them,
        ``P_w = sum_f w_wf P_f / sum_f w_wf`` over moving neighbours ``f`` (the gas's own kernel),
        at their own (fixed) density and volume: ``e_w = P_w / ((gamma - 1) rho_w)``. A wall out
        of reach of the gas keeps its state."""
        gm1 = ctx.params.gamma - 1.0
        w = ctx.w_r * ctx.pairs.gather(ctx.moving.astype(rho.dtype))
        big_p = gm1 * rho * energy
        den = jnp.sum(w, axis=1)
        ok = ctx.fixed & (den > 0)
        p_w = jnp.sum(w * ctx.pairs.gather(big_p), axis=1) / jnp.where(ok, den, 1.0)
        return jnp.where(ok, p_w / (gm1 * rho), energy)


@dataclasses.dataclass(frozen=True)
class Liquid(Material):
    """Liquid of density ``rho0`` and sound speed ``c``, from ``c = O(10)`` m/s to the
    incompressible limit of MPS-AS.

    The pressure equation for ``p = P/rho0`` is, with ``kappa = 1/(c^2 dt^2)``,
    ``(lap - kappa) p = div u*/dt - kappa ((1 - chi gamma_r) p* + gamma_r c^2 (n - n0)/n0)``
    (C-CUP form, Yabe & Wang 1991; the density error of Tanaka & Masunaga 2010 written as a
    relaxation of the carried pressure toward the equation of state, see
    ``state_relaxation``). As ``c -> inf`` the right side is MPS's mixed source
    ``div u*/dt - gamma_r (n - n0)/(n0 dt^2)``. Negative pressures are clipped to 0 after the
    solve, and the projection uses the stabilised gradient.

    Attributes:
      clip_negative: clip ``p < 0`` after the solve (standard MPS practice).
      current_density: measure the density error at ``x^n`` (``n^n - n_ref``) instead of at the
        predicted positions ``x* = x^n + dt u*``. The divergence term already answers this
        step's motion; at the predicted positions a resting liquid's ``x*`` is its ``x^n``
        moved by ``g dt^2`` towards the floor, so the source pushes it every step.
      corrected_projection: the projection's gradient is corrected by the moment matrix
        (central scales, :func:`~mpsas_jax.operators.central_scales`), exact for a linear
        pressure next to the free surface as well, with two changes that keep a resting
        liquid in balance: the stabiliser's minimum is taken over moving neighbours only
        (a wall above the water, clipped to ``p = 0``, would set it), and walls at ``p <= 0``
        (above the water) are left out of the gradient.
      conservative_projection: the projection's gradient is the negative adjoint of the
        source's divergence, ``(d/n0) sum_j (p_i + p_j) r_ij w_ij/r_ij^2`` over every
        neighbour (walls with their pressure), so that the map ``u* -> u^{n+1}`` is close to
        self-adjoint: ``sum_i p_i (D u)_i = -sum_i u_i . (G p)_i`` for the liquid's own pairs.
        With the MPS gradient the map has modes that grow on their own at fixed positions
        (the Laplacian ``L`` is not ``D G``, ``docs/method.md``); with this one a quarter of
        the pair damping makes every mode of the resting tank's step decay and the tank stays
        still (``experiments/pair_damping.py``). It
        conserves momentum pair by pair; it has no stabiliser (a positive pressure repels
        on its own). Not with ``corrected_projection``.
      state_relaxation: the density error relaxes the carried pressure ``p*`` toward the
        equation of state ``p = c^2 (n - n_ref)/(chi n0)`` (``chi``:
        :func:`~mpsas_jax.kernel.compression_response`, the number density's answer to a
        compression) by the share ``chi gamma_r`` per step: ``kappa p*`` on the right becomes
        ``kappa ((1 - chi gamma_r) p* + gamma_r c^2 (n - n_ref)/n0)``. Without it the error's
        term ``gamma_r (n - n_ref)/(n0 dt^2)`` is added on top of the carried pressure, so at
        a finite ``c`` the pressure integrates the density error step after step instead of
        following it (a compression front in a column at 30 m/s, flagged surface, then runs
        at 1.25 c, at 1.31 c with twice the particles). The two are the same equation as ``c -> inf``.
      steady_relaxation: the density error relaxes on the scene's largest step
        ``Config.dt_max`` instead of the current one: the relaxation's share per step is
        ``gamma_r (dt/dt_max)^2``, so its term is ``gamma_r (n - n_ref)/(n0 dt_max^2)``. With
        ``dt_max^2`` replaced by ``dt^2`` the term is a spring whose stiffness grows as the step
        shrinks. A resting liquid held by it then moves whenever the step changes. At the end of
        a run the last two steps are split evenly, and the quiet layer without side walls jumps
        from 1e-8 to 8.4e-4 ``sqrt(g H)`` (to 5e-9 with this option;
        ``experiments/quiet_surface.py``).
    """

    params: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {"sound_speed": 1500.0, "rest_density": 1000.0, "relaxation": 0.05}
    )

    clip_negative: bool = True
    current_density: bool = False
    corrected_projection: bool = False
    conservative_projection: bool = False
    state_relaxation: bool = True
    steady_relaxation: bool = False
    stabilised_gradient = True

    def __post_init__(self):
        for name in ("corrected_projection", "conservative_projection"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(
                    f"Liquid's {name} must be True or False, got {getattr(self, name)!r}"
                )
        if self.corrected_projection and self.conservative_projection:
            raise ValueError(
                "Liquid takes one projection gradient: corrected_projection or "
                "conservative_projection, not both"
            )

    def density(self, ctx):
        return jnp.full(ctx.n.shape, ctx.params.rest_density, ctx.n.dtype)

    def specific_pressure(self, ctx):
        return ctx.state.pressure / ctx.params.rest_density

    def kappa(self, ctx, p_star):
        return jnp.full(p_star.shape, 1.0, p_star.dtype) / (ctx.dt * ctx.params.sound_speed) ** 2

    def pressure_source(self, ctx):
        """``gamma_r (n* - n_ref)/(n0 dt^2)`` with ``n*`` the number density at the predicted
        positions ``x* = x^n + dt u*`` (evaluated on the same pair table), or at ``x^n``
        (``current_density``); ``n_ref`` is an effect's ``number_density_reference`` or
        ``n0``. With ``state_relaxation`` the term is ``chi gamma_r kappa (c^2 (n* -
        n_ref)/(chi n0) - p*)``: the carried pressure relaxed toward the equation of state,
        the same term as ``c -> inf`` (``kappa p* -> 0``). With ``steady_relaxation`` both
        terms are scaled by ``(dt/dt_max)^2``."""
        c = ctx.config
        if self.current_density:
            n_star = ctx.n
        else:
            _, r2 = ctx.pairs.advanced(ctx.u_star, ctx.dt)
            w_star = jnp.where(ctx.pairs.valid, weight(r2, c.re_density * c.l0), 0.0)
            n_star = jnp.sum(w_star, axis=1)
        refs = [e.number_density_reference(ctx) for e in c.effects]
        n_ref = next((r for r in refs if r is not None), c.n0)
        source = ctx.params.relaxation * (n_star - n_ref) / (c.n0 * ctx.dt**2)
        if self.state_relaxation:
            chi = compression_response(c.dim, c.re_density, c.hexagonal)
            source = source - chi * ctx.params.relaxation * self.kappa(ctx, ctx.p) * ctx.p
        if self.steady_relaxation:
            source = source * (ctx.dt / c.dt_max) ** 2
        return source

    def correct(self, ctx, u_star, p_new):
        """``u* - dt <grad p^{n+1}>``: the stabilised MPS gradient, or (``corrected_projection``)
        ``sum_j (p_j - p_hat_i) s_ij r_ij w_ij/r_ij^2`` with the central scales ``s_ij`` of
        the moment matrix, ``p_hat_i`` the least of ``p_i`` and its moving neighbours'
        pressures, and walls at ``p <= 0`` left out; or (``conservative_projection``)
        ``u* - dt (d/n0) sum_j (p_i + p_j) r_ij w_ij/r_ij^2``."""
        if self.conservative_projection:
            return u_star - ctx.dt * ctx.geometry.symmetric_gradient(p_new)
        if not self.corrected_projection:
            return super().correct(ctx, u_star, p_new)
        pairs = ctx.pairs
        dry = ctx.fixed & (p_new <= 0)
        w = ctx.w_g * (1.0 - pairs.gather(dry.astype(ctx.w_g.dtype)))
        B = ops.correction_matrix(pairs, w, ctx.config.n0)
        geometry = ops.PairGeometry.of(pairs, w, ctx.config.n0, scale=ops.central_scales(pairs, B))
        p_j = pairs.gather(p_new)
        near = (w > 0) & pairs.gather(ctx.moving)
        p_hat = jnp.minimum(p_new, jnp.min(jnp.where(near, p_j, jnp.inf), axis=1))
        grad_p = jnp.sum((p_j - p_hat[:, None])[..., None] * geometry.g_i, axis=1)
        return u_star - ctx.dt * grad_p

    def signal_speed(self, state, params):
        return jnp.zeros_like(state.density)

    def admissible(self, ctx, p_new):
        """The pressure used in the correction: negative values clipped to 0 if asked."""
        return jnp.maximum(p_new, 0.0) if self.clip_negative else p_new

    def finish(self, ctx, p_new, heat):
        return ctx.rho, ctx.params.rest_density * p_new, jnp.zeros_like(p_new)
