"""Host checks of a run: its inputs before it starts, and each chunk's result.

Input checks raise ``ValueError`` naming what is wrong and how to fix it. Chunk checks raise
:class:`~mpsas_jax.errors.SimulationError` naming the step, time, quantity and particle where
a run went wrong, with the last good state attached.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
import numpy as np

from .errors import CGConvergenceWarning, SimulationError
from .neighbors import build_pairs
from .state import FLUID, Params, State

__all__ = [
    "default_dtype",
    "is_traced",
    "check_params",
    "check_inside",
    "check_overlaps",
    "check_cg",
    "check_finite",
    "check_escaped",
    "fault_origin",
]

QUANTITIES = ("position", "velocity", "density", "pressure", "energy")


def default_dtype():
    return jnp.zeros(()).dtype  # float64 when jax_enable_x64 is on, else float32


def is_traced(tree) -> bool:
    """True if any leaf of ``tree`` is a JAX tracer (inside grad, vmap or jit)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def check_params(params, scene) -> Params:
    """Validate a user-given params pytree: a :class:`Params` with the scene's parameter
    names, each finite, of shape ``()`` (``gravity``: ``(d,)``)."""
    if not isinstance(params, Params):
        raise ValueError(
            f"params must be a mpsas_jax.Params (e.g. scene.params.replace(av_alpha=0.5)), "
            f"got {type(params).__name__}"
        )
    want_names = scene.params.names()
    if params.names() != want_names:
        extra = sorted(set(params.names()) - set(want_names))
        missing = sorted(set(want_names) - set(params.names()))
        raise ValueError(
            f"params do not match the scene's effects: missing {missing}, not used {extra}; "
            "start from scene.params (e.g. scene.params.replace(av_alpha=0.5))"
        )
    d = scene.config.dim
    for name, v in params.items():
        if isinstance(v, jax.core.Tracer):
            shape = v.shape
        else:
            try:
                arr = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"params.{name} must be a float (or a ({d},) vector for gravity), got {v!r}"
                ) from e
            shape = arr.shape
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"params.{name} must be finite, got {v!r}")
        want = (d,) if name == "gravity" else ()
        if shape != want:
            raise ValueError(f"params.{name} must have shape {want}, got {shape}")
    return params


def check_inside(state, domain):
    """Refuse initial particles outside the box (the neighbour search would miss pairs)."""
    pos = np.asarray(state.position, np.float64)
    lo, hi = np.asarray(domain.lower), np.asarray(domain.upper)
    out = np.any((pos < lo) | (pos >= hi), axis=-1)
    if out.any():
        k = int(np.argmax(out))
        raise ValueError(
            f"particle {k} at {pos[k].tolist()} lies outside the domain [{domain.lower}, "
            f"{domain.upper}); enlarge Domain.box or move Domain.lower (positions are in the "
            "scene's own coordinates; periodic axes must be wrapped into the box too)"
        )


def check_overlaps(state, nbrs, domain, config):
    """Refuse initial particle sets with duplicate or overlapping particles."""
    with jax.ensure_compile_time_eval():
        pairs = build_pairs(state.position, nbrs.idx, domain)
        r2 = np.where(np.asarray(pairs.valid), np.asarray(pairs.r2), np.inf)
    k = int(np.argmin(r2))
    i, slot = np.unravel_index(k, r2.shape)
    r_min = float(np.sqrt(r2[i, slot]))
    if r_min < config.min_spacing * config.l0:
        j = int(np.asarray(pairs.j)[i, slot])
        what = "duplicate" if r_min == 0.0 else "overlapping"
        raise ValueError(
            f"{what} particles {int(i)} and {j} at {np.asarray(state.position)[i].tolist()} and "
            f"{np.asarray(state.position)[j].tolist()} (distance {r_min:.3g} < "
            f"{config.min_spacing} l0 = {config.min_spacing * config.l0:.3g}); remove one, or "
            "lower Config.min_spacing if this is intended"
        )


def check_cg(residuals, config, dtype, on_cg_failure, state, step0=0) -> float:
    """The worst CG residual of a chunk (``(steps,)``, or ``(batch, steps)`` for a sweep);
    raises :class:`SimulationError` or warns when it is above ``cg_check * cg_tol``."""
    res = np.asarray(residuals)
    worst = float(res.max()) if res.size else 0.0
    limit = config.cg_check * config.tolerance(dtype)
    if worst > limit or not np.isfinite(worst):
        where = np.unravel_index(int(np.argmax(res)), res.shape)
        who = f"sweep member {int(where[0])}: " if res.ndim == 2 else ""
        msg = (
            f"{who}pressure CG did not converge at step {step0 + int(where[-1])}: relative "
            f"residual {worst:.3e} > {limit:.1e} (cg_check * cg_tol); raise Config.cg_maxiter "
            f"(now {config.cg_maxiter}) or loosen Config.cg_tol"
        )
        if on_cg_failure == "raise":
            raise SimulationError(msg, last_good_state=state)
        warnings.warn(msg, CGConvergenceWarning, stacklevel=4)
    return worst


def fault_origin(nonfinite_prediction, nonfinite_state):
    """``(step, source, particle)`` of the first step of a chunk whose ``StepInfo`` flags a
    non-finite value (``source``: ``"acceleration"`` or ``"state"``), or None."""
    pred = np.asarray(nonfinite_prediction)
    post = np.asarray(nonfinite_state)
    hit = np.flatnonzero((pred >= 0) | (post >= 0))
    if hit.size == 0:
        return None
    k = int(hit[0])
    if pred[k] >= 0:
        return k, "acceleration", int(pred[k])
    return k, "state", int(post[k])


def _nonfinite_rows(state: State):
    """``{quantity: (N,) bool}``: the particles with a non-finite entry in each quantity."""
    rows = {}
    for name in QUANTITIES:
        bad = ~np.isfinite(np.asarray(getattr(state, name)))
        rows[name] = bad if bad.ndim == 1 else bad.any(-1)
    return rows


def _first_bad(state: State):
    """(quantity, particle) of the first non-finite value, or None."""
    for name, bad in _nonfinite_rows(state).items():
        if bad.any():
            return name, int(np.argmax(bad))
    return None


def _nonfinite_message(bad, new_state, info, state, step0):
    """Where a chunk went non-finite: the step (counted from 0), its start time, the quantity
    and the particle where it appeared first (from the per-step ``StepInfo`` indices)."""
    quantity, first = bad
    origin = fault_origin(info.nonfinite_prediction, info.nonfinite_state)
    if origin is None:  # not expected: the state went bad outside the steps' own outputs
        return (
            f"non-finite {quantity} at particle {first} after steps {step0}.. (t = "
            f"{float(state.time):.6g}); the last good state is in err.last_good_state."
        )
    k, source, particle = origin
    dts = np.nan_to_num(np.asarray(info.dt, dtype=np.float64))
    t_k = float(state.time) + float(dts[:k].sum())
    where = (
        f"it appeared first in the effects' acceleration of particle {particle} (the prediction)"
        if source == "acceleration"
        else f"it appeared first after the pressure solve, at particle {particle}"
    )
    n_bad = int(np.sum(np.any(list(_nonfinite_rows(new_state).values()), axis=0)))
    return (
        f"non-finite {quantity} (at {n_bad} of {new_state.num_particles} particles by the end "
        f"of the chunk) in step {step0 + k} at t = {t_k:.6g}: {where}. The last good state "
        f"(t = {float(state.time):.6g}, step {step0}) is in err.last_good_state. Try a smaller "
        "cfl or dt_max, or check the effects' inputs."
    )


def _member_nonfinite(new_state, info, state, params):
    """The message for the first sweep member with a non-finite value, or None."""
    b = int(np.shape(state.time)[0])
    for name in QUANTITIES:
        bad = ~np.isfinite(np.asarray(getattr(new_state, name)).reshape(b, -1))
        if not bad.any():
            continue
        k = int(np.argwhere(bad.any(-1))[0][0])
        origin = fault_origin(
            np.asarray(info.nonfinite_prediction)[k], np.asarray(info.nonfinite_state)[k]
        )
        where = ""
        if origin is not None:
            j, source, particle = origin
            src = (
                "the effects' acceleration"
                if source == "acceleration"
                else "the state after the solve"
            )
            where = f", first in {src} of particle {particle} in the chunk's step {j}"
        member = jax.tree_util.tree_map(lambda x, k=k: x[k], params)
        return (
            f"sweep member {k}: non-finite {name} in the chunk from t = "
            f"{float(np.asarray(state.time)[k]):.6g}{where}; params {member.to_dict()}"
        )
    return None


def check_finite(state, new_state, info, step0, params=None, batched=False):
    """Raise :class:`SimulationError` if a chunk left a non-finite value (``state``: the chunk's
    start, which is the last good state)."""
    if batched:
        msg = _member_nonfinite(new_state, info, state, params)
    else:
        bad = _first_bad(new_state)
        msg = None if bad is None else _nonfinite_message(bad, new_state, info, state, step0)
    if msg is not None:
        raise SimulationError(msg, last_good_state=state)


def check_escaped(escaped, state, new_state, domain, step0, taken, batched=False):
    """Raise :class:`SimulationError` if a fluid particle left the box during a chunk."""
    escaped = np.asarray(escaped)
    if not escaped.any():
        return
    if batched:
        k = int(np.argmax(escaped))
        raise SimulationError(
            f"sweep member {k}: a fluid particle left the domain (box {domain.box}); "
            "enlarge the box or reduce dt",
            last_good_state=state,
        )
    pos = np.asarray(new_state.position)
    fluid = np.asarray(new_state.kind) == FLUID
    out_mask = np.asarray(domain.outside(jnp.asarray(pos))) & fluid
    k = int(np.argmax(out_mask))
    raise SimulationError(
        f"fluid particle {k} left the domain [{domain.lower}, {domain.upper}) at position "
        f"{pos[k].tolist()} within steps {step0}..{step0 + taken} "
        f"(t <= {float(new_state.time):.6g}); enlarge the tank/box or reduce dt.",
        last_good_state=state,
    )


def check_run(scene, t_end, chunk_steps, dtype):
    """``(t_end, chunk_steps, dtype)`` of a run, validated, with the scene's defaults filled
    in (``t_end``: ``scene.t_end``; ``chunk_steps``: ``scene.config.chunk_steps``; dtype:
    float64 if ``jax_enable_x64`` else float32)."""
    t_end = float(scene.t_end if t_end is None else t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be > 0 and finite, got {t_end}")
    steps = int(scene.config.chunk_steps if chunk_steps is None else chunk_steps)
    if steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {steps}")
    dtype = default_dtype() if dtype is None else jnp.dtype(dtype)
    return t_end, steps, dtype
