"""One MPS-AS time step, composed from the effects a scene declares.

The step follows Arai & Koshizuka's MPS-AS split (``docs/method.md``). Each stage hands the
next an immutable :class:`Context` with its results:

1. pair table and kernel weights at ``x^n`` (each radius once, shared by every operator);
2. material density ``rho``, pressure variable ``p = P/rho`` (and, for a volume-weighted material,
   the volume factors, its own kernel weights and the central correction scales), the
   material's operator geometry, the pair terms, and ``effect.prepare``;
3. prediction ``u* = u^n + dt * sum(effect.acceleration)``, ``p* = p^n``; the force criterion
   ``dt <= force_cfl sqrt(l0/|a|)`` may shorten the step here;
4. pressure equation ``(lap - kappa) p^{n+1} = div u*/dt - kappa p* - sources`` (matrix-free CG,
   Dirichlet rows from ``effect.dirichlet``, boundary rules from ``effect.couplings``,
   ``diagonal``, ``source_divergence``, ``boundary_rows`` and ``after_solve``);
5. correction ``material.correct`` (``u* - dt grad p^{n+1}``; the gas applies its conservative
   pressure force instead), then ``effect.after_correction``;
6. ``effect.heating`` with the mid-step velocity, ``material.finish`` (density, pressure,
   energy), ``x^{n+1} = x^n + dt u^{n+1} + sum(effect.displacement)``, then
   ``effect.update_state``.

Each effect's contribution is wrapped in ``jax.named_scope(<EffectName>)`` so profiles and
lowered HLO are readable; an effect not in ``Config.effects`` is never traced.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import jax
import jax.numpy as jnp

from . import operators as ops
from .config import Config
from .effects import Walls
from .effects.pairs import pair_factor, pair_vectors
from .neighbors import Domain, Pairs, build_pairs
from .pressure import PressureSystem, solve
from .state import DUMMY, FLUID, Params, State

__all__ = ["Context", "StepInfo", "first_nonfinite", "make_step", "stable_dt"]


@dataclasses.dataclass(frozen=True)
class Context:
    """What a hook may read during one step: an immutable view, built in stages (a trace-time
    value, not a pytree). Each stage of the step returns a new context with its results
    (``ctx.replace``); nothing a hook receives changes under it.

    * pair stage (at ``x^n``): ``pairs``, the kernel weights ``w_n`` (density radius, all
      particles), ``w_g`` (density radius, dummies excluded: gradient, divergence), ``w_l``
      (Laplacian radius, dummies excluded), the number density ``n`` and the masks;
    * material stage: ``rho``, ``p = P/rho``, ``sound_speed``; for a volume-weighted material
      the volume factors ``volume = V_i/l0^d``, its own weights ``w_r`` and ``w_v = w_r v_j``,
      their lattice density ``n0_w`` and (corrected materials) the central ``scale``; then the
      material's operator ``geometry`` (:class:`~mpsas_jax.operators.PairGeometry`), the
      symmetric pair vectors and pair factor of the pairwise artificial terms, and what each
      effect prepared for the step (``prepared[effect]``, from ``Effect.prepare``);
    * prediction: the step's ``dt`` (the force criterion may shorten it) and ``u_star``;
    * correction: ``u_new``, ``u_mid = (u^n + u^{n+1})/2`` and ``div_u_new``, the material's
      divergence of ``u^{n+1}``.
    """

    config: Config
    params: Params
    state: State
    pairs: Pairs
    dt: Any
    w_n: Any
    w_g: Any
    w_l: Any
    n: Any
    fixed: Any  # (N,) bool: particle does not move
    moving: Any  # (N,) bool
    solid: Any  # (N,) float: takes part in the pressure solve
    include: Any = None  # (N,) float neighbour factor leaving dummies out (None: all)
    rho: Any = None
    p: Any = None
    sound_speed: Any = None
    volume: Any = None
    n0_w: Any = None
    w_r: Any = None
    w_v: Any = None
    scale: Any = None  # pair scalars (s_i, s_j) of the central correction
    geometry: Any = None  # the material's operator geometry
    pair_vectors: Any = None  # s_ij r_ij, symmetric in ij (pairwise artificial terms)
    pair_factor: Any = None  # f_ij, with m_i f_ij symmetric (pairwise artificial terms)
    prepared: Mapping = dataclasses.field(default_factory=lambda: MappingProxyType({}))
    u_star: Any = None
    u_new: Any = None
    u_mid: Any = None
    div_u_new: Any = None

    def replace(self, **changes) -> Context:
        return dataclasses.replace(self, **changes)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class StepInfo:
    """Diagnostics of one step: ``dt`` taken, the CG relative residual and iteration count,
    where a non-finite value first appeared (``-1``: nowhere), and (filled in by the rollout)
    whether the neighbour list was rebuilt after the step and the most neighbours any particle
    had in the list the step used.

    ``nonfinite_prediction`` is the first particle whose summed effect acceleration ``sum(a)``
    of the prediction is not finite (an effect went wrong), and ``nonfinite_state`` the first
    particle with a non-finite value in the new state. The pressure solve couples every
    particle (and the force time-step limit every acceleration), so a fault in one
    acceleration reaches the whole state within the same step: the prediction's index is the
    one that names the culprit.
    """

    dt: Any
    cg_residual: Any
    cg_iterations: Any
    nonfinite_prediction: Any = None
    nonfinite_state: Any = None
    neighbor_rebuilt: Any = None
    neighbor_occupancy: Any = None


def first_nonfinite(*arrays):
    """Index (int32) of the first particle with a non-finite entry in any of ``arrays`` (each
    ``(N,)`` or ``(N, d)``), or ``-1``."""
    ok = None
    for a in arrays:
        fin = jnp.isfinite(a)
        fin = fin if fin.ndim == 1 else jnp.all(fin, axis=-1)
        ok = fin if ok is None else ok & fin
    bad = ~ok
    return jnp.where(jnp.any(bad), jnp.argmax(bad), -1).astype(jnp.int32)


def stable_dt(config: Config, state: State, params: Params):
    """Step limit: ``min(cfl l0 / max(|u| + c), dt_max)`` and every effect's ``max_dt`` (the
    explicit-diffusion limits ``viscous_number l0^2 / nu`` and ``/ chi``).

    ``c`` is the material's explicit signal speed (the full ``sqrt(gamma P/rho)`` for a gas, so
    that ``c dt/l0 <= cfl`` as recommended for shocks; 0 for a liquid, whose acoustics are
    implicit). The step size is part of the run: its derivative with respect to the state and
    the params flows (a gradient of an adaptive run is the derivative of that run), unless
    ``Config.freeze_dt`` stops it.
    """
    if config.fixed_dt:
        return jnp.asarray(config.dt_max, state.position.dtype)
    st, pr = jax.lax.stop_gradient((state, params)) if config.freeze_dt else (state, params)
    speed = ops.safe_norm(st.velocity) + config.material.signal_speed(st, pr)
    speed = jnp.max(jnp.where(st.kind == FLUID, speed, 0.0))
    dt = jnp.minimum(ops.step_bound(config.cfl * config.l0, speed), config.dt_max)
    for e in config.effects:
        bound = e.max_dt(config, st, pr)
        if bound is not None:
            dt = jnp.minimum(dt, bound)
    return dt


def _sum(terms, like):
    terms = [t for t in terms if t is not None]
    out = jnp.zeros_like(like)
    for t in terms:
        out = out + t
    return out


def _pair_context(config, domain, state, idx, params, dt, walls):
    """The step's pair table, kernel weights and particle masks at ``x^n``."""
    l0 = config.l0
    with jax.named_scope("pairs"):
        pairs = build_pairs(state.position, idx, domain)
        if walls:
            fixed = state.kind != FLUID
            solid = (state.kind != DUMMY).astype(state.position.dtype)
            include = solid
        else:
            fixed = jnp.zeros(state.kind.shape, bool)
            solid = jnp.ones(state.kind.shape, state.position.dtype)
            include = None
        w_n = ops.pair_weights(pairs, config.re_density * l0)
        w_g = w_n if include is None else w_n * pairs.gather(include)
        w_l = ops.pair_weights(pairs, config.re_laplacian * l0, include)
        n = ops.number_density(w_n)
    return Context(
        config=config,
        params=params,
        state=state,
        pairs=pairs,
        dt=dt,
        w_n=w_n,
        w_g=w_g,
        w_l=w_l,
        n=n,
        fixed=fixed,
        moving=~fixed,
        solid=solid,
        include=include,
        n0_w=config.n0,
    )


def _material_fields(ctx):
    """The material stage: density, pressure variable, signal speed and (volume-weighted
    materials) volume factors, own kernel weights and central correction scales; then the
    material's operator geometry, the pair terms and what each effect prepares."""
    config, material, state, pairs = ctx.config, ctx.config.material, ctx.state, ctx.pairs
    with jax.named_scope(type(material).__name__):
        ctx = ctx.replace(rho=material.density(ctx), p=material.specific_pressure(ctx))
        ctx = ctx.replace(
            sound_speed=material.signal_speed(state.replace(density=ctx.rho), ctx.params),
            n0_w=config.n0,
        )
        if material.volume_weighted:
            volume = state.mass / (ctx.rho * config.l0**config.dim)
            ctx = ctx.replace(volume=volume, n0_w=material.n0(config.dim))
            w_r = material.pair_weights(ctx)
            ctx = ctx.replace(w_r=w_r, w_v=w_r * pairs.gather(volume))
            if material.corrected:
                B = ops.correction_matrix(pairs, ctx.w_v, ctx.n0_w)
                ctx = ctx.replace(scale=ops.central_scales(pairs, B))
        ctx = ctx.replace(
            geometry=material.geometry(ctx),
            pair_vectors=pair_vectors(ctx),
            pair_factor=pair_factor(ctx),
        )
    prepared = {}
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            prepared[e] = e.prepare(ctx)
    return ctx.replace(prepared=MappingProxyType(prepared))


def _predict(ctx):
    """``u* = u^n + dt sum(a)`` over the effects' accelerations; the force criterion may
    shorten ``dt``. Returns ``(ctx, a)``: the context with ``dt`` and ``u_star``, and the
    summed acceleration."""
    config, state = ctx.config, ctx.state
    terms = []
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            terms.append(e.acceleration(ctx))
    a = _sum(terms, state.velocity)
    dt = ctx.dt
    if config.force_cfl:
        # force criterion dt <= C sqrt(l0/|a|) (Monaghan 1992): a strong initial jump
        # (LeBlanc: P ratio 1e9, rho ratio 1e3) accelerates the light gas far faster than
        # its own sound speed says
        a_lim = config.material.limited_acceleration(ctx, a)
        a_max = jnp.max(jnp.where(ctx.moving, ops.safe_norm(a_lim), 0.0))
        if config.freeze_dt:
            a_max = jax.lax.stop_gradient(a_max)
        dt = jnp.minimum(dt, config.force_cfl * jnp.sqrt(ops.step_bound(config.l0, a_max)))
    u_star = jnp.where(ctx.moving[:, None], state.velocity + dt * a, state.velocity)
    return ctx.replace(dt=dt, u_star=u_star), a


def _pressure_system(ctx):
    """The pressure equation ``(lap - kappa) p^{n+1} = div u*/dt - kappa p* - sources`` with
    the effects' Dirichlet rows and boundary rows (``Effect.couplings``,
    ``Effect.source_divergence``, ``Effect.boundary_rows``). Returns
    ``(system, dirichlet, active)``."""
    config, material = ctx.config, ctx.config.material
    p_star, u_star, dt, solid = ctx.p, ctx.u_star, ctx.dt, ctx.solid
    dirichlet = jnp.zeros(ctx.n.shape, bool)
    sources = []
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            dmask = e.dirichlet(ctx)
            if dmask is not None:
                dirichlet = dirichlet | dmask
            sources.append(e.pressure_source(ctx))
    lap_coef = 2 * config.dim / (config.lam * config.n0_laplacian)
    coupling = lap_coef * ctx.w_l * solid[:, None]
    for e in config.effects:
        coupling, solid = e.couplings(ctx, coupling, solid, dirichlet)
    kappa = material.kappa(ctx, p_star) * solid
    div_u = _first(e.source_divergence(ctx, u_star) for e in config.effects)
    div_u = material.divergence(ctx, u_star) if div_u is None else div_u
    rhs = kappa * p_star - div_u / dt + _sum(sources, p_star)
    for e in config.effects:
        rows = e.boundary_rows(ctx, coupling, kappa, p_star)
        if rows is not None:
            rhs = jnp.where(rows[0], rows[1], rhs)
    diagonal = kappa
    for e in config.effects:
        extra = e.diagonal(ctx)
        if extra is not None:
            diagonal = diagonal + extra * solid
    active = solid * (1.0 - dirichlet.astype(solid.dtype))
    system = PressureSystem(
        j=ctx.pairs.j, coupling=coupling, kappa=diagonal, active=active, rhs=rhs * active
    )
    return system, dirichlet, active


def _first(values):
    """The first value that is not None (None if all are)."""
    return next((v for v in values if v is not None), None)


def _correct(ctx, p_new, dirichlet, active):
    """``u^{n+1}`` from the solved pressure (fixed particles keep their prescribed velocity),
    then the effects' ``after_correction``. Returns ``(ctx, p_new)``, the context with
    ``u_new``, ``u_mid`` and ``div_u_new``."""
    config, material, state = ctx.config, ctx.config.material, ctx.state
    with jax.named_scope("correction"):
        p_new = p_new * active
        for e in config.effects:
            p_new = e.after_solve(ctx, p_new, active, dirichlet)
        p_new = material.admissible(ctx, p_new)
        u_new = material.correct(ctx, ctx.u_star, p_new)
        u_new = jnp.where(ctx.moving[:, None], u_new, state.velocity)
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            u_new = e.after_correction(ctx, u_new)
    ctx = ctx.replace(
        u_new=u_new,
        u_mid=0.5 * (state.velocity + u_new),
        div_u_new=material.divergence(ctx, u_new),
    )
    return ctx, p_new


def _advance(ctx, domain, p_new):
    """The new state: the effects' heating, ``material.finish`` (density, pressure, energy),
    ``x^{n+1} = x^n + dt u^{n+1}`` plus the effects' ``displacement``, then the effects'
    ``update_state``."""
    config, material, state, dt, u_new = (
        ctx.config,
        ctx.config.material,
        ctx.state,
        ctx.dt,
        ctx.u_new,
    )
    heat = []
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            heat.append(e.heating(ctx))
    with jax.named_scope(type(material).__name__):
        rho_new, pressure, energy = material.finish(ctx, p_new, _sum(heat, ctx.p))
    position = state.position + dt * u_new
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            shift = e.displacement(ctx)
        if shift is not None:
            position = position + shift
    new = state.replace(
        position=domain.wrap(position),
        velocity=u_new,
        density=rho_new,
        pressure=pressure,
        energy=energy,
        time=state.time + dt,
    )
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            new = e.update_state(ctx, new)
    return new


def make_step(config: Config, domain: Domain, traced: bool = False):
    """Build ``step(state, idx, params, dt) -> (state, StepInfo)`` for this configuration.

    ``idx`` is the ``(N, K)`` Dense neighbour index from :mod:`mpsas_jax.neighbors`. The step is
    a pure function of arrays, safe under ``jit``, ``vmap`` and ``grad``, made of named parts:
    pair geometry, material fields, prediction, pressure system and solve, correction, and
    the advance to the new state. With ``traced=True`` (the pure rollout behind traced params)
    a pressure solve that does not converge, forward or in the tangent and adjoint solves of
    differentiation, gives NaN (see :func:`mpsas_jax.pressure.pcg`); the host driver instead
    checks the residuals itself.
    """
    walls = config.has(Walls)

    def step(state: State, idx, params: Params, dt):
        ctx = _pair_context(config, domain, state, idx, params, dt, walls)
        ctx = _material_fields(ctx)
        ctx, a = _predict(ctx)
        with jax.named_scope("pressure_solve"):
            system, dirichlet, active = _pressure_system(ctx)
            precond = config.pressure_preconditioner.build(
                system, state.position, domain, config.l0, config.re_laplacian
            )
            p_new, residual, iterations = solve(
                system,
                ctx.p,
                tol=config.tolerance(system.rhs.dtype),
                maxiter=config.cg_maxiter,
                check=config.cg_check if traced else None,
                precond=precond,
            )
        ctx, p_new = _correct(ctx, p_new, dirichlet, active)
        new = _advance(ctx, domain, p_new)
        return new, StepInfo(
            dt=ctx.dt,
            cg_residual=residual,
            cg_iterations=iterations,
            nonfinite_prediction=first_nonfinite(a),
            nonfinite_state=first_nonfinite(
                new.position, new.velocity, new.density, new.pressure, new.energy
            ),
        )

    return step
