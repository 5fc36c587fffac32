"""What accuracy costs in time: error against wall time for Sod and the dam break.

    python experiments/accuracy_vs_time.py     # about 25 minutes on 2 cores

For each run it records the error (Sod: L1 density error against the exact solution at
t = 0.2; dam break: mean relative deviation of the front from Martin & Moyce (1952) up to
T = t sqrt(2g/a) = 3.2, with both front measures of :mod:`mpsas_jax.validation`), the wall time
with the compile time kept apart, the particle count, steps, CG iterations per step and the
peak resident memory. Each run is its own subprocess, so its peak memory and compile time are
its own. The sweep is one factor at a time around the defaults (resolution at 5 levels for
Sod and 4 for the dam break, the CFL number at 3, the CG tolerance at 3, the preconditioner (Jacobi or multigrid at 30 and 40), the artificial
viscosity at the defaults (tuned by ``tune_artificial_viscosity.py``) and at the untuned
constants they started from (Monaghan's alpha = 1, beta = 2, switch 0.1, 0.2:
``av="monaghan"``), and float32), plus Sod at 800, Sod with the MPS scheme (``scheme="mps"``:
the MPS weight from a sharp start with conductivity, 50-400) and from a start blended over
two spacings (``smoothing=2``, 100-400), and a few cheap combinations, so that the Pareto
front of error against time is populated.

Writes ``accuracy_vs_time.json`` and ``accuracy_vs_time.png`` (Pareto plot) next to itself.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
T_FRONT = 3.2  # dimensionless end time of the dam-break front comparison

SOD = [
    *(dict(resolution=r) for r in (25, 50, 100, 200, 400)),
    *(dict(resolution=r, scheme="mps") for r in (50, 100, 200, 400)),
    *(dict(resolution=r, smoothing=2.0) for r in (100, 200, 400)),
    dict(resolution=800),
    dict(resolution=100, cfl=0.1),
    dict(resolution=100, cfl=0.4),
    dict(resolution=100, cg_tol=1e-4),
    dict(resolution=100, cg_tol=1e-6),
    dict(resolution=100, av="monaghan"),
    dict(resolution=200, av="monaghan"),
    dict(resolution=100, dtype="float32"),
    dict(resolution=50, cfl=0.4),
    dict(resolution=200, cfl=0.4),
]
DAM = [
    *(dict(resolution=r) for r in (10, 15, 20, 30)),
    dict(resolution=20, cfl=0.1),
    dict(resolution=20, cfl=0.4),
    dict(resolution=20, cg_tol=1e-4),
    dict(resolution=20, cg_tol=1e-8),
    dict(resolution=20, dtype="float32"),
    dict(resolution=30, cg_tol=1e-8),
    dict(resolution=15, cg_tol=1e-8),
    dict(resolution=30, preconditioner="multigrid"),
    dict(resolution=40, preconditioner="multigrid"),
    dict(resolution=40, preconditioner="jacobi"),
]


def run_one(scene_name, spec):
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import mpsas_jax as m
    from mpsas_jax import validation as val

    dtype = np.dtype(spec.get("dtype", "float64"))
    if scene_name == "sod":
        options = {k: spec[k] for k in ("smoothing",) if k in spec}
        if spec.get("scheme") == "mps":
            options.update(m.scenes.MPS_GAS)  # the MPS weight, sharp start, conductivity
        scene = m.scenes.shock_tube(resolution=spec["resolution"], **options)
        t_end = 0.2
    else:
        scene = m.scenes.dam_break(resolution=spec["resolution"], **m.scenes.PLAIN_LIQUID)
        a = scene.reference.a
        t_end = T_FRONT / math.sqrt(2 * scene.reference.g / a)
    changes = {k: spec[k] for k in ("cfl", "cg_tol") if k in spec}
    if "preconditioner" in spec:
        from benchmark import with_preconditioner  # experiments/ is on sys.path

        scene = with_preconditioner(scene, spec["preconditioner"])
    if changes:
        scene = scene.replace(config=scene.config.replace(**changes))
    params = scene.params
    if spec.get("av") == "monaghan":
        # the untuned constants the defaults were tuned from (tune_artificial_viscosity.py)
        params = params.replace(av_alpha=1.0, av_beta=2.0, av_alpha_min=0.1, av_decay=0.2)
    save_every = None if scene_name == "sod" else t_end / 40
    res = m.simulate(scene, t_end, params=params, dtype=dtype, save_every=save_every)
    st = res.stats
    out = dict(
        scene=scene_name,
        spec=spec,
        cfl=scene.config.cfl,
        cg_tol=scene.config.tolerance(dtype),
        dtype=str(dtype),
        num_particles=st["num_particles"],
        num_fluid=st["num_fluid"],
        steps=st["steps"],
        wall_s=st["wall_time_s"],
        compile_s=st["compile_time_s"],
        cg_iterations_per_step=st["cg_iterations_per_step"],
        cg_residual_max=st["cg_residual_max"],
        neighbor_rebuilds=st["neighbor_rebuilds"],
        neighbor_capacity=st["neighbor_capacity"],
        reallocations=st["reallocations"],
        peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    )
    if scene_name == "sod":
        errs = val.shock_tube_errors(res.state, scene)
        out["error"] = errs["l1_density"]
        out["errors"] = {k: v for k, v in errs.items() if isinstance(v, float)}
    else:
        fe = val.dam_break_front_errors(res.frames, scene)
        out["error"] = fe["front_deviation"]
        out["errors"] = {k: fe[k] for k in ("front_deviation", "front_deviation_connected")}
    return out


def label(spec):
    parts = [f"res {spec['resolution']}"]
    for k in (
        "scheme",
        "smoothing",
        "cfl",
        "cg_tol",
        "av",
        "dtype",
        "preconditioner",
    ):
        if k in spec:
            parts.append(f"{k} {spec[k]}")
    return ", ".join(parts)


def pareto(rows):
    """Runs not beaten on both error and wall time, by increasing time."""
    rows = sorted(rows, key=lambda r: (r["wall_s"], r["error"]))
    front, best = [], math.inf
    for r in rows:
        if r["error"] < best:
            front.append(r)
            best = r["error"]
    return front


def plot(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    titles = {
        "sod": "Sod, t = 0.2: L1 density error",
        "dam_break": f"dam break to T = {T_FRONT}: front deviation from Martin & Moyce",
    }
    markers = {
        "resolution": "o",
        "cfl": "s",
        "cg_tol": "^",
        "av": "D",
        "dtype": "v",
        "scheme": "P",
        "smoothing": "*",
    }
    for ax, name in zip(axes, ("sod", "dam_break"), strict=True):
        rows = [r for r in data["runs"][name] if "error" in r]
        for r in rows:
            kinds = ("smoothing", "scheme", "cfl", "cg_tol", "av", "dtype")
            kind = next((k for k in kinds if k in r["spec"]), None)
            ax.scatter(
                r["wall_s"],
                r["error"],
                marker=markers[kind or "resolution"],
                s=45,
                c=[r["spec"]["resolution"]],
                cmap="viridis",
                vmin=0,
                vmax=max(x["spec"]["resolution"] for x in rows),
                edgecolors="k",
                linewidths=0.5,
            )
            ax.annotate(
                label(r["spec"]),
                (r["wall_s"], r["error"]),
                fontsize=6,
                alpha=0.8,
                xytext=(3, 3),
                textcoords="offset points",
            )
        front = pareto(rows)
        ax.plot(
            [r["wall_s"] for r in front],
            [r["error"] for r in front],
            "r-",
            lw=1,
            label="Pareto front",
        )
        for kind, mk in markers.items():
            ax.scatter([], [], marker=mk, c="w", edgecolors="k", label=f"varies {kind}")
        ax.set(
            xscale="log",
            yscale="log",
            xlabel="wall time, compile excluded (s)",
            ylabel="error",
            title=titles[name],
        )
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)

    def machine(name):  # the machine each scene's runs were made on (``--only`` records it)
        dev = data.get("rerun", {}).get(name, data["device"])
        return f"{dev.get('cpu_model', dev['device_kind'])}, {dev['cpu_count']} cores"

    fig.suptitle("; ".join(f"{name}: {machine(name)}" for name in ("sod", "dam_break")), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def summarise(data, name):
    ok = [r for r in data["runs"][name] if "error" in r]
    best = min(r["error"] for r in ok)
    cheap = min((r for r in ok if r["error"] <= 1.1 * best), key=lambda r: r["wall_s"])
    data.setdefault("summary", {})[name] = dict(
        best_error=best,
        cheapest_within_10pct_of_best=dict(
            spec=cheap["spec"], error=cheap["error"], wall_s=cheap["wall_s"]
        ),
        pareto=[dict(spec=r["spec"], error=r["error"], wall_s=r["wall_s"]) for r in pareto(ok)],
    )


def run_spec(name, spec):
    """One run in its own subprocess; its row, or a ``failed`` row with the error."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, __file__, "--one", name, json.dumps(spec)],
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        print(f"{name} {label(spec)}: FAILED {proc.stderr[-300:]}", flush=True)
        return dict(scene=name, spec=spec, failed=proc.stderr[-1500:])
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    print(
        f"{name} {label(spec)}: error {row['error']:.4g}, {row['wall_s']:.1f} s "
        f"(+{row['compile_s']:.1f} s compile), N={row['num_particles']}, "
        f"{row['steps']} steps, {row['cg_iterations_per_step']:.1f} CG it/step "
        f"({time.perf_counter() - t0:.0f} s)",
        flush=True,
    )
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--one", nargs=2, metavar=("SCENE", "SPEC_JSON"), help=argparse.SUPPRESS)
    ap.add_argument(
        "--only",
        choices=("sod", "dam_break"),
        help="rerun one scene only, replacing its runs in accuracy_vs_time.json",
    )
    ap.add_argument(
        "--rerun",
        nargs=2,
        metavar=("SCENE", "SPEC_JSON"),
        help="rerun one run of accuracy_vs_time.json in place (after a fix), or add it",
    )
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(run_one(args.one[0], json.loads(args.one[1]))))
        return
    if args.rerun:
        name, spec = args.rerun[0], json.loads(args.rerun[1])
        path = HERE / "accuracy_vs_time.json"
        data = json.loads(path.read_text())
        rows = data["runs"][name]
        row = run_spec(name, spec)
        same = [i for i, r in enumerate(rows) if r["spec"] == spec]
        if same:
            rows[same[0]] = row
        else:
            rows.append(row)
        summarise(data, name)
        path.write_text(json.dumps(data, indent=2))
        plot(data, HERE / "accuracy_vs_time.png")
        return
    sys.path.insert(0, str(HERE))
    from benchmark import device_info

    data = dict(device=device_info(), t_front=T_FRONT, runs={})
    for name, specs in (("sod", SOD), ("dam_break", DAM)):
        if args.only and name != args.only:
            continue
        data["runs"][name] = [run_spec(name, spec) for spec in specs]
        summarise(data, name)
    path = HERE / "accuracy_vs_time.json"
    if args.only and path.exists():
        # one scene rerun (after a change to it): replace its runs and summary in the full
        # record and redraw the plot; the other scene's runs stay as they were
        full = json.loads(path.read_text())
        full["runs"][args.only] = data["runs"][args.only]
        full.setdefault("summary", {})[args.only] = data["summary"][args.only]
        full.setdefault("rerun", {})[args.only] = data["device"]
        data = full
    path.write_text(json.dumps(data, indent=2))
    plot(data, HERE / "accuracy_vs_time.png")
    print(json.dumps(data.get("summary", {}), indent=2))


if __name__ == "__main__":
    main()
