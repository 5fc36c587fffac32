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

from .checks import check_params, check_run
from .driver import HostLoop, new_stats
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
    for name, v in params_batch.items():
        v = np.asarray(v, dtype=np.float64)
        base_ndim = 1 if name == "gravity" else 0
        if v.ndim == base_ndim + 1:
            sizes[name] = v.shape[0]
        elif v.ndim != base_ndim:
            raise ValueError(
                f"params_batch.{name} must have shape {(d,) if base_ndim else ()} or "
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
    for name, v in params_batch.items():
        v = np.asarray(v, dtype=np.float64)
        if name not in sizes:
            v = np.broadcast_to(v, (b,) + v.shape)
        fields[name] = jnp.asarray(v, dtype)
    batched = Params(**fields)
    for k in range(b):  # every member is validated like a single run
        check_params(jax.tree_util.tree_map(lambda x, k=k: np.asarray(x[k]), batched), scene)
    return b, batched


def _broadcast(tree, b):
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (b,) + jnp.shape(x)), tree)


def _sharding(devices, b):
    """The batch axis's sharding over ``devices`` (default: every device when there are
    several and ``b`` is a multiple of their number, else one)."""
    if devices is None:
        all_dev = jax.devices()
        devices = all_dev if (len(all_dev) > 1 and b % len(all_dev) == 0) else all_dev[:1]
    devices = list(devices)
    if b % len(devices) != 0:
        raise ValueError(
            f"the batch size {b} must be a multiple of the number of devices {len(devices)}"
        )
    return NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch")), devices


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
    if on_cg_failure not in ("raise", "warn"):
        raise ValueError(f"on_cg_failure must be 'raise' or 'warn', got {on_cg_failure!r}")
    if params_batch is None:
        raise ValueError("sweep needs params_batch (a Params with a leading batch axis)")
    t_end, steps, dtype = check_run(scene, t_end, chunk_steps, dtype)
    b, params = _batch_params(params_batch, scene, dtype)
    sharding, devices = _sharding(devices, b)
    loop = HostLoop(scene, steps, dtype, on_cg_failure, batch=b, sharding=sharding)
    state = loop.place(_broadcast(scene.state.astype(dtype), b))
    params = loop.place(params)
    nbrs = loop.allocate(scene.state.astype(dtype).position)
    stats = new_stats(batch=b)
    t0 = _time.perf_counter()
    state, nbrs = loop.run(state, nbrs, params, t_end, stats, max_steps)
    jax.block_until_ready(state)
    stats["wall_time_s"] = _time.perf_counter() - t0 - stats["compile_time_s"]
    stats.update(
        batch=b,
        devices=[str(d) for d in devices],
        cg_iterations_per_step=(stats["cg_iterations"] / np.maximum(stats["steps"], 1)).tolist(),
        steps=stats["steps"].tolist(),
        cg_iterations=stats["cg_iterations"].tolist(),
        neighbor_capacity=int(nbrs.idx.shape[-1]),
        num_particles=int(state.position.shape[1]),
        num_fluid=int(np.sum(np.asarray(scene.state.kind) == FLUID)),
        dtype=str(dtype),
    )
    stats["simulations_per_s"] = b / max(stats["wall_time_s"], 1e-12)
    return SweepResult(state=state, params=params, stats=stats)
