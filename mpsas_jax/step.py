"""One MPS-AS time step, composed from the effects a scene declares.

The step follows Arai & Koshizuka's MPS-AS split (``docs/method.md``):

1. pair table and kernel weights at ``x^n`` (each radius once, shared by every operator);
2. material density ``rho``, pressure variable ``p = P/rho`` (and, for a volume-weighted material,
   the volume factors, its own kernel weights and the central correction scales);
3. prediction ``u* = u^n + dt * sum(effect.acceleration)``, ``p* = p^n``; the force criterion
   ``dt <= force_cfl sqrt(l0/|a|)`` may shorten the step here;
4. pressure equation ``(lap - kappa) p^{n+1} = div u*/dt - kappa p* + sources`` (matrix-free CG,
   Dirichlet rows from ``effect.dirichlet``);
5. correction ``material.correct`` (``u* - dt grad p^{n+1}``; the gas applies its conservative
   pressure force instead), then ``effect.after_correction``;
6. ``effect.heating`` with the mid-step velocity, ``material.finish`` (density, pressure,
   energy), ``x^{n+1} = x^n + dt u^{n+1}``, then ``effect.update_state``.

Each effect's contribution is wrapped in ``jax.named_scope(<EffectName>)`` so profiles and
lowered HLO are readable; an effect not in ``Config.effects`` is never traced.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from . import operators as ops
from .config import Config
from .effects import Walls
from .neighbors import Domain, Pairs, build_pairs
from .pressure import PressureSystem, solve
from .state import DUMMY, FLUID, Params, State

__all__ = ["Context", "StepInfo", "first_nonfinite", "make_step", "stable_dt"]


@dataclasses.dataclass
class Context:
    """Everything a hook may read during one step (a trace-time container, not a pytree)."""

    config: Config
    params: Params
    state: State
    pairs: Pairs
    dt: Any
    w_n: Any  # density-radius weights, all particles
    w_g: Any  # density-radius weights, dummies excluded (gradient, divergence)
    w_l: Any  # Laplacian-radius weights, dummies excluded
    n: Any  # number density
    fixed: Any  # (N,) bool: particle does not move
    moving: Any  # (N,) bool
    solid: Any  # (N,) float: takes part in the pressure solve
    include: Any = None  # (N,) float neighbour factor leaving dummies out (None: all)
    rho: Any = None
    p: Any = None
    sound_speed: Any = None
    volume: Any = None  # V_i / l0^d (volume-weighted materials)
    n0_w: Any = None  # lattice number density of the material's own kernel
    w_r: Any = None  # weights of the material's own (per-particle) radius, dummies excluded
    w_v: Any = None  # w_r with the neighbour's volume factor V_j / l0^d
    scale: Any = None  # pair scalars (s_i, s_j) of the central correction (corrected materials)
    accelerations: dict = dataclasses.field(default_factory=dict)
    pressure_force: Any = None  # explicit estimate of -grad P/rho (gas), for the force limit
    u_star: Any = None
    u_new: Any = None
    u_mid: Any = None
    memo: dict = dataclasses.field(default_factory=dict)

    def cached(self, key, fn):
        """``fn()`` evaluated once per step under ``key`` (pair arrays that several hooks
        share: computed once, and transposed once under reverse-mode AD)."""
        if key not in self.memo:
            self.memo[key] = fn()
        return self.memo[key]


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
    """The material's density, pressure variable, signal speed and (volume-weighted materials)
    volume factors, own kernel weights and central correction scales."""
    config, material, state, pairs = ctx.config, ctx.config.material, ctx.state, ctx.pairs
    with jax.named_scope(type(material).__name__):
        ctx.rho = material.density(ctx)
        ctx.p = material.specific_pressure(ctx)
        ctx.sound_speed = material.signal_speed(state.replace(density=ctx.rho), ctx.params)
        if material.volume_weighted:
            ctx.volume = state.mass / (ctx.rho * config.l0**config.dim)
            ctx.n0_w = material.n0(config.dim)
            ctx.w_r = material.pair_weights(ctx)
            ctx.w_v = ctx.w_r * pairs.gather(ctx.volume)
            if material.corrected:
                B = ops.correction_matrix(pairs, ctx.w_v, ctx.n0_w)
                ctx.scale = ops.central_scales(pairs, B)


def _predict(ctx):
    """``u* = u^n + dt sum(a)`` over the effects' accelerations; the force criterion may
    shorten ``dt`` (``ctx.dt``). Returns the summed acceleration."""
    config, state = ctx.config, ctx.state
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            a_e = e.acceleration(ctx)
            if a_e is not None:
                ctx.accelerations[e] = a_e
    a = _sum(ctx.accelerations.values(), state.velocity)
    dt = ctx.dt
    if config.force_cfl:
        # force criterion dt <= C sqrt(l0/|a|) (Monaghan 1992): a strong initial jump
        # (LeBlanc: P ratio 1e9, rho ratio 1e3) accelerates the light gas far faster than
        # its own sound speed says
        a_lim = a if ctx.pressure_force is None else a + ctx.pressure_force
        a_max = jnp.max(jnp.where(ctx.moving, ops.safe_norm(a_lim), 0.0))
        if config.freeze_dt:
            a_max = jax.lax.stop_gradient(a_max)
        dt = jnp.minimum(dt, config.force_cfl * jnp.sqrt(ops.step_bound(config.l0, a_max)))
        ctx.dt = dt
    ctx.u_star = jnp.where(ctx.moving[:, None], state.velocity + dt * a, state.velocity)
    return a


def _pressure_system(ctx, walls):
    """The pressure equation ``(lap - kappa) p^{n+1} = div u*/dt - kappa p* + sources`` with
    the effects' Dirichlet rows and (``Walls``) the wall rows. Returns
    ``(system, dirichlet, active)``."""
    config, material = ctx.config, ctx.config.material
    p_star, u_star, dt, fixed, solid = ctx.p, ctx.u_star, ctx.dt, ctx.fixed, ctx.solid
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
    wall = config.get(Walls)
    if walls:
        # a wall's pressure is the fluid's, carried through its own row (Walls.couple)
        coupling = wall.couple(ctx, coupling, dirichlet)
        solid = solid * jnp.where(fixed, jnp.sum(coupling, -1) > 0, True)
    kappa = material.kappa(ctx, p_star) * solid
    div_u = wall.divergence(ctx, u_star) if walls else material.divergence(ctx, u_star)
    rhs = kappa * p_star - div_u / dt + _sum(sources, p_star)
    if walls:
        wall_rhs = wall.wall_rows(ctx, coupling, kappa, p_star)
        if wall_rhs is not None:
            rhs = jnp.where(fixed, wall_rhs, rhs)
    active = solid * (1.0 - dirichlet.astype(solid.dtype))
    system = PressureSystem(
        j=ctx.pairs.j, coupling=coupling, kappa=kappa, active=active, rhs=rhs * active
    )
    return system, dirichlet, active


def _correct(ctx, p_new, dirichlet, active, walls):
    """``u^{n+1}`` from the solved pressure (fixed particles keep their prescribed velocity),
    then the effects' ``after_correction``. Returns ``(p_new, u_new)``."""
    config, material, state = ctx.config, ctx.config.material, ctx.state
    with jax.named_scope("correction"):
        p_new = p_new * active
        if walls and material.cutoff_radius > config.re_laplacian:
            # a wall out of the Laplacian's reach of the fluid keeps its own pressure: the
            # material's force kernel (the gas's 3.5 l0) still sees it, and a 0 there would
            # pull the gas towards the wall
            # (active == 0 and not Dirichlet: out of the solve, solid == 0)
            idle = ctx.fixed & (active == 0) & (state.kind != DUMMY) & ~dirichlet
            p_new = jnp.where(idle, ctx.p, p_new)
        p_new = material.admissible(ctx, p_new)
        u_new = material.correct(ctx, ctx.u_star, p_new)
        u_new = jnp.where(ctx.moving[:, None], u_new, state.velocity)
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            u_new = e.after_correction(ctx, u_new)
    ctx.u_new = u_new
    ctx.u_mid = 0.5 * (state.velocity + u_new)
    return p_new, u_new


def _advance(ctx, domain, p_new, u_new):
    """The new state: the effects' heating, ``material.finish`` (density, pressure, energy),
    ``x^{n+1} = x^n + dt u^{n+1}``, then the effects' ``update_state``."""
    config, material, state, dt = ctx.config, ctx.config.material, ctx.state, ctx.dt
    heat = []
    for e in config.effects:
        with jax.named_scope(type(e).__name__):
            heat.append(e.heating(ctx))
    with jax.named_scope(type(material).__name__):
        rho_new, pressure, energy = material.finish(ctx, p_new, u_new, _sum(heat, ctx.p))
    new = state.replace(
        position=domain.wrap(state.position + dt * u_new),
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
        _material_fields(ctx)
        a = _predict(ctx)
        with jax.named_scope("pressure_solve"):
            system, dirichlet, active = _pressure_system(ctx, walls)
            p_new, residual, iterations = solve(
                system,
                ctx.p,
                tol=config.tolerance(system.rhs.dtype),
                maxiter=config.cg_maxiter,
                check=config.cg_check if traced else None,
            )
        p_new, u_new = _correct(ctx, p_new, dirichlet, active, walls)
        new = _advance(ctx, domain, p_new, u_new)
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
