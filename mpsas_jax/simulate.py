"""The host driver: chunks of the pure rollout with checks between them.

``simulate`` runs :func:`mpsas_jax.rollout.make_chunk` chunk by chunk. After each chunk the host

* checks the neighbour-list overflow bit; on overflow it reallocates with more capacity and
  redoes the chunk from its start state (so no result is computed from an overflowed list);
* checks for NaN/inf and for fluid particles that left the box, and raises
  :class:`SimulationError` naming the step, time, quantity and particle;
* checks the CG residuals against ``Config.cg_check * Config.cg_tol`` and raises or warns
  (``on_cg_failure``);
* records frames and updates the progress bar.
"""

from __future__ import annotations

import dataclasses
import sys
import time as _time
import warnings
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .checkpoint import CHECKPOINT_NAME, fingerprint, load_checkpoint, save_checkpoint
from .differentiable import is_traced, plan, rollout
from .io import save_state
from .resources import check_memory
from .rollout import make_chunk, neighbor_search
from .state import FLUID, Params, State

__all__ = ["simulate", "Result", "Frame", "SimulationError", "CGConvergenceWarning"]


class SimulationError(RuntimeError):
    """A run produced an invalid state (NaN, escaped particle, unconverged solve).

    Attributes:
      last_good_state: the state at the end of the last chunk that passed every check.
    """

    def __init__(self, message, last_good_state=None):
        super().__init__(message)
        self.last_good_state = last_good_state


class CGConvergenceWarning(RuntimeWarning):
    """A pressure solve ended above the configured residual (``on_cg_failure='warn'``)."""


@dataclasses.dataclass(frozen=True)
class Frame:
    """A snapshot (NumPy arrays) taken at a chunk boundary."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    density: np.ndarray
    pressure: np.ndarray
    energy: np.ndarray
    kind: np.ndarray


@dataclasses.dataclass(frozen=True)
class Result:
    """Outcome of :func:`simulate`.

    Attributes:
      state: final :class:`~mpsas_jax.state.State`.
      stats: ``steps``, ``chunks``, ``reallocations``, ``neighbor_capacity``, ``cg_residual_max``,
        ``cg_iterations`` (total), ``cg_iterations_max`` (one step's worst),
        ``cg_iterations_per_step``, ``neighbor_rebuilds`` (steps that rebuilt the list),
        ``neighbor_occupancy`` (the most neighbours one particle had in any step; the
        capacity the run needed, below ``neighbor_capacity`` after reallocations), ``dt_min``,
        ``dt_max``, ``compile_time_s``,
        ``wall_time_s`` (run time without compile), ``particle_steps_per_s``.
      frames: snapshots recorded every ``save_every`` of simulated time (plus the first and last).
      scene: the scene that was run; params: the params used.
    """

    state: State
    stats: dict
    frames: list
    scene: Any
    params: Params


_CHUNKS: dict = {}


def _signature(args):
    leaves, tree = jax.tree_util.tree_flatten(args)
    return tree, tuple((jnp.shape(x), jnp.result_type(x)) for x in leaves)


def interactive() -> bool:
    """Whether a progress bar is wanted by default: stderr is a terminal, or the code runs in a
    Jupyter kernel; never when the ``CI`` environment variable is set or ``MPSAS_PROGRESS=0``
    (``MPSAS_PROGRESS=1`` forces it on)."""
    import os

    forced = os.environ.get("MPSAS_PROGRESS")
    if forced is not None:
        return forced not in ("0", "", "false", "False")
    if os.environ.get("CI"):
        return False
    if sys.stderr is not None and sys.stderr.isatty():
        return True
    shell = sys.modules.get("IPython")
    ip = shell.get_ipython() if shell is not None and hasattr(shell, "get_ipython") else None
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


def _progress_bar(total, desc):
    """A notebook widget bar where ipywidgets is installed, else a text bar on stderr."""
    kw = dict(
        total=float(total),
        desc=desc,
        dynamic_ncols=True,
        bar_format="{l_bar}{bar}| t = {n:.4g}/{total:.4g} [{elapsed}<{remaining}{postfix}]",
    )
    try:
        from tqdm.auto import tqdm

        return tqdm(**kw)
    except ImportError:  # a Jupyter kernel without ipywidgets ("IProgress not found")
        from tqdm.std import tqdm

        return tqdm(**kw)


def compiled_chunk(config, domain, steps, args, batched: bool = False, placement=None):
    """Ahead-of-time compiled chunk for these argument shapes; ``(fn, compile_seconds)``.

    Compiled programs are cached per (config, domain, chunk length, argument shapes, batched,
    device placement), so a second run of a scene of the same shape compiles nothing.
    """
    key = (config, domain, steps, _signature(args), batched, placement)
    fn = _CHUNKS.get(key)
    if fn is not None:
        return fn, 0.0
    tc = _time.perf_counter()
    fn = jax.jit(make_chunk(config, domain, steps, batched=batched)).lower(*args).compile()
    _CHUNKS[key] = fn
    return fn, _time.perf_counter() - tc


def _frame(state: State) -> Frame:
    return Frame(
        time=float(state.time),
        position=np.asarray(state.position),
        velocity=np.asarray(state.velocity),
        density=np.asarray(state.density),
        pressure=np.asarray(state.pressure),
        energy=np.asarray(state.energy),
        kind=np.asarray(state.kind),
    )


def check_cg(residuals, config, dtype, on_cg_failure, state, step0=0, member=None) -> float:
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
        warnings.warn(msg, CGConvergenceWarning, stacklevel=3)
    return worst


def _check_overlaps(state, nbrs, domain, config):
    """Refuse initial particle sets with duplicate or overlapping particles."""
    from .neighbors import build_pairs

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


def _check_inside(state, domain):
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


def _default_dtype():
    return jnp.zeros(()).dtype  # float64 when jax_enable_x64 is on, else float32


def check_params(params, scene) -> Params:
    """Validate the structure of a user-given params pytree."""
    if not isinstance(params, Params):
        raise ValueError(
            f"params must be a mpsas_jax.Params (e.g. scene.params.replace(av_alpha=0.5)), "
            f"got {type(params).__name__}"
        )
    d = scene.config.dim
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if isinstance(v, jax.core.Tracer):
            shape = v.shape
        else:
            try:
                arr = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"params.{f.name} must be a float (or a ({d},) vector for gravity), got {v!r}"
                ) from e
            shape = arr.shape
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"params.{f.name} must be finite, got {v!r}")
        want = (d,) if f.name == "gravity" else ()
        if shape != want:
            raise ValueError(f"params.{f.name} must have shape {want}, got {shape}")
    return params


def _nonfinite_rows(state: State):
    """``{quantity: (N,) bool}``: the particles with a non-finite entry in each quantity."""
    rows = {}
    for name in ("position", "velocity", "density", "pressure", "energy"):
        bad = ~np.isfinite(np.asarray(getattr(state, name)))
        rows[name] = bad if bad.ndim == 1 else bad.any(-1)
    return rows


def _first_bad(state: State):
    """(quantity, particle) of the first non-finite value, or None."""
    for name, bad in _nonfinite_rows(state).items():
        if bad.any():
            return name, int(np.argmax(bad))
    return None


def _next_multiple(t, every, tol):
    """The first multiple of ``every`` after ``t + tol`` (closed form: a ``save_every`` far
    below the step would otherwise cost one loop pass per multiple skipped)."""
    k = np.floor((t + tol) / every) + 1.0
    nxt = k * every
    return nxt if nxt > t + tol else nxt + every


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


def _simulate_traced(scene, t_end, params, dtype, scan_steps):
    sizes = plan(scene, t_end, dtype)
    steps = sizes.steps if scan_steps is None else int(scan_steps)
    if steps < 1:
        raise ValueError(f"scan_steps must be >= 1, got {steps}")
    state, ok = rollout(scene, params, t_end, steps=steps, capacity=sizes.capacity, dtype=dtype)
    stats = dict(ok=ok, scan_steps=steps, neighbor_capacity=sizes.capacity, dtype=str(dtype))
    with jax.ensure_compile_time_eval():
        first = _frame(scene.state.astype(dtype))
    return Result(state=state, stats=stats, frames=[first], scene=scene, params=params)


def simulate(
    scene,
    t_end: float | None = None,
    *,
    params: Params | None = None,
    dtype=None,
    chunk_steps: int | None = None,
    save_every: float | None = None,
    progress: bool | None = None,
    on_cg_failure: str = "raise",
    max_steps: int = 10_000_000,
    scan_steps: int | None = None,
    checkpoint_every: float | None = None,
    checkpoint_dir=None,
    resume: bool = False,
) -> Result:
    """Run ``scene`` to ``t_end`` and return a :class:`Result`.

    Args:
      scene: a :class:`~mpsas_jax.scenes.Scene`.
      t_end: end time (scene units); default ``scene.t_end``. The run ends exactly there.
      params: traced parameters (default ``scene.params``).
      dtype: float dtype of the run (default: float64 if ``jax_enable_x64`` else float32).
      chunk_steps: steps between host checks (default ``scene.config.chunk_steps``).
      save_every: record a :class:`Frame` every this much simulated time (None: first/last).
      progress: show a tqdm bar with the simulated time, steps, steps per second, CG
        iterations per step and the worst CG residual (default: :func:`interactive`).
      on_cg_failure: ``"raise"`` (default) or ``"warn"`` when a CG solve ends above
        ``cg_check * cg_tol``.
      max_steps: safety cap on the number of steps.
      checkpoint_every: write ``checkpoint_dir/checkpoint.npz`` (atomically) at the first chunk
        boundary after every this much simulated time, and at the end.
      checkpoint_dir: folder of the checkpoint; a failed run also saves its last good state
        there as ``last_good.npz``.
      resume: continue from ``checkpoint_dir/checkpoint.npz``. The checkpoint must come from a
        run with the same scene, params, dtype, ``t_end`` and ``chunk_steps`` (else
        ``ValueError``); the resumed run then equals the uninterrupted one bit for bit.
        ``frames`` start at the resumed state.
      scan_steps: traced mode only (see below): the fixed number of steps of the pure rollout
        (default: planned by one host run at ``scene.params``, plus 25%).

    Traced parameters: inside ``jax.grad``, ``jax.vmap`` or ``jax.jit`` (any leaf of ``params``
    a tracer), ``simulate`` runs :func:`mpsas_jax.differentiable.rollout`, one ``lax.scan`` of a
    fixed length with the neighbour capacity planned on the host. No host checks can run on
    traced values, so a run that overflowed, let a particle escape or did not reach ``t_end``
    returns a state of NaNs (``result.stats["ok"]`` is then False); frames hold only the
    initial state, and ``stats`` only ``ok``, ``scan_steps`` and ``neighbor_capacity``.
    """
    if on_cg_failure not in ("raise", "warn"):
        raise ValueError(f"on_cg_failure must be 'raise' or 'warn', got {on_cg_failure!r}")
    t_end = float(scene.t_end if t_end is None else t_end)
    if not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be > 0 and finite, got {t_end}")
    params = check_params(scene.params if params is None else params, scene)
    config, domain = scene.config, scene.domain
    steps = int(config.chunk_steps if chunk_steps is None else chunk_steps)
    if steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {steps}")
    dtype = _default_dtype() if dtype is None else jnp.dtype(dtype)
    if is_traced(params):
        return _simulate_traced(scene, t_end, params, dtype, scan_steps)
    check_memory(scene.num_particles, config, jnp.dtype(dtype).itemsize, what=f"{scene.name}")
    state = scene.state.astype(dtype)
    params = params.astype(dtype)
    if progress is None:
        progress = interactive()

    search = neighbor_search(config, domain)
    if checkpoint_every is not None and not (
        np.isfinite(checkpoint_every) and checkpoint_every > 0
    ):
        raise ValueError(f"checkpoint_every must be > 0 (simulated time), got {checkpoint_every}")
    if (checkpoint_every is not None or resume) and checkpoint_dir is None:
        raise ValueError("checkpoint_every and resume need checkpoint_dir (a folder)")
    ckpt_path = None if checkpoint_dir is None else Path(checkpoint_dir) / CHECKPOINT_NAME
    fp = fingerprint(scene, params, dtype, t_end, steps) if ckpt_path is not None else None
    alloc_position, alloc_extra = state.position, 0
    restored = None
    if resume:
        state, nbrs, alloc_position, alloc_extra, counters, saved_next = load_checkpoint(
            ckpt_path, search=search, fp=fp, dtype=dtype
        )
        restored = counters
    else:
        _check_inside(state, domain)
        nbrs = search.allocate(state.position)
        _check_overlaps(state, nbrs, domain, config)
    t_end_arr = jnp.asarray(t_end, dtype)
    t_end = float(t_end_arr)  # the end time as the run's dtype represents it

    frames = [_frame(state)]
    next_save = save_every if save_every else None
    if restored is not None and save_every:
        next_save = saved_next if saved_next is not None else next_save
    stats = dict(
        steps=0,
        chunks=0,
        reallocations=0,
        cg_residual_max=0.0,
        cg_iterations=0,
        cg_iterations_max=0,
        neighbor_rebuilds=0,
        neighbor_occupancy=0,
        dt_min=float("inf"),
        dt_max=0.0,
        compile_time_s=0.0,
        wall_time_s=0.0,
    )
    if restored is not None:
        stats.update(restored)
    next_ckpt = None
    if checkpoint_every is not None:
        next_ckpt = (np.floor(float(state.time) / checkpoint_every) + 1) * checkpoint_every

    def write_checkpoint():
        save_checkpoint(
            ckpt_path,
            state=state,
            nbrs=nbrs,
            alloc_position=alloc_position,
            alloc_extra=alloc_extra,
            stats=stats,
            next_save=next_save,
            fp=fp,
        )

    bar = None
    if progress:
        bar = _progress_bar(t_end, scene.name)
    t_start = _time.perf_counter()
    try:
        while float(state.time) < t_end and stats["steps"] < max_steps:
            cap = nbrs.idx.shape[-1]
            args = (state, nbrs, params, t_end_arr)
            chunk, seconds = compiled_chunk(config, domain, steps, args)
            stats["compile_time_s"] += seconds
            new_state, new_nbrs, out = chunk(state, nbrs, params, t_end_arr)
            if bool(out.overflow):
                need = search.grown_capacity(cap, [new_state.position])
                have = int(search.allocate(state.position).idx.shape[-1])
                extra = max(0, need - have)
                nbrs = search.allocate(state.position, extra_capacity=extra)
                alloc_position, alloc_extra = state.position, extra
                stats["reallocations"] += 1
                continue
            dts = np.asarray(out.info.dt)
            taken = int(np.sum(dts > 0))
            step0 = stats["steps"]
            bad = _first_bad(new_state)
            if bad is not None:
                raise SimulationError(
                    _nonfinite_message(bad, new_state, out.info, state, step0),
                    last_good_state=state,
                )
            if bool(out.escaped):
                pos = np.asarray(new_state.position)
                fluid = np.asarray(new_state.kind) == FLUID
                out_mask = np.asarray(domain.outside(jnp.asarray(pos))) & fluid
                k = int(np.argmax(out_mask))
                raise SimulationError(
                    f"fluid particle {k} left the domain [{domain.lower}, {domain.upper}) at "
                    "position "
                    f"{pos[k].tolist()} within steps {step0}..{step0 + taken} "
                    f"(t <= {float(new_state.time):.6g}); enlarge the tank/box or reduce dt.",
                    last_good_state=state,
                )
            worst = check_cg(out.info.cg_residual, config, dtype, on_cg_failure, state, step0)
            stats["cg_residual_max"] = max(stats["cg_residual_max"], worst)
            its = np.asarray(out.info.cg_iterations)[dts > 0]
            stats["cg_iterations"] += int(its.sum())
            stats["cg_iterations_max"] = max(stats["cg_iterations_max"], int(its.max(initial=0)))
            stats["neighbor_rebuilds"] += int(np.sum(np.asarray(out.info.neighbor_rebuilt)))
            occupancy = int(np.max(np.asarray(out.info.neighbor_occupancy)))
            stats["neighbor_occupancy"] = max(stats["neighbor_occupancy"], occupancy)
            if taken:
                stats["dt_min"] = min(stats["dt_min"], float(dts[dts > 0].min()))
                stats["dt_max"] = max(stats["dt_max"], float(dts.max()))
            if taken == 0 and float(new_state.time) < t_end:
                raise SimulationError(
                    f"the run made no progress at t = {float(state.time):.9g} < t_end = {t_end}"
                    " (time step underflow); report this with the scene",
                    last_good_state=state,
                )
            stats["steps"] += taken
            stats["chunks"] += 1
            state, nbrs = new_state, new_nbrs
            if next_ckpt is not None and float(state.time) >= next_ckpt - 1e-12 * t_end:
                write_checkpoint()
                next_ckpt = _next_multiple(float(state.time), checkpoint_every, 1e-12 * t_end)
            t_now = float(state.time)
            if next_save is not None and t_now >= next_save - 1e-12 * t_end:
                frames.append(_frame(state))
                next_save = _next_multiple(t_now, save_every, 1e-12 * t_end)
            if bar is not None:
                elapsed = _time.perf_counter() - t_start - stats["compile_time_s"]
                bar.n = min(t_now, t_end)
                bar.set_postfix(
                    steps=stats["steps"],
                    steps_per_s=f"{stats['steps'] / max(elapsed, 1e-9):.3g}",
                    cg_it=f"{its.mean() if its.size else 0:.1f}",
                    cg_res=f"{worst:.1e}",
                    refresh=False,
                )
                bar.refresh()
    except SimulationError as err:
        if checkpoint_dir is not None and err.last_good_state is not None:
            save_state(Path(checkpoint_dir) / "last_good.npz", err.last_good_state)
        raise
    finally:
        if bar is not None:
            bar.close()
    if next_ckpt is not None:
        write_checkpoint()
    if frames[-1].time != float(state.time):
        frames.append(_frame(state))
    stats["wall_time_s"] = _time.perf_counter() - t_start - stats["compile_time_s"]
    stats["neighbor_capacity"] = int(nbrs.idx.shape[-1])
    stats["num_particles"] = int(state.position.shape[0])
    stats["num_fluid"] = int(np.sum(np.asarray(state.kind) == FLUID))
    stats["cg_iterations_per_step"] = stats["cg_iterations"] / max(stats["steps"], 1)
    stats["particle_steps_per_s"] = (
        stats["num_particles"] * stats["steps"] / max(stats["wall_time_s"], 1e-12)
    )
    stats["dtype"] = str(dtype)
    return Result(state=state, stats=stats, frames=frames, scene=scene, params=params)
