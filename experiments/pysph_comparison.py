"""PySPH's 2D dam break and the project's equivalent, side by side on this machine.

PySPH (1.0b2, its ``dam_break_2d`` example: a 1 m x 2 m column, spacing 0.03 m, to t = 0.7 s,
two OpenMP threads) and ``mpsas_jax.scenes.dam_break(column=(1, 2), tank=(4, 4))`` at a
resolution whose fluid particle count is within 10% of PySPH's, with Jacobi and with
multigrid, in the same run. Each is timed twice by its own run time: PySPH's reported "Run
took" after a first run (which builds its Cython extensions once, into PySPH's cache), the
project's ``stats["wall_time_s"]`` (compile apart). Both fronts are measured against Martin &
Moyce (1952) with the project's front measure (the farthest fluid particle from the back wall
plus half a spacing), on the project's frames 0.02 s apart and PySPH's every 50 steps.

PySPH is not a dependency of the project. Install it once into its own environment (a Cython
build, about 3 minutes)::

    python -m venv experiments/.pysph-venv
    experiments/.pysph-venv/bin/pip install pysph==1.0b2 matplotlib

(the example's post-processing imports matplotlib), then run::

    python experiments/pysph_comparison.py [--pysph-python experiments/.pysph-venv/bin/python]

Writes ``pysph_comparison.json`` and ``pysph_comparison.png`` next to this file. Without PySPH
the script says how to install it and runs the project's half only.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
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
from mpsas_jax import validation as val  # noqa: E402

HERE = Path(__file__).resolve().parent
DX, T_END, SAVE = 0.03, 0.7, 0.02
A, G = 1.0, 9.81
# reads a PySPH output folder: the fluid's largest x in every saved frame
FRONTS = """
import glob, json, sys
from pysph.solver.utils import load
rows = []
for f in sorted(glob.glob(sys.argv[1] + '/dam_break_2d_[0-9]*.*')):
    if not f.endswith(('.npz', '.hdf5')):
        continue
    d = load(f)
    fl = d['arrays']['fluid']
    sd = d['solver_data']
    rows.append((float(sd['t']), float(fl.x.max()), float(fl.x.min()), int(sd.get('count', -1))))
print(json.dumps(sorted(rows)))
"""


def reference():
    """The project's scene of PySPH's set-up (its reference holds a, g and the tank)."""
    return m.scenes.dam_break(
        column=(A, 2.0 * A), tank=(4.0 * A, 4.0 * A), resolution=10, **m.scenes.PLAIN_LIQUID
    ).reference


def _took(text, what):
    """PySPH's own ``<what> took: X secs`` figure from its output."""
    for line in text.splitlines():
        if line.startswith(f"{what} took:"):
            return float(line.split(":")[1].split()[0])
    return None


def _pysph_run(python, env, out_dir, freq=None):
    cmd = [python, _cli(python), "run", "dam_break_2d", "--dx", str(DX), "--tf", str(T_END)]
    cmd += ["--openmp", "-d", out_dir] + ([] if freq is None else ["--pfreq", str(freq)])
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    text = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise RuntimeError(text[-2000:])
    return dict(wall_s=wall, setup_s=_took(text, "Setup"), run_s=_took(text, "Run"), text=text)


def pysph_half(python):
    """Three timed runs of PySPH's example (the first also builds its Cython extensions) and
    the front from a fourth that saves often. PySPH reports its own set-up and run times; the
    wall time adds Python's start-up."""
    env = dict(os.environ, OMP_NUM_THREADS="2")
    runs = []
    try:
        for k in range(3):
            out_dir = tempfile.mkdtemp(prefix="pysph_db_")
            # one output at the end only: the timed runs write no frames
            r = _pysph_run(python, env, out_dir, freq=10**9)
            shutil.rmtree(out_dir, ignore_errors=True)
            runs.append({key: r[key] for key in ("wall_s", "setup_s", "run_s")})
            print(f"  PySPH run {k + 1}: {runs[-1]}", flush=True)
        front_dir = tempfile.mkdtemp(prefix="pysph_front_")
        r = _pysph_run(python, env, front_dir, freq=50)
    except RuntimeError as err:
        return dict(error=str(err), runs=runs)
    fluid = [
        int(w)
        for line in r["text"].splitlines()
        if "fluid:" in line
        for w in line.split()
        if w.isdigit()
    ]
    got = subprocess.run([python, "-c", FRONTS, front_dir], capture_output=True, text=True)
    shutil.rmtree(front_dir, ignore_errors=True)
    out = dict(
        first_run=runs[0],
        runs=runs[1:],
        runs_s=[x["run_s"] for x in runs[1:]],
        fluid_particles=fluid[0] if fluid else None,
    )
    if got.returncode != 0:
        out["front_error"] = got.stderr[-2000:]
        return out
    rows = json.loads(got.stdout.strip().splitlines()[-1])
    t, xmax, xmin, count = (np.array(v) for v in zip(*rows))
    # the project's measure: the farthest particle from the back wall (half a spacing
    # behind the first column of particles) plus its half spacing
    fronts = xmax + DX / 2 - (xmin[0] - DX / 2)
    dev = val.front_deviation(t, fronts, reference())
    out.update(
        frames=len(t),
        steps=int(count[-1]),
        times=t.tolist(),
        fronts=fronts.tolist(),
        front_deviation=dev["mean_relative_deviation"],
    )
    return out


def _cli(python):
    """PySPH's ``pysph`` command in the environment of ``python``."""
    return str(Path(python).parent / "pysph")


def project_half(resolution, preconditioner):
    scene = m.scenes.dam_break(
        column=(1.0, 2.0), tank=(4.0, 4.0), resolution=resolution, **m.scenes.PLAIN_LIQUID
    )
    default = scene.config.preconditioner
    scene = with_preconditioner(scene, preconditioner)
    out = dict(
        resolution=resolution,
        spacing_m=scene.config.l0,
        particles=scene.num_particles,
        fluid_particles=scene.num_fluid,
        preconditioner=preconditioner,
        the_default=(scene.num_particles > default.threshold) == (preconditioner == "multigrid"),
    )
    runs = []
    for k in range(2):
        r = m.simulate(scene, T_END, save_every=SAVE, progress=False)
        runs.append(float(r.stats["wall_time_s"]))
        if k == 0:
            out["compile_s"] = float(r.stats["compile_time_s"])
        print(f"  project run {k + 1}: {runs[-1]:.1f} s (+ compile)", flush=True)
    fe = val.dam_break_front_errors(r.frames, scene)
    out.update(
        runs_s=runs,
        steps=int(r.stats["steps"]),
        cg_iterations_per_step=float(r.stats["cg_iterations_per_step"]),
        times=np.array(fe["times"]).tolist(),
        fronts=np.array(fe["fronts"]).tolist(),
        front_deviation=float(fe["front_deviation"]),
    )
    return out


def _plot(out, path):
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.4))
    scale = np.sqrt(2 * G / A)
    for T, Z in val.martin_moyce().values():
        ax[0].plot(T, Z, "k.", ms=4)
    for key, label in (("project", "mpsas_jax"), ("pysph", "PySPH")):
        half = out.get(key, {})
        if "fronts" in half:
            ax[0].plot(np.array(half["times"]) * scale, np.array(half["fronts"]) / A, label=label)
    ax[0].set(
        xlabel="T = t sqrt(2g/a)",
        ylabel="Z / a",
        title="front, a = 1 m",
        xlim=(0, 3),
        ylim=(0.8, 4.2),
    )
    ax[0].legend()
    names, times = [], []
    for key, label in (("project", "mpsas_jax"), ("pysph", "PySPH")):
        half = out.get(key, {})
        if "runs_s" in half:
            names.append(label)
            times.append(min(half["runs_s"]))
    ax[1].bar(names, times)
    ax[1].set(ylabel=f"seconds to t = {T_END} s (best of two)")
    fig.suptitle(f"PySPH's dam break side by side; {out['machine']['cpu']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default = os.environ.get("PYSPH_PYTHON", str(HERE / ".pysph-venv" / "bin" / "python"))
    ap.add_argument("--pysph-python", default=default)
    ap.add_argument("--resolution", type=int, default=31)
    ap.add_argument(
        "--pysph-only", action="store_true", help="rerun PySPH's half into the existing JSON"
    )
    args = ap.parse_args()
    path = HERE / "pysph_comparison.json"
    if args.pysph_only:
        out = json.loads(path.read_text())
        out["pysph"] = pysph_half(args.pysph_python)
        _finish(out, path)
        return
    out = dict(machine=dict(cpu=cpu_name(), cores=os.cpu_count()), dx=DX, t_end=T_END)
    if Path(args.pysph_python).exists():
        print("PySPH", flush=True)
        out["pysph"] = pysph_half(args.pysph_python)
    else:
        print(
            f"PySPH not found at {args.pysph_python}; install it with\n"
            "  python -m venv experiments/.pysph-venv\n"
            "  experiments/.pysph-venv/bin/pip install pysph==1.0b2 matplotlib\n"
            "(or point --pysph-python / PYSPH_PYTHON at a Python that has it). "
            "Running the project's half only.",
            file=sys.stderr,
        )
    for name in ("multigrid", "jacobi"):
        print("project,", name, flush=True)
        out[f"project_{name}"] = project_half(args.resolution, name)
    out["project"] = min(
        (out["project_multigrid"], out["project_jacobi"]), key=lambda r: min(r["runs_s"])
    )
    _finish(out, path)


def _finish(out, path):
    """The time ratios, the JSON and the plot."""
    if "pysph" in out and out["pysph"].get("runs_s"):
        best = min(out["pysph"]["runs_s"])
        for name in ("multigrid", "jacobi"):
            out[f"time_ratio_{name}_over_pysph"] = min(out[f"project_{name}"]["runs_s"]) / best
    path.write_text(json.dumps(out, indent=1))
    _plot(out, HERE / "pysph_comparison.png")
    print({k: v for k, v in out.items() if not k.startswith(("pysph", "project"))})
    print("wrote", HERE / "pysph_comparison.json", HERE / "pysph_comparison.png")


if __name__ == "__main__":
    main()
