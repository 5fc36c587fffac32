"""Performance benchmark: particle-steps per second against N with either preconditioner of the
pressure solve (Jacobi and multigrid side by side), the time of a step split into its parts, CG
iterations, compile time, peak memory, and the CG matrix-vector product against this machine's
memory bandwidth.

    python experiments/benchmark.py            # the full study (about 35 minutes on 2 cores)
    python experiments/benchmark.py --quick    # small sizes only (a smoke run)
    python experiments/benchmark.py --strip-only   # the 12-row Sod strip, 100 to 1600 long

Writes ``benchmark.json`` and ``benchmark.png`` next to this file (``benchmark_quick.*`` with
``--quick``). Every size runs in its own subprocess, so that its peak resident memory and its
compile time are its own. It runs unchanged on a GPU and records the device's name.

What is measured, per scene, size and preconditioner (``jacobi``: ``multigrid.Jacobi``;
``multigrid``: the scene's ``Multigrid``, which ``Automatic`` picks above its threshold):

* ``particle_steps_per_s``: ``N * steps / wall`` of a host-driven run (:func:`simulate`) after
  a warm-up run of the same shape (compile excluded, reported separately as ``compile_s``).
* ``split``: separately jitted pieces timed on the scene's state: one full step
  (``step_s``, taking ``cg_iterations``), the same step with ``cg_maxiter = 1`` (the
  difference over ``cg_iterations - 1`` is one CG iteration, ``cg_iteration_s``; times the
  iteration count it is the pressure solve, ``cg_s``; the rest is ``step_without_cg_s``) and
  one forced neighbour-list rebuild (``rebuild_s``).
* ``matvec``: one CG matrix-vector product on the scene's own neighbour list, timed in a
  ``fori_loop`` of repeats; the bytes it must move (neighbour indices, couplings, and four
  ``N``-vectors) over its time, against the copy bandwidth measured in the same process (the
  faster of a jitted XLA copy-and-scale and ``numpy.copyto`` of 512 MiB; on the 2-core Xeon the
  NumPy copy is about 3x the XLA one).
* ``strip``: the same measurements on the default 12-row Sod strip at 100, 200, 400, 800 and
  1600 particles along the tube (N from 1.3k to 19k): a strip thinner than three neighbour
  cells, whose rebuild cost per particle shows that the neighbour search stays linear in N.
* ``peak_rss_mb`` (the subprocess's maximum resident set) and XLA's own memory analysis of
  the compiled chunk, beside ``resources.estimate_bytes`` (``estimate_mb``).
* ``three_d`` (``--three-d-only`` reruns it alone): the dam break in 3D
  (``dim=3, periodic_span=True``) and in 2D at the same resolutions 8, 10, 14, 20 and 26
  (the same particles across the column): the cost per particle-step of each, their ratio,
  and the neighbour slots per particle; in 3D with either preconditioner (where they break
  even sets ``Automatic.threshold_3d``).

PySPH's dam break side by side with the project's is ``pysph_comparison.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# scene -> list of (label, builder kwargs); N grows about 4x per level
SIZES = {
    "dam_break": [
        dict(resolution=20),  # 1.9k particles
        dict(resolution=40),  # 5.3k
        dict(resolution=80),  # 17k
        dict(resolution=160),  # 61k
    ],
    # N grown by both the length and the height of the strip
    "shock_tube": [
        dict(resolution=100, rows=16),  # 1.7k
        dict(resolution=400, rows=16),  # 6.5k
        dict(resolution=400, rows=48),  # 20k
        dict(resolution=1600, rows=40),  # 65k
    ],
}
QUICK = {"dam_break": SIZES["dam_break"][:2], "shock_tube": SIZES["shock_tube"][:2]}
PRECONDITIONERS = ("jacobi", "multigrid")
# the default 12-row Sod strip, lengthened only: thinner than three neighbour cells across, so
# the search pads its box (NeighborSearch.search_box); the cost per particle-step must stay flat
STRIP = [dict(resolution=r) for r in (100, 200, 400, 800, 1600)]
# the dam break in 2D and 3D at the same particles across the column
THREE_D = [8, 10, 14, 20, 26]


def device_info():
    import jax

    dev = jax.devices()[0]
    info = dict(
        platform=dev.platform,
        device_kind=dev.device_kind,
        device_count=jax.device_count(),
        cpu_count=os.cpu_count(),
        python=platform.python_version(),
        jax=jax.__version__,
    )
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu_model"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        info["cpu_model"] = platform.processor()
    return info


def _median_time(fn, *args, repeats=5):
    import jax

    jax.block_until_ready(fn(*args))  # compile and warm
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def copy_bandwidth(mbytes=512):
    """Bytes per second of a jitted out-of-place copy-and-scale of a large float64 array (one
    read and one write per element)."""
    import jax
    import jax.numpy as jnp

    n = mbytes * 2**20 // 8
    a = jnp.arange(n, dtype=jnp.float64)
    f = jax.jit(lambda x: x * 1.000001)
    t = _median_time(f, a, repeats=7)
    return 2 * n * 8 / t


def numpy_copy_bandwidth(mbytes=512):
    """The same with ``numpy.copyto`` (one thread), as a cross-check of the XLA figure."""
    import numpy as np

    a = np.arange(mbytes * 2**20 // 8, dtype=np.float64)
    b = np.empty_like(a)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        np.copyto(b, a)
        times.append(time.perf_counter() - t0)
    return 2 * a.nbytes / sorted(times)[3]


def one(scene_name, kwargs, steps):
    """The measurements for one scene and size (runs in a subprocess)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import mpsas_jax as m
    from mpsas_jax.driver import compiled_chunk
    from mpsas_jax.neighbors import build_pairs
    from mpsas_jax.pressure import PressureSystem
    from mpsas_jax.resources import estimate_bytes
    from mpsas_jax.rollout import neighbor_search
    from mpsas_jax.step import make_step

    kwargs = dict(kwargs)
    precond_name = kwargs.pop("preconditioner", None)
    # the liquid scenes as measured: plain MPS (``options`` records the sizes only)
    plain = m.scenes.PLAIN_LIQUID if scene_name in ("dam_break", "hydrostatic") else {}
    scene = getattr(m.scenes, scene_name)(**{**plain, **kwargs})
    if precond_name is not None:
        scene = with_preconditioner(scene, precond_name)
    n = int(scene.state.position.shape[0])
    chunk = min(steps, scene.config.chunk_steps)
    t_big = 1e3 * float(scene.t_end)  # never reached: the run is cut by max_steps
    warm = m.simulate(scene, t_big, max_steps=chunk, chunk_steps=chunk)
    res = m.simulate(scene, t_big, max_steps=steps, chunk_steps=chunk)
    st = res.stats
    out = dict(
        scene=scene_name,
        options=kwargs,
        preconditioner=precond_name or "default",
        num_particles=n,
        num_fluid=st["num_fluid"],
        steps=st["steps"],
        wall_s=st["wall_time_s"],
        compile_s=warm.stats["compile_time_s"],
        particle_steps_per_s=st["particle_steps_per_s"],
        cg_iterations_per_step=st["cg_iterations_per_step"],
        cg_iterations_max=st["cg_iterations_max"],
        neighbor_capacity=st["neighbor_capacity"],
        neighbor_rebuilds=st["neighbor_rebuilds"],
        reallocations=st["reallocations"],
    )

    # XLA's memory analysis of the compiled chunk
    config, domain = scene.config, scene.domain
    search = neighbor_search(config, domain)
    state = res.state
    nbrs = search.allocate(state.position)
    t_big_arr = jnp.asarray(t_big, state.position.dtype)
    args = (state, nbrs, scene.params, t_big_arr, t_big_arr)  # as the driver calls it
    compiled, _ = compiled_chunk(config, domain, chunk, args)
    try:
        ma = compiled.memory_analysis()
        out["xla_memory_mb"] = dict(
            arguments=ma.argument_size_in_bytes / 2**20,
            outputs=ma.output_size_in_bytes / 2**20,
            temporaries=ma.temp_size_in_bytes / 2**20,
        )
    except Exception as err:  # not every backend reports it
        out["xla_memory_mb"] = str(err)

    # the split of one step
    dt = jnp.asarray(0.5 * st["dt_min"], state.position.dtype)
    step = jax.jit(make_step(config, domain))
    step1 = jax.jit(make_step(config.replace(cg_maxiter=1), domain))
    t_step = _median_time(step, state, nbrs.idx, scene.params, dt)
    t_step1 = _median_time(step1, state, nbrs.idx, scene.params, dt)
    its = int(step(state, nbrs.idx, scene.params, dt)[1].cg_iterations)
    # the step with one CG iteration; the other its - 1 iterations cost t_step - t_step1
    per_it = max(t_step - t_step1, 0.0) / max(its - 1, 1)
    shift = np.zeros(config.dim)
    shift[0] = search.skin
    moved = state.position + jnp.asarray(shift, state.position.dtype)
    # a list whose reference positions lie one skin away: the update must rebuild it
    stale = nbrs.set(reference_position=moved)
    rebuild = jax.jit(search.update)
    t_rebuild = _median_time(rebuild, state.position, stale)
    per_step_chunk = st["wall_time_s"] / max(st["steps"], 1)
    out["split"] = dict(
        chunk_per_step_s=per_step_chunk,
        step_s=t_step,
        cg_iterations=its,
        cg_s=per_it * its,
        cg_iteration_s=per_it,
        step_without_cg_s=t_step - per_it * its,
        rebuild_s=t_rebuild,
    )

    # the CG matrix-vector product on this neighbour list, against the copy bandwidth
    pairs = build_pairs(state.position, nbrs.idx, domain)
    re = config.cutoff
    r = jnp.sqrt(jnp.where(pairs.valid, pairs.r2, 1.0))
    w = jnp.where(pairs.valid & (r < re), re / r - 1.0, 0.0)
    k = int(nbrs.idx.shape[-1])
    system = PressureSystem(
        j=pairs.j,
        coupling=w,
        kappa=jnp.full((n,), 1e-3),
        active=jnp.ones((n,)),
        rhs=jnp.ones((n,)),
    )
    reps = 50

    @jax.jit
    def many(sys_, x):
        return jax.lax.fori_loop(0, reps, lambda i, v: 1e-3 * sys_.matvec(v), x)

    t_mv = _median_time(many, system, jnp.ones((n,))) / reps
    idx_bytes = np.dtype(pairs.j.dtype).itemsize
    bytes_mv = n * k * (idx_bytes + 8) + 4 * n * 8
    bw_xla, bw_np = copy_bandwidth(), numpy_copy_bandwidth()
    bw = max(bw_xla, bw_np)  # the machine's copy bandwidth: the faster of the two copies
    out["matvec"] = dict(
        neighbor_slots=k,
        bytes=int(bytes_mv),
        time_s=t_mv,
        bytes_per_s=bytes_mv / t_mv,
        copy_bytes_per_s=bw,
        xla_copy_bytes_per_s=bw_xla,
        numpy_copy_bytes_per_s=bw_np,
        # the matvec's arrays fit in the CPU caches at small N: the fraction can exceed 1 there
        working_set_mb=bytes_mv / 2**20,
        fraction_of_copy_bandwidth=bytes_mv / t_mv / bw,
    )
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["estimate_mb"] = estimate_bytes(n, config) / 2**20
    return out


def with_preconditioner(scene, name):
    """``scene`` whose pressure solve uses ``name``: ``"jacobi"`` or ``"multigrid"`` (the
    scene's own multigrid settings, those its ``Automatic`` holds). The experiments that
    compare the two preconditioners share it."""
    import dataclasses

    from mpsas_jax.multigrid import Automatic, Jacobi, Multigrid

    current = scene.config.preconditioner
    if name == "jacobi":
        chosen = Jacobi()
    elif name == "multigrid":
        chosen = current.multigrid if isinstance(current, Automatic) else Multigrid()
    else:
        raise ValueError(f"preconditioner must be 'jacobi' or 'multigrid', got {name!r}")
    return dataclasses.replace(scene, config=scene.config.replace(preconditioner=chosen))


def _subprocess(args):
    cmd = [sys.executable, __file__, *args]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr[-2000:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _levels(name, levels, steps):
    """:func:`one` for every size of ``levels``, each in its own subprocess."""
    rows = []
    for kw in levels:
        t0 = time.perf_counter()
        row = _subprocess(["--one", name, json.dumps(kw), "--steps", str(steps)])
        rows.append(row)
        print(
            f"{name} {kw}: "
            + (
                row["error"][-300:]
                if "error" in row
                else f"N={row['num_particles']} {row['particle_steps_per_s']:.3g} "
                f"particle-steps/s, {row['cg_iterations_per_step']:.1f} CG it/step, "
                f"matvec {row['matvec']['fraction_of_copy_bandwidth']:.2f} of copy bw"
            )
            + f" ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    return rows


def three_d(steps):
    """The dam break in 3D (periodic span) and 2D at each resolution of :data:`THREE_D`; in 3D
    with either preconditioner (``3d_jacobi``, ``3d_multigrid``), and as ``3d`` the one
    ``multigrid.Automatic`` picks for that size; in 2D the median of three runs."""
    from mpsas_jax.multigrid import Automatic

    rows = []
    for res in THREE_D:
        # thirty 2D steps take 0.1-0.5 s, so one timing moves by up to 1.6x between sizes: the
        # 2D figure is the median of three runs (each in its own process)
        runs = [_levels("dam_break", [dict(resolution=res)], steps)[0] for _ in range(3)]
        timed = sorted((r for r in runs if "error" not in r), key=lambda r: r["wall_s"])
        pair = {"2d": timed[len(timed) // 2] if timed else runs[0]}
        pair["2d"]["wall_s_runs"] = [r.get("wall_s") for r in runs]
        for name in PRECONDITIONERS:
            kw = dict(resolution=res, dim=3, periodic_span=True, preconditioner=name)
            pair[f"3d_{name}"] = _levels("dam_break", [kw], steps)[0]
        n3 = pair["3d_jacobi"].get("num_particles", 0)
        pair["3d"] = pair["3d_multigrid" if Automatic().chooses_multigrid(n3, 3) else "3d_jacobi"]
        ok = all("error" not in r for r in pair.values())
        us = (
            {k: 1e6 * r["wall_s"] / (r["steps"] * r["num_particles"]) for k, r in pair.items()}
            if ok
            else None
        )
        rows.append(
            dict(
                resolution=res,
                **pair,
                us_per_particle_step=us,
                cost_ratio_3d_over_2d=us["3d"] / us["2d"] if ok else None,
                slots_ratio_3d_over_2d=(
                    pair["3d"]["neighbor_capacity"] / pair["2d"]["neighbor_capacity"]
                    if ok
                    else None
                ),
            )
        )
    return rows


def _three_d_panel(ax, rows, machine=""):
    rows = [r for r in rows if r["cost_ratio_3d_over_2d"] is not None]
    res = [r["resolution"] for r in rows]
    for key, label, style in (
        ("2d", "2D", "o-"),
        ("3d_jacobi", "3D, Jacobi", "s-"),
        ("3d_multigrid", "3D, multigrid", "^--"),
    ):
        ax.plot(res, [r["us_per_particle_step"][key] for r in rows], style, label=label)
    ax.set(
        xlabel="dam-break resolution (particles across the column)",
        ylabel="µs per particle-step",
        title=f"dam break: 3D against 2D ({machine})" if machine else "dam break: 3D against 2D",
        ylim=(0, None),
    )


def _strip_panel(ax, strip):
    """µs per particle-step of the 12-row strip against the particles along the tube."""
    rows = [r for r in strip["rows"] if "error" not in r]
    res = [r["options"]["resolution"] for r in rows]
    us = [1e6 * r["wall_s"] / (r["steps"] * r["num_particles"]) for r in rows]
    rebuild = [1e6 * r["split"]["rebuild_s"] / r["num_particles"] for r in rows]
    ax.semilogx(res, us, "o-", label="step (chunk)")
    ax.semilogx(res, rebuild, "s--", label="one list rebuild")
    ax.set(
        xlabel="particles along the tube (12 rows)",
        ylabel="µs per particle(-step)",
        title="Sod strip: neighbour search stays linear",
        ylim=(0, None),
    )


def _style(name):
    """Line style of a throughput series ``"<scene> (<preconditioner>)"``: a colour per scene,
    solid for multigrid, dashed for Jacobi."""
    colour = "C1" if name.startswith("shock_tube") else "C0"
    return dict(color=colour, ls="--" if "jacobi" in name else "-", marker="o")


def plot(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 6, figsize=(30, 4.2))
    for name, rows in data["throughput"].items():
        rows = [r for r in rows if "error" not in r]
        n = [r["num_particles"] for r in rows]
        us = [1e6 * r["wall_s"] / (r["steps"] * r["num_particles"]) for r in rows]
        kw = dict(_style(name), label=name)
        axes[0].loglog(n, [r["particle_steps_per_s"] for r in rows], **kw)
        axes[1].semilogx(n, us, **kw)
        axes[2].loglog(n, [r["cg_iterations_per_step"] for r in rows], **kw)
        axes[3].semilogx(n, [r["matvec"]["fraction_of_copy_bandwidth"] for r in rows], **kw)
    dev = data["device"]
    axes[0].set(
        xlabel="particles N",
        ylabel="particle-steps / s",
        title=f"throughput ({dev.get('cpu_model', dev['device_kind'])[:40]})",
    )
    axes[1].set(
        xlabel="particles N",
        ylabel="µs per particle-step",
        title="per-particle cost",
        ylim=(0, None),
    )
    axes[2].set(xlabel="particles N", ylabel="CG iterations per step", title="pressure solve")
    axes[3].set(
        xlabel="particles N",
        ylabel="matvec bytes/s ÷ copy bytes/s",
        title="CG matvec vs copy bandwidth",
        ylim=(0, None),
    )
    if "strip" in data:
        _strip_panel(axes[4], data["strip"])
    else:
        axes[4].set_visible(False)
    if "three_d" in data:
        dev3 = data["three_d"].get("device", {})
        _three_d_panel(axes[5], data["three_d"]["rows"], dev3.get("cpu_model", "")[:40])
    else:
        axes[5].set_visible(False)
    for ax in axes:
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the two smallest sizes only")
    ap.add_argument("--steps", type=int, default=30, help="timed steps per size")
    ap.add_argument("--one", nargs=2, metavar=("SCENE", "KWARGS_JSON"), help=argparse.SUPPRESS)
    ap.add_argument("--plot-only", action="store_true", help="redraw benchmark.png from the JSON")
    ap.add_argument(
        "--strip-only",
        action="store_true",
        help="rerun only the 12-row shock-tube strip (100 to 1600 along the tube) into the JSON",
    )
    ap.add_argument(
        "--three-d-only",
        action="store_true",
        help="rerun only the 3D-against-2D dam break into the JSON",
    )
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one(args.one[0], json.loads(args.one[1]), args.steps)))
        return
    if args.plot_only:
        plot(json.loads((HERE / "benchmark.json").read_text()), HERE / "benchmark.png")
        return
    if args.three_d_only:
        data = json.loads((HERE / "benchmark.json").read_text())
        data["three_d"] = dict(device=device_info(), rows=three_d(args.steps))
        (HERE / "benchmark.json").write_text(json.dumps(data, indent=2))
        plot(data, HERE / "benchmark.png")
        return
    if args.strip_only:
        data = json.loads((HERE / "benchmark.json").read_text())
        data["strip"] = dict(device=device_info(), rows=_levels("shock_tube", STRIP, args.steps))
        (HERE / "benchmark.json").write_text(json.dumps(data, indent=2))
        plot(data, HERE / "benchmark.png")
        return
    sizes = QUICK if args.quick else SIZES
    data = dict(device=device_info(), steps=args.steps, throughput={})
    for name, levels in sizes.items():
        for pc in PRECONDITIONERS:
            sized = [dict(kw, preconditioner=pc) for kw in levels]
            data["throughput"][f"{name} ({pc})"] = _levels(name, sized, args.steps)
    if not args.quick:
        data["strip"] = dict(device=data["device"], rows=_levels("shock_tube", STRIP, args.steps))
        data["three_d"] = dict(device=data["device"], rows=three_d(args.steps))
    stem = "benchmark_quick" if args.quick else "benchmark"
    (HERE / f"{stem}.json").write_text(json.dumps(data, indent=2))
    plot(data, HERE / f"{stem}.png")
    print(f"wrote {HERE / (stem + '.json')} and .png")


if __name__ == "__main__":
    main()
