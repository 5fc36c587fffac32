"""Checkpoints of a host-driven run: atomic to write, exact to resume.

A checkpoint holds everything the host driver carries between chunks: the state, the
neighbour list (its arrays, and the positions and extra capacity it was allocated from, so
that the resumed list is the same pytree with the same static fields), the driver's counters,
and a fingerprint of the scene, params, dtype and end time. Resuming from it replays the very
same compiled chunks from the very same carry, so an interrupted and resumed run equals the
uninterrupted run bit for bit (same device and dtype; ``tests/test_checkpoint.py``).

Writing is atomic: the file is written to a temporary name in the same folder, flushed and
fsynced, then renamed over the previous checkpoint (``os.replace``), so a crash mid-write
leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import jax
import numpy as np

from .io import FORMAT_VERSION, atomic_savez, check_format
from .state import State

__all__ = ["save_checkpoint", "load_checkpoint", "fingerprint", "CHECKPOINT_NAME"]

CHECKPOINT_NAME = "checkpoint.npz"
_STATE_FIELDS = [f.name for f in dataclasses.fields(State)]
_COUNTERS = (
    "steps",
    "chunks",
    "reallocations",
    "cg_residual_max",
    "cg_iterations",
    "cg_iterations_max",
    "neighbor_rebuilds",
    "neighbor_occupancy",
    "dt_min",
    "dt_max",
)


def fingerprint(scene, params, dtype, t_end, chunk_steps) -> str:
    """A digest of what must match for a resume to be exact."""
    h = hashlib.sha256()
    h.update(repr((scene.name, scene.config, scene.domain, str(dtype), float(t_end))).encode())
    h.update(repr(int(chunk_steps)).encode())
    for leaf in jax.tree_util.tree_leaves(params):
        h.update(np.asarray(leaf, np.float64).tobytes())
    for f in _STATE_FIELDS:
        h.update(np.ascontiguousarray(np.asarray(getattr(scene.state, f))).tobytes())
    return h.hexdigest()


def save_checkpoint(path, *, state, nbrs, alloc_position, alloc_extra, stats, next_save, fp):
    """Write a checkpoint atomically to ``path`` (a ``.npz`` file)."""
    arrays = {f"state_{f}": np.asarray(getattr(state, f)) for f in _STATE_FIELDS}
    for k, leaf in enumerate(jax.tree_util.tree_leaves(nbrs)):
        arrays[f"nbrs_{k}"] = np.asarray(leaf)
    arrays["alloc_position"] = np.asarray(alloc_position)
    meta = {
        "format_version": FORMAT_VERSION,
        "fingerprint": fp,
        "alloc_extra": int(alloc_extra),
        "next_save": next_save,
        "counters": {k: stats[k] for k in _COUNTERS},
        "num_nbr_leaves": len(jax.tree_util.tree_leaves(nbrs)),
    }
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    return atomic_savez(path, arrays)


def load_checkpoint(path, *, search, fp, dtype):
    """Read a checkpoint; returns ``(state, nbrs, alloc_position, alloc_extra, counters,
    next_save)``. Raises ``ValueError`` if it belongs to another scene, params, dtype or end
    time."""
    import jax.numpy as jnp

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}; run with checkpoint_every first")
    with np.load(path) as z:
        meta = json.loads(bytes(z["meta"]).decode())
        check_format(meta.get("format_version"), path)
        if meta["fingerprint"] != fp:
            raise ValueError(
                f"checkpoint {path} was written by a different run (scene, config, params, "
                "dtype, t_end or chunk_steps differ); resume with exactly the same arguments"
            )
        state = State(**{f: jnp.asarray(z[f"state_{f}"]) for f in _STATE_FIELDS})
        alloc_position = jnp.asarray(z["alloc_position"], dtype)
        leaves = [jnp.asarray(z[f"nbrs_{k}"]) for k in range(meta["num_nbr_leaves"])]
    template = search.allocate(alloc_position, extra_capacity=meta["alloc_extra"])
    t_leaves, treedef = jax.tree_util.tree_flatten(template)
    for a, b in zip(t_leaves, leaves):
        if a.shape != b.shape or a.dtype != b.dtype:
            raise ValueError(f"checkpoint {path}: the neighbour list does not match its recipe")
    nbrs = jax.tree_util.tree_unflatten(treedef, leaves)
    return state, nbrs, alloc_position, meta["alloc_extra"], meta["counters"], meta["next_save"]
