"""One MPS-AS time step, composed from the effects a scene declares.

The step follows Arai & Koshizuka's MPS-AS split (``../shared/METHOD.md`` section 2):

1. pair table and kernel weights at ``x^n`` (each radius once, shared by every operator);
2. material density ``rho`` and pressure variable ``p = P/rho``;
3. prediction ``u* = u^n + dt * sum(effect.acceleration)`` and ``p* = p + dt (gamma-1) q``;
4. pressure equation ``(lap - kappa) p^{n+1} = div u*/dt - kappa p* + sources`` (matrix-free CG,
   Dirichlet rows from ``effect.dirichlet``);
5. correction ``u^{n+1} = u* - dt grad p^{n+1}``, then ``effect.after_correction``;
6. ``x^{n+1} = x^n + dt u^{n+1}``.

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
from .effects import Viscosity, Walls
from .neighbors import Domain, Pairs, build_pairs
from .pressure import PressureSystem, solve
from .state import DUMMY, FLUID, Params, State

__all__ = ["Context", "StepInfo", "make_step", "stable_dt"]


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
    rho: Any = None
    p: Any = None
    sound_speed: Any = None
    u_star: Any = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class StepInfo:
    """Diagnostics of one step: ``dt`` taken and the CG relative residual."""

    dt: Any
    cg_residual: Any


def stable_dt(config: Config, state: State, params: Params):
    """Step limit: ``min(cfl l0 / max(|u| + c), viscous_number l0^2 / nu, dt_max)``.

    ``c`` is the material's explicit signal speed (the full ``sqrt(gamma P/rho)`` for a gas, so
    that ``c dt/l0 <= cfl`` as recommended for shocks; 0 for a liquid, whose acoustics are
    implicit). The result carries no gradient (a step size is a numerical choice).
    """
    if config.fixed_dt:
        return jnp.asarray(config.dt_max, state.position.dtype)
    st = jax.lax.stop_gradient(state)
    pr = jax.lax.stop_gradient(params)
    speed = jnp.sqrt(jnp.sum(st.velocity**2, -1)) + config.material.signal_speed(st, pr)
    speed = jnp.max(jnp.where(st.kind == FLUID, speed, 0.0))
    tiny = jnp.finfo(st.position.dtype).tiny
    dt = jnp.minimum(config.cfl * config.l0 / jnp.maximum(speed, tiny), config.dt_max)
    if config.has(Viscosity):
        nu = jnp.maximum(pr.viscosity, tiny)
        dt = jnp.minimum(dt, config.viscous_number * config.l0**2 / nu)
    return dt


def _sum(terms, like):
    terms = [t for t in terms if t is not None]
    out = jnp.zeros_like(like)
    for t in terms:
        out = out + t
    return out


def make_step(config: Config, domain: Domain):
    """Build ``step(state, idx, params, dt) -> (state, StepInfo)`` for this configuration.

    ``idx`` is the ``(N, K)`` Dense neighbour index from :mod:`mpsas_jax.neighbors`. The step is
    a pure function of arrays, safe under ``jit``, ``vmap`` and ``grad``.
    """
    material = config.material
    effects = config.effects
    walls = config.has(Walls)
    l0 = config.l0

    def step(state: State, idx, params: Params, dt):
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
        ctx = Context(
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
        )
        with jax.named_scope(type(material).__name__):
            ctx.rho = material.density(ctx)
            ctx.p = material.specific_pressure(ctx)
            ctx.sound_speed = material.signal_speed(state.replace(density=ctx.rho), params)

        # Prediction.
        accel, heat = [], []
        for e in effects:
            with jax.named_scope(type(e).__name__):
                accel.append(e.acceleration(ctx))
                heat.append(e.heating(ctx))
        a = _sum(accel, state.velocity)
        u_star = jnp.where(ctx.moving[:, None], state.velocity + dt * a, 0.0)
        ctx.u_star = u_star
        q = _sum(heat, ctx.p)
        p_star = (
            ctx.p + dt * (params.gamma - 1.0) * q if any(h is not None for h in heat) else ctx.p
        )

        # Pressure equation.
        with jax.named_scope("pressure_solve"):
            dirichlet = jnp.zeros(n.shape, bool)
            sources = []
            for e in effects:
                with jax.named_scope(type(e).__name__):
                    dmask = e.dirichlet(ctx)
                    if dmask is not None:
                        dirichlet = dirichlet | dmask
                    sources.append(e.pressure_source(ctx))
            lap_coef = 2 * config.dim / (config.lam * config.n0_laplacian)
            coupling = lap_coef * w_l * solid[:, None]
            if walls:
                # Wall particles couple to fluid only (no wall-wall edges): a wall's pressure is
                # the fluid's, extrapolated through its own row, and the walls do not conduct
                # pressure among themselves (which would dilute the hydrostatic head).
                fluid_f = (~fixed).astype(coupling.dtype)
                coupling = coupling * jnp.maximum(fluid_f[:, None], pairs.gather(fluid_f))
                solid = solid * jnp.where(fixed, jnp.sum(coupling, -1) > 0, True)
            kappa = material.kappa(ctx, p_star) * solid
            div_u = ops.divergence(pairs, w_g, u_star, config.n0)
            rhs = kappa * p_star - div_u / dt + _sum(sources, p_star)
            active = solid * (1.0 - dirichlet.astype(solid.dtype))
            system = PressureSystem(
                j=pairs.j, coupling=coupling, kappa=kappa, active=active, rhs=rhs * active
            )
            p_new, residual = solve(
                system, ctx.p, tol=config.tolerance(rhs.dtype), maxiter=config.cg_maxiter
            )

        # Correction and advection.
        with jax.named_scope("correction"):
            p_new = material.admissible(ctx, p_new * active)
            grad_p = ops.gradient(
                pairs, w_g, p_new, config.n0, stabilise=material.stabilised_gradient
            )
            u_new = jnp.where(ctx.moving[:, None], u_star - dt * grad_p, 0.0)
        for e in effects:
            with jax.named_scope(type(e).__name__):
                u_new = e.after_correction(ctx, u_new)
        x_new = domain.wrap(state.position + dt * u_new)
        rho_new = material.update_density(ctx, u_new)
        pressure, energy = material.finish(ctx, p_new, rho_new)
        new = state.replace(
            position=x_new,
            velocity=u_new,
            density=rho_new,
            pressure=pressure,
            energy=energy,
            time=state.time + dt,
        )
        return new, StepInfo(dt=dt, cg_residual=residual)

    return step
