"""CG's preconditioners side by side, and the CG tolerance of the liquid chosen by measurement.

* ``sizes``: the dam break at 20, 40, 80 and 160 particles across the column (2k to 67k
  particles) from rest, with Jacobi and with the multigrid preconditioner
  (:class:`mpsas_jax.Multigrid`, the scene's own settings), in one process: CG iterations per
  step (mean and largest), the cost per particle-step of the run (compile excluded, reported
  as ``compile_s``), and the ratio of each from about 5k (resolution 40) to 67k particles.
  Every size runs the same simulated time for both; the largest runs fewer steps.
* ``tolerance``: the dam break to ``T = 2.8`` at resolutions 20 and 40 with the CG tolerance
  at 1e-4, 1e-6 and 1e-8 (the float64 default): the front's deviation from Martin & Moyce
  (the validation measure), the largest difference of the front from the 1e-8 run's, the CG
  iterations per step and the wall time.

Writes ``preconditioners.json`` and ``preconditioners.png`` next to this file (about 5
minutes on the 2-core Xeon)::

    python experiments/preconditioners.py
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from benchmark import with_preconditioner  # noqa: E402  (experiments/ is on sys.path)
from differentiable_benchmark import cpu_name  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.validation import dam_break_front_errors  # noqa: E402

HERE = Path(__file__).resolve().parent
# (resolution, simulated seconds): about 180 / 180 / 140 / 30 steps
SIZES = ((20, 0.1), (40, 0.05), (80, 0.02), (160, 0.002))
TOLERANCES = (1e-4, 1e-6, 1e-8)


def run_size(resolution, t_end):
    base = m.scenes.dam_break(resolution=resolution, **m.scenes.PLAIN_LIQUID)
    out = dict(resolution=resolution, particles=base.num_particles, fluid=base.num_fluid)
    for name in ("jacobi", "multigrid"):
        r = m.simulate(with_preconditioner(base, name), t_end, progress=False)
        st = r.stats
        out[name] = dict(
            steps=int(st["steps"]),
            cg_iterations_per_step=float(st["cg_iterations_per_step"]),
            cg_iterations_max=int(st["cg_iterations_max"]),
            run_s=float(st["wall_time_s"]),
            compile_s=float(st["compile_time_s"]),
            us_per_particle_step=1e6 * st["wall_time_s"] / (st["steps"] * base.num_particles),
        )
        print(resolution, base.num_particles, name, out[name], flush=True)
    out["speedup"] = out["jacobi"]["run_s"] / out["multigrid"]["run_s"]
    return out


def growth(rows, name, key, lo=40, hi=160):
    by = {r["resolution"]: r[name][key] for r in rows}
    return by[hi] / by[lo]


def run_tolerance(resolution, tol):
    scene = m.scenes.dam_break(resolution=resolution, **m.scenes.PLAIN_LIQUID)
    scene = dataclasses.replace(scene, config=scene.config.replace(cg_tol=tol))
    a, g = scene.reference.a, scene.reference.g
    t_end = 2.8 / np.sqrt(2 * g / a)
    t0 = time.perf_counter()
    r = m.simulate(scene, t_end, save_every=0.05 / np.sqrt(2 * g / a), progress=False)
    wall = time.perf_counter() - t0
    fe = dam_break_front_errors(r.frames, scene)
    out = dict(
        resolution=resolution,
        tolerance=tol,
        front_deviation=float(fe["front_deviation"]),
        cg_iterations_per_step=float(r.stats["cg_iterations_per_step"]),
        steps=int(r.stats["steps"]),
        wall_s=wall,
        fronts=fe["fronts"].tolist(),
    )
    print({k: v for k, v in out.items() if k != "fronts"}, flush=True)
    return out


def tolerance_study():
    rows = [run_tolerance(res, tol) for res in (20, 40) for tol in TOLERANCES]
    for row in rows:
        ref = next(
            r for r in rows if r["resolution"] == row["resolution"] and r["tolerance"] == 1e-8
        )
        z, z_ref = np.array(row["fronts"]), np.array(ref["fronts"])
        n = min(len(z), len(z_ref))
        row["max_front_difference_from_1e-8"] = float(np.max(np.abs(z[:n] - z_ref[:n]) / z_ref[:n]))
        row["iterations_saved_vs_1e-8"] = (
            1 - row["cg_iterations_per_step"] / (ref["cg_iterations_per_step"])
        )
    return rows


def _plot(out, path):
    fig, ax = plt.subplots(1, 3, figsize=(16, 4.4))
    n = [r["particles"] for r in out["sizes"]]
    for name, style in (("jacobi", "o-"), ("multigrid", "s-")):
        ax[0].loglog(
            n, [r[name]["cg_iterations_per_step"] for r in out["sizes"]], style, label=name
        )
        ax[1].semilogx(
            n, [r[name]["us_per_particle_step"] for r in out["sizes"]], style, label=name
        )
    ax[0].set(xlabel="particles", ylabel="CG iterations per step", title="dam break from rest")
    ax[1].set(xlabel="particles", ylabel="microseconds per particle-step", ylim=(0, None))
    for a in ax[:2]:
        a.legend()
    for res in (20, 40):
        rows = [r for r in out["tolerance"] if r["resolution"] == res]
        ax[2].semilogx(
            [r["tolerance"] for r in rows],
            [100 * r["front_deviation"] for r in rows],
            "o-",
            label=f"resolution {res}",
        )
    ax[2].set(xlabel="CG tolerance", ylabel="front deviation from Martin & Moyce (%)")
    ax[2].legend()
    fig.suptitle(f"pressure solve: Jacobi against multigrid; {out['machine']['cpu']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    sizes = [run_size(res, t) for res, t in SIZES]
    out = dict(
        machine=dict(cpu=cpu_name(), cores=os.cpu_count(), device=str(jax.devices()[0])),
        sizes=sizes,
        growth_40_to_160={
            name: dict(
                iterations=growth(sizes, name, "cg_iterations_per_step"),
                cost_per_particle_step=growth(sizes, name, "us_per_particle_step"),
            )
            for name in ("jacobi", "multigrid")
        },
    )
    print(out["growth_40_to_160"], flush=True)
    out["tolerance"] = tolerance_study()
    (HERE / "preconditioners.json").write_text(json.dumps(out, indent=1))
    _plot(out, HERE / "preconditioners.png")
    print("wrote", HERE / "preconditioners.json", HERE / "preconditioners.png")


if __name__ == "__main__":
    main()
