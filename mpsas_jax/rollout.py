"""The pure rollout: a fixed number of steps in one ``lax.scan`` (jit/vmap/grad-safe).

Following JAX-CFD's ``funcutils.repeated``: a chunk is ``lax.scan`` over the step, with the
neighbour list updated inside (never allocated). The chunk carries an overflow bit and an
escape bit (a fluid particle left the box on a closed axis) for the host to check afterwards;
the host driver (:mod:`mpsas_jax.simulate`) redoes the chunk after reallocating.

Each step takes ``dt = min(stable_dt, t_end - t)``; once ``t`` reaches ``t_end`` the remaining
steps of the chunk leave the state unchanged, so a run ends exactly at ``t_end``. Each step is
wrapped in ``jax.checkpoint`` (``Config.checkpoint``, default on) so that reverse-mode memory
grows with the number of steps only by the carried state, not by every intermediate of every
step.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from .config import Config
from .neighbors import Domain, NeighborSearch
from .state import FLUID, Params, State
from .step import StepInfo, make_step, stable_dt

__all__ = ["ChunkOut", "make_chunk", "neighbor_search"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ChunkOut:
    """Host-checked flags and per-step diagnostics of one chunk."""

    overflow: Any  # () bool: the neighbour buffer overflowed during the chunk
    escaped: Any  # () bool: a fluid particle left the box on a non-periodic axis
    info: StepInfo  # per-step (steps,) arrays


def neighbor_search(config: Config, domain: Domain) -> NeighborSearch:
    return NeighborSearch(
        domain=domain,
        cutoff=config.cutoff,
        skin=config.skin * config.l0,
        capacity_multiplier=config.capacity_multiplier,
    )


def make_chunk(
    config: Config, domain: Domain, steps: int, batched: bool = False, traced: bool = False
):
    """``chunk(state, nbrs, params, t_end) -> (state, nbrs, ChunkOut)``, pure and jittable.

    ``traced``: the chunk of the pure rollout (:func:`mpsas_jax.differentiable.rollout`), whose
    pressure solves give NaN when they do not converge (:func:`mpsas_jax.step.make_step`).

    With ``batched=True`` every argument but ``t_end`` carries a leading batch axis (a sweep).
    The step is ``vmap``-ed, but the neighbour-list update is not: under ``vmap`` jax-md's
    rebuild test would become a select that rebuilds every list at every step, and a vmapped
    cell-list build is slow on the CPU. Instead the lists are updated one member at a time
    (``lax.map``, each by its own test) in steps where some member has moved far enough to need
    it, so every member follows exactly the path of its own single run.
    """
    step = make_step(config, domain, traced=traced)
    search = neighbor_search(config, domain)
    # a little below jax-md's own threshold (skin/2): the gate may open early, never late
    gate2 = (0.45 * search.skin) ** 2

    def advance(state, nbrs, params, overflow, escaped, t_end, eps):
        dtype = state.position.dtype
        remaining = t_end - state.time
        dt = stable_dt(config, state, params)
        # within rounding of t_end: no step, the clock snaps to t_end (a dt of a few ulps
        # would make the compressibility term 1/dt^2 overflow)
        running = remaining > eps
        last = remaining <= dt * (1 + 1e-6) + eps
        # two equal steps instead of a full one and a sliver: a tiny last step would make
        # the liquid's 1/dt and 1/dt^2 source terms jump
        dt = jnp.where(remaining < 2 * dt, 0.5 * remaining, dt)
        dt = jnp.where(last, remaining, dt)
        dt = jnp.where(running, dt, jnp.asarray(config.dt_max, dtype))
        overflow = overflow | (nbrs.did_buffer_overflow != 0)

        def idle(_):  # past t_end: no work (forward or backward) for the margin steps
            zero = jnp.zeros((), dtype)
            none = jnp.full((), -1, jnp.int32)
            return state, StepInfo(
                dt=zero,
                cg_residual=zero,
                cg_iterations=jnp.zeros((), jnp.int32),
                nonfinite_prediction=none,
                nonfinite_state=none,
            )

        new, info = jax.lax.cond(running, lambda _: step(state, nbrs.idx, params, dt), idle, None)
        # the step may shorten dt (force criterion); snap to t_end only if it did not
        last = last & (info.dt >= dt)
        new = new.replace(time=jnp.where(last, t_end, new.time))
        state = jax.tree_util.tree_map(lambda a, b: jnp.where(running, a, b), new, state)
        state = state.replace(time=jnp.where(running, state.time, t_end))
        escaped = escaped | jnp.any((state.kind == FLUID) & domain.outside(state.position))
        info = StepInfo(
            dt=jnp.where(running, info.dt, 0.0),
            cg_residual=jnp.where(running, info.cg_residual, 0.0),
            cg_iterations=jnp.where(running, info.cg_iterations, 0),
            nonfinite_prediction=jnp.where(running, info.nonfinite_prediction, -1),
            nonfinite_state=jnp.where(running, info.nonfinite_state, -1),
        )
        return state, overflow, escaped, info

    def update_batch(position, nbrs):
        need = jnp.max(jax.vmap(search.moved2)(position, nbrs)) > gate2

        # lax.map, not vmap: a vmapped cell-list build is several times slower on the CPU
        def rebuild(n):
            return jax.lax.map(lambda a: search.update(a[0], a[1]), (position, n))

        return jax.lax.cond(need, rebuild, lambda n: n, nbrs)

    def chunk(state: State, nbrs, params: Params, t_end):
        dtype = state.position.dtype
        t_end = jnp.asarray(t_end, dtype)
        eps = 8 * jnp.finfo(dtype).eps * jnp.maximum(jnp.abs(t_end), 1.0)

        def one(carry, _):
            # The carried list is current for the carried positions: the step uses it, and
            # the list is brought up to date for the new positions at the end of the step.
            # Under jax.checkpoint the backward pass then recomputes only the step, never
            # the (non-differentiable) neighbour update, whose output it does not need.
            state, old, overflow, escaped = carry
            if batched:
                fn = jax.vmap(advance, in_axes=(0, 0, 0, 0, 0, None, None))
            else:
                fn = advance
            state, overflow, escaped, info = fn(state, old, params, overflow, escaped, t_end, eps)
            if batched:
                nbrs = update_batch(state.position, old)
            else:
                nbrs = search.update(state.position, old)
            overflow = overflow | (nbrs.did_buffer_overflow != 0)
            # a rebuild moves the list's reference positions (a diagnostic for the host)
            moved = nbrs.reference_position != old.reference_position
            rebuilt = jnp.any(moved, axis=(-2, -1))
            # the fullest row of the list this step used: the capacity a run really needs
            n = old.idx.shape[-2]
            occupancy = jnp.max(jnp.sum(old.idx < n, axis=-1), axis=-1)
            info = dataclasses.replace(
                info, neighbor_rebuilt=rebuilt & (info.dt > 0), neighbor_occupancy=occupancy
            )
            return (state, nbrs, overflow, escaped), info

        shape = state.time.shape  # () or (batch,)
        flags = jnp.zeros(shape, bool)
        carry = (state, nbrs, flags, flags)
        body = jax.checkpoint(one) if config.checkpoint else one
        (state, nbrs, overflow, escaped), info = jax.lax.scan(body, carry, None, length=steps)
        if batched:  # per-step diagnostics as (batch, steps), like a vmapped chunk
            info = jax.tree_util.tree_map(lambda a: jnp.swapaxes(a, 0, 1), info)
        return state, nbrs, ChunkOut(overflow=overflow, escaped=escaped, info=info)

    return chunk
