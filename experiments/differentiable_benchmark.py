"""What a gradient and a sweep cost: forward vs forward+backward, memory, sweep throughput.

* Default Sod (100 particles along the tube, t = 0.2): wall time of the forward run (host driver,
  and the pure rollout that ``jax.grad`` differentiates) and of ``jax.value_and_grad`` of the L1
  density error with respect to the artificial-viscosity parameters; compile time is kept apart
  (each program is compiled, run once, then timed). The ratio gradient/forward is the figure the
  differentiable issue targets (at most 5x).
* Peak memory of the gradient program with and without ``jax.checkpoint`` on every step, from
  XLA's compiled memory analysis (temporary + argument + output bytes of the one program).
* Sweeps: simulations per second for batch sizes 1, 4 and 16 through ``mpsas_jax.sweep`` (one
  compiled, vmapped program) against running the same simulations one by one with
  ``mpsas_jax.simulate``; Sod at ``--sweep-resolution`` particles (default 50) to t = 0.2.

Writes ``experiments/differentiable_benchmark.json`` and ``differentiable_benchmark.png``::

    python experiments/differentiable_benchmark.py [--sweep-resolution 50]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.differentiable import plan, rollout  # noqa: E402
from mpsas_jax.riemann import sample  # noqa: E402

HERE = Path(__file__).resolve().parent


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def l1(scene, state):
    lo, hi = scene.reference.x_range
    x_ref = np.linspace(lo, hi, 4001)
    rho_ref = jnp.asarray(sample(scene.reference, x_ref, scene.t_end)[0])
    x = state.position[:, 0]
    inside = (state.kind == m.FLUID) & (x >= lo) & (x <= hi)
    err = jnp.abs(state.density - jnp.interp(x, jnp.asarray(x_ref), rho_ref))
    return jnp.sum(jnp.where(inside, err, 0.0)) / jnp.sum(inside)


def timed(fn, *args, repeats=2):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return out, first, best


def gradient_costs(scene):
    t_end = scene.t_end
    sizes = plan(scene, t_end, jnp.float64)
    host = m.simulate(scene, t_end)  # compile (cached), then time
    t0 = time.perf_counter()
    host = m.simulate(scene, t_end)
    host_s = time.perf_counter() - t0
    out = {"particles": int(scene.state.position.shape[0]), "steps": host.stats["steps"]}
    out["scan_steps"] = sizes.steps
    out["host_forward_s"] = host_s
    p0 = scene.params.astype(np.float64)
    for remat in (True, False):
        sc = dataclasses.replace(scene, config=scene.config.replace(checkpoint=remat))

        def forward(a, b, sc=sc):
            st, ok = rollout(
                sc,
                p0.replace(av_alpha=a, av_beta=b),
                t_end,
                steps=sizes.steps,
                capacity=sizes.capacity,
            )
            return l1(sc, st)

        fwd = jax.jit(forward)
        vg = jax.jit(jax.value_and_grad(forward, argnums=(0, 1)))
        args = (jnp.asarray(1.0), jnp.asarray(2.0))
        tc = time.perf_counter()
        vg_c = vg.lower(*args).compile()
        compile_grad = time.perf_counter() - tc
        mem = vg_c.memory_analysis()
        peak = None
        if mem is not None:
            peak = int(
                mem.temp_size_in_bytes + mem.argument_size_in_bytes + mem.output_size_in_bytes
            )
        key = "checkpointed" if remat else "no_checkpoint"
        entry = {"grad_program_peak_bytes": peak, "grad_compile_s": compile_grad}
        try:
            (val, grads), _, vg_s = timed(vg_c, *args, repeats=1)
        except jax.errors.JaxRuntimeError as e:  # without checkpointing it may not fit
            entry["run"] = f"failed: {str(e).splitlines()[0][:200]}"
            out[key] = entry
            print(key, entry, flush=True)
            continue
        entry.update(forward_plus_backward_s=vg_s, loss=float(val), grad=[float(g) for g in grads])
        if remat:
            fwd_c = fwd.lower(*args).compile()
            _, _, fwd_s = timed(fwd_c, *args, repeats=1)
            entry["rollout_forward_s"] = fwd_s
            entry["grad_over_forward"] = vg_s / fwd_s
            entry["grad_over_host_forward"] = vg_s / host_s
        out[key] = entry
        print(key, entry, flush=True)
    return out


def sweep_costs(resolution, batches=(1, 4, 16)):
    sc = m.scenes.shock_tube(resolution=resolution)
    rows = []
    rng = np.random.default_rng(0)
    for b in batches:
        alphas = rng.uniform(0.5, 2.0, b)
        p = sc.params.replace(av_alpha=alphas)
        m.sweep(sc, sc.t_end, p)  # compile (cached per shape inside jit)
        r = m.sweep(sc, sc.t_end, p)
        sweep_s = r.stats["wall_time_s"]
        m.simulate(sc, sc.t_end, params=sc.params.replace(av_alpha=float(alphas[0])))
        t0 = time.perf_counter()
        for a in alphas:
            m.simulate(sc, sc.t_end, params=sc.params.replace(av_alpha=float(a)))
        loop_s = time.perf_counter() - t0
        row = {
            "batch": b,
            "sweep_s": sweep_s,
            "sweep_compile_s": r.stats["compile_time_s"],
            "loop_s": loop_s,
            "sweep_sims_per_s": b / sweep_s,
            "loop_sims_per_s": b / loop_s,
        }
        rows.append(row)
        print(row, flush=True)
    return {"resolution": resolution, "particles": int(sc.state.position.shape[0]), "rows": rows}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sweep-resolution", type=int, default=50)
    args = ap.parse_args()
    scene = m.scenes.shock_tube()
    out = {
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "device": str(jax.devices()[0])},
        "dtype": "float64",
        "sod_gradient": gradient_costs(scene),
        "sweep": sweep_costs(args.sweep_resolution),
    }
    (HERE / "differentiable_benchmark.json").write_text(json.dumps(out, indent=2))

    g = out["sod_gradient"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    labels = [
        "forward\n(host driver)",
        "forward\n(rollout)",
        "fwd+bwd\n(checkpointed)",
        "fwd+bwd\n(no checkpoint)",
    ]
    nc = g["no_checkpoint"]
    vals = [
        g["host_forward_s"],
        g["checkpointed"]["rollout_forward_s"],
        g["checkpointed"]["forward_plus_backward_s"],
        nc.get("forward_plus_backward_s", 0.0),
    ]
    bars = ax[0].bar(labels, vals)
    if "forward_plus_backward_s" not in nc:
        gb = (nc["grad_program_peak_bytes"] or 0) / 1e9
        ax[0].text(bars[3].get_x(), 0.5, f"not run:\nneeds {gb:.0f} GB", fontsize=8)
    ax[0].set_ylabel("wall time (s), compile excluded")
    ax[0].set_title(f"default Sod, {g['particles']} particles, {g['steps']} steps")
    rows = out["sweep"]["rows"]
    bs = [r["batch"] for r in rows]
    ax[1].plot(bs, [r["sweep_sims_per_s"] for r in rows], "o-", label="sweep (vmap)")
    ax[1].plot(bs, [r["loop_sims_per_s"] for r in rows], "s--", label="one by one")
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("batch size")
    ax[1].set_ylabel("simulations / s")
    ax[1].set_title(f"Sod, {out['sweep']['particles']} particles, t = 0.2")
    ax[1].legend()
    fig.suptitle(f"{out['machine']['cpu']} ({out['machine']['cores']} cores)", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "differentiable_benchmark.png", dpi=110)
    print("wrote", HERE / "differentiable_benchmark.json")


if __name__ == "__main__":
    main()
