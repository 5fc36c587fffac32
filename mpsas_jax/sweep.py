"""Batched parameter sweeps: many parameter sets of one scene in one compiled program.

``sweep(scene, t_end, params_batch)`` is the host driver of :func:`mpsas_jax.simulate` run over a
batch: the chunk is ``jax.vmap``-ed over the batch axis, every member keeps its own time step,
and the host checks between chunks cover the whole batch. The neighbour list has one capacity
for the whole batch; if any member overflows, every member's list is reallocated at the largest
capacity any of them needs and the chunk is redone. With several devices (or
``devices=jax.devices()``) the batch axis is sharded over them with a ``NamedSharding``.
"""

from __future__ import annotations

import dataclasses
import time as _time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .rollout import neighbor_search
from .simulate import SimulationError, check_cg, check_params, compiled_chunk, fault_origin
from .state import FLUID, Params

__all__ = ["sweep", "SweepResult", "stack_params"]


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """Outcome of :func:`sweep`.

    Attributes:
      state: the final :class:`~mpsas_jax.state.State` of every member, batch axis first.
      params: the ``(B, ...)`` params that were run.
      stats: ``batch``, ``steps`` (per member), ``chunks``, ``reallocations``,
        ``neighbor_capacity``, ``cg_residual_max``, ``cg_iterations`` and
        ``cg_iterations_per_step`` (per member), ``compile_time_s``, ``wall_time_s``,
        ``devices``, ``simulations_per_s``.
    """

    state: Any
    params: Params
    stats: dict


def stack_params(params_list) -> Params:
    """A list of :class:`~mpsas_jax.state.Params` as one batched Params (leading axis)."""
    if not params_list:
        raise ValueError("stack_params needs at least one Params")
    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *params_list)


def _batch_params(params_batch, scene, dtype):
    """``(B, params with every leaf (B, ...))`` from a batched or partly batched Params."""
    if isinstance(params_batch, (list, tuple)):
        params_batch = stack_params(list(params_batch))
    if not isinstance(params_batch, Params):
        raise ValueError(
            "params_batch must be a mpsas_jax.Params whose leaves carry a leading batch axis "
            f"(or a list of Params), got {type(params_batch).__name__}"
        )
    d = scene.config.dim
    sizes = {}
    for f in dataclasses.fields(params_batch):
        v = np.asarray(getattr(params_batch, f.name), dtype=np.float64)
        base_ndim = 1 if f.name == "gravity" else 0
        if v.ndim == base_ndim + 1:
            sizes[f.name] = v.shape[0]
        elif v.ndim != base_ndim:
            raise ValueError(
                f"params_batch.{f.name} must have shape {(d,) if base_ndim else ()} or "
                f"(B,{' ' + str(d) if base_ndim else ''}), got {v.shape}"
            )
    if not sizes:
        raise ValueError(
            "params_batch has no batched leaf; give at least one field a leading batch axis, "
            "e.g. scene.params.replace(av_alpha=np.array([0.5, 1.0]))"
        )
    if len(set(sizes.values())) != 1:
        raise ValueError(f"params_batch leaves disagree on the batch size: {sizes}")
    b = next(iter(sizes.values()))
    fields = {}
    for f in dataclasses.fields(params_batch):
        v = np.asarray(getattr(params_batch, f.name), dtype=np.float64)
        if f.name not in sizes:
            v = np.broadcast_to(v, (b,) + v.shape)
        fields[f.name] = jnp.asarray(v, dtype)
    batched = Params(**fields)
    for k in range(b):  # every member is validated like a single run
        check_params(jax.tree_util.tree_map(lambda x, k=k: np.asarray(x[k]), batched), scene)
    return b, batched


def _broadcast(tree, b):
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (b,) + jnp.shape(x)), tree)


def _member(tree, k):
    return jax.tree_util.tree_map(lambda x: x[k], tree)


def _allocate_batch(search, positions, minimum: int = 0):
    """One neighbour list per member, all with the same capacity (the largest needed)."""
    lists = [search.allocate(p) for p in positions]
    cap = max(max(int(n.idx.shape[-1]) for n in lists), minimum)
    lists = [
        n
        if int(n.idx.shape[-1]) == cap
        else search.allocate(p, extra_capacity=cap - int(n.idx.shape[-1]))
        for n, p in zip(lists, positions)
    ]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *lists)


def sweep(
    scene,
    t_end: float | None = None,
    params_batch=None,
    *,
    dtype=None,
    chunk_steps: int | None = None,
    devices=None,
    on_cg_failure: str = "raise",
    max_steps: int = 10_000_000,
) -> SweepResult:
    """Run ``scene`` once per parameter set of ``params_batch``, in one compiled program.

    Args:
      scene: a :class:`~mpsas_jax.scenes.Scene`.
      t_end: end time of every member (default ``scene.t_end``).
      params_batch: :class:`~mpsas_jax.state.Params` whose batched leaves have a leading axis
        of size ``B`` (unbatched leaves are shared), or a list of Params.
      dtype: float dtype (default as :func:`mpsas_jax.simulate`).
      chunk_steps: steps between host checks (default ``scene.config.chunk_steps``).
      devices: devices to shard the batch over (default: all of ``jax.devices()`` when there
        are several and ``B`` is a multiple of their number, else one device).
      on_cg_failure: ``"raise"`` or ``"warn"``, as in :func:`mpsas_jax.simulate`.
      max_steps: safety cap on the steps of any member.

    Every member's result equals the one-by-one :func:`mpsas_jax.simulate` run to round-off
    (``tests/test_sweep.py``).
    """
    from .simulate import _default_dtype

    if on_cg_failure not in ("raise", "warn"):
        raise ValueError(f"on_cg_failure must be 'raise' or 'warn', got {on_cg_failure!r}")
    t_end = float(scene.t_end if t_end is None else t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be > 0 and finite, got {t_end}")
    if params_batch is None:
        raise ValueError("sweep needs params_batch (a Params with a leading batch axis)")
    dtype = _default_dtype() if dtype is None else jnp.dtype(dtype)
    b, params = _batch_params(params_batch, scene, dtype)
    config, domain = scene.config, scene.domain
    steps = int(config.chunk_steps if chunk_steps is None else chunk_steps)
    if steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {steps}")

    if devices is None:
        all_dev = jax.devices()
        devices = all_dev if (len(all_dev) > 1 and b % len(all_dev) == 0) else all_dev[:1]
    devices = list(devices)
    if b % len(devices) != 0:
        raise ValueError(
            f"the batch size {b} must be a multiple of the number of devices {len(devices)}"
        )
    sharding = NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch"))

    def place(tree):
        return jax.device_put(tree, sharding)

    state = place(_broadcast(scene.state.astype(dtype), b))
    params = place(params)
    search = neighbor_search(config, domain)
    nbrs = place(_allocate_batch(search, [scene.state.astype(dtype).position] * b))
    t_end_arr = jnp.asarray(t_end, dtype)
    placement = tuple(str(d) for d in devices)

    def compiled(args):
        return compiled_chunk(config, domain, steps, args, batched=True, placement=placement)

    stats = dict(
        batch=b,
        steps=np.zeros(b, np.int64),
        chunks=0,
        reallocations=0,
        cg_residual_max=0.0,
        cg_iterations=np.zeros(b, np.int64),
        compile_time_s=0.0,
        wall_time_s=0.0,
        devices=[str(d) for d in devices],
    )
    chunk, stats["compile_time_s"] = compiled((state, nbrs, params, t_end_arr))
    t0 = _time.perf_counter()
    loop_compile = 0.0
    while np.min(np.asarray(state.time)) < t_end and stats["steps"].max() < max_steps:
        new_state, new_nbrs, out = chunk(state, nbrs, params, t_end_arr)
        if bool(np.any(np.asarray(out.overflow))):
            cap = int(nbrs.idx.shape[-1])
            positions = list(np.asarray(state.position))
            need = search.grown_capacity(cap, list(np.asarray(new_state.position)))
            nbrs = place(_allocate_batch(search, positions, minimum=need))
            stats["reallocations"] += 1
            chunk, seconds = compiled((state, nbrs, params, t_end_arr))
            stats["compile_time_s"] += seconds
            loop_compile += seconds
            continue
        for name in ("position", "velocity", "density", "pressure", "energy"):
            arr = np.asarray(getattr(new_state, name))
            bad = ~np.isfinite(arr.reshape(b, -1))
            if bad.any():
                k = int(np.argwhere(bad.any(-1))[0][0])
                origin = fault_origin(
                    np.asarray(out.info.nonfinite_prediction)[k],
                    np.asarray(out.info.nonfinite_state)[k],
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
                raise SimulationError(
                    f"sweep member {k}: non-finite {name} in the chunk from t = "
                    f"{float(np.asarray(state.time)[k]):.6g}{where}; params "
                    f"{_member(params, k).to_dict()}",
                    last_good_state=state,
                )
        escaped = np.asarray(out.escaped)
        if escaped.any():
            k = int(np.argmax(escaped))
            raise SimulationError(
                f"sweep member {k}: a fluid particle left the domain (box {domain.box}); "
                "enlarge the box or reduce dt",
                last_good_state=state,
            )
        worst = check_cg(out.info.cg_residual, config, dtype, on_cg_failure, state)
        stats["cg_residual_max"] = max(stats["cg_residual_max"], worst)
        taken = np.sum(np.asarray(out.info.dt) > 0, axis=-1)
        if not taken.any():
            raise SimulationError(
                "the sweep made no progress (time step underflow)", last_good_state=state
            )
        stats["steps"] += taken
        stats["cg_iterations"] += np.asarray(out.info.cg_iterations).sum(-1)
        stats["chunks"] += 1
        state, nbrs = new_state, new_nbrs
    jax.block_until_ready(state)
    stats["wall_time_s"] = _time.perf_counter() - t0 - loop_compile  # compile excluded
    stats["cg_iterations_per_step"] = (
        stats["cg_iterations"] / np.maximum(stats["steps"], 1)
    ).tolist()
    stats["steps"] = stats["steps"].tolist()
    stats["cg_iterations"] = stats["cg_iterations"].tolist()
    stats["neighbor_capacity"] = int(nbrs.idx.shape[-1])
    stats["num_particles"] = int(state.position.shape[1])
    stats["num_fluid"] = int(np.sum(np.asarray(scene.state.kind) == FLUID))
    stats["simulations_per_s"] = b / max(stats["wall_time_s"], 1e-12)
    stats["dtype"] = str(dtype)
    return SweepResult(state=state, params=params, stats=stats)
