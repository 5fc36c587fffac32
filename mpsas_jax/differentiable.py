"""Runs under ``jax.grad``, ``jax.vmap`` and ``jax.jit``: the pure fixed-length rollout.

The host driver (:func:`mpsas_jax.simulate`) checks the neighbour list, NaNs and escaped
particles between compiled chunks, which needs concrete values. When it is handed *traced*
parameters (inside ``jax.grad``, ``jax.vmap`` or ``jax.jit``) it calls :func:`rollout` instead:

1. :func:`plan` runs the host driver once at the scene's own parameters (cached per scene, end
   time and dtype) to learn the number of steps and the neighbour capacity the run needs;
2. :func:`rollout` allocates the neighbour list on the host with a margin on that capacity, then
   runs one ``lax.scan`` of a fixed number of steps (``jax.checkpoint`` on every step, so
   reverse-mode memory grows only by one carried state per step). Steps after ``t_end`` leave
   the state unchanged, so a margin on the step count costs only idle steps;
3. the result is never silently wrong: if the list overflowed, a fluid particle escaped, a
   pressure solve did not converge, or the scan ended before ``t_end``, every float of the
   returned state is NaN (and ``ok`` is False); an adjoint solve of the backward pass that does
   not converge makes the gradient NaN.

Gradients are the derivative of the run: the step size is differentiated through its formula
(CFL, force and diffusion limits, and the split of the last steps that lands on ``t_end``) at
the step count the plan fixed (:func:`mpsas_jax.step.stable_dt`; ``Config.freeze_dt`` stops
it), the pressure solve is differentiated implicitly through CG's adjoint
(``lax.custom_linear_solve``), and no gradient flows through the neighbour list (its indices
are piecewise constant in the positions).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from .rollout import make_chunk, neighbor_search

__all__ = ["Plan", "plan", "rollout", "is_traced", "cg_converged"]


@dataclasses.dataclass(frozen=True)
class Plan:
    """Sizes of a pure rollout: ``steps`` scan steps, neighbour ``capacity`` slots."""

    steps: int
    capacity: int


_PLANS: dict = {}


def is_traced(tree) -> bool:
    """True if any leaf of ``tree`` is a JAX tracer (inside grad, vmap or jit)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def plan(scene, t_end: float, dtype, step_margin: float = 1.25, capacity_margin: float = 1.25):
    """Steps and capacity for :func:`rollout`, from one host run at ``scene.params``.

    The capacity is the most neighbours any particle had in that run (``neighbor_occupancy``)
    times ``capacity_margin``.

    The planned run is cached per (scene object, ``t_end``, dtype). The margins cover parameter
    values other than the scene's own (a larger sound speed takes more steps); a run that still
    does not fit returns NaN (see :func:`rollout`), never a wrong state.
    """
    from .simulate import simulate

    key = (id(scene), float(t_end), str(jnp.dtype(dtype)))
    hit = _PLANS.get(key)
    if hit is not None and hit[0] is scene:
        base = hit[1]
    else:
        with jax.ensure_compile_time_eval():  # a host run, even inside a jit trace
            res = simulate(scene, t_end, dtype=dtype, progress=False)
        # the capacity the run needed (its fullest row), not the host's buffer, which grows
        # by doubling steps on overflow and can be twice that
        base = Plan(steps=int(res.stats["steps"]), capacity=int(res.stats["neighbor_occupancy"]))
        _PLANS[key] = (scene, base)
    return Plan(
        steps=int(math.ceil(step_margin * base.steps)) + 4,
        capacity=int(math.ceil(capacity_margin * base.capacity)),
    )


def _poison(state, ok):
    """Every float leaf of ``state`` replaced by NaN where ``ok`` is False."""

    # a product, not a select, so that gradients through a failed run are NaN as well
    factor = jnp.where(ok, 1.0, jnp.nan)

    def f(x):
        if jnp.issubdtype(x.dtype, jnp.floating):
            return x * factor.astype(x.dtype)
        return x

    return jax.tree_util.tree_map(f, state)


def rollout(scene, params, t_end: float, *, steps: int, capacity: int, dtype=None):
    """Pure run of ``scene`` to ``t_end`` in one ``lax.scan`` of ``steps`` steps.

    Safe under ``jax.grad``, ``jax.vmap`` and ``jax.jit`` with respect to ``params`` (the scene's
    initial state and ``t_end`` are host values). The neighbour list is allocated here, on the
    host, from the initial positions with ``capacity`` slots.

    Returns:
      ``(state, ok)``: the final :class:`~mpsas_jax.state.State` and a traced bool that is False
      if the neighbour buffer overflowed, a fluid particle left the box, or ``steps`` did not
      reach ``t_end``; the state's floats are then NaN.
    """
    config, domain = scene.config, scene.domain
    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    params = params.astype(dtype)
    search = neighbor_search(config, domain)
    # the initial state is a host value: allocate eagerly even inside a jit trace
    with jax.ensure_compile_time_eval():
        state = scene.state.astype(dtype)
        nbrs = search.allocate(state.position)
        have = int(nbrs.idx.shape[-1])
        if capacity > have:
            nbrs = search.allocate(state.position, extra_capacity=capacity - have)
    chunk = make_chunk(config, domain, int(steps), traced=True)
    t_end_arr = jnp.asarray(t_end, dtype)
    final, _, out = chunk(state, nbrs, params, t_end_arr)
    eps = 8 * jnp.finfo(dtype).eps * max(abs(float(t_end)), 1.0)
    reached = jnp.abs(final.time - t_end_arr) <= eps
    ok = ~out.overflow & ~out.escaped & reached & cg_converged(out.info, config, dtype)
    return _poison(final, ok), ok


def cg_converged(info, config, dtype):
    """Whether every pressure solve of a chunk's steps converged by the host driver's rule:
    residual at most ``cg_check * cg_tol``, and at most ``cg_tol`` where it stopped at
    ``cg_maxiter`` (a NaN residual fails)."""
    tol = config.tolerance(dtype)
    res, its = info.cg_residual, info.cg_iterations
    ok = (res <= config.cg_check * tol) & ((its < config.cg_maxiter) | (res <= tol))
    return jnp.all(ok)
