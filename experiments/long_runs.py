"""Long runs: the resting tank for 10 s and the dam break to T = t sqrt(2g/a) = 10.

* ``hydrostatic``: the default tank (20 rows, 340 fluid particles) for 10 s, a frame every 5
  steps. Records the bottom pressure (mean of the fluid within ``l0`` of the floor) over
  ``rho g H``, its means over 0.5 s blocks, the least-squares change over the 10 s, the
  largest fluid speed over ``sqrt(g H)`` and the deepest excursion past a wall line.
* ``dam_break``: the default dam break (resolution 20) in a tank with 8 a walls (the default
  3 a walls are overtopped: a particle goes over the back wall at T = 7.8) to T = 10: the
  front, the highest water near each wall, and the deepest excursion past a wall line.

The default scenes; ``--plain`` runs plain MPS (``scenes.PLAIN_LIQUID``: the flagged surface,
MPS's gradient, no damping). Writes ``experiments/long_runs.json`` and ``long_runs.png``
(``long_runs_plain.*`` with ``--plain``)::

    python experiments/long_runs.py [--plain]
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from differentiable_benchmark import cpu_name  # noqa: E402  (experiments/ is on sys.path)

import mpsas_jax as m  # noqa: E402
from mpsas_jax.validation import bottom_pressure  # noqa: E402

HERE = Path(__file__).resolve().parent


def _past_walls(scene, frame, width, dx):
    fluid = np.asarray(frame.kind) == m.FLUID
    x = np.asarray(frame.position)[fluid]
    return float(max(-x[:, 0].min(), x[:, 0].max() - width, -x[:, 1].min()) / dx)


def hydrostatic(options, t_end=10.0):
    scene = m.scenes.hydrostatic(**options)
    ref = scene.reference
    rgh = ref.rho * ref.g * ref.depth
    t0 = time.perf_counter()
    r = m.simulate(scene, t_end, save_every=7.5e-3, chunk_steps=5, progress=False)
    wall_s = time.perf_counter() - t0
    fluid = np.asarray(r.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    pb = np.array([bottom_pressure(f, scene) for f in r.frames]) / rgh
    speed = np.array(
        [np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() for f in r.frames]
    ) / np.sqrt(ref.g * ref.depth)
    dx = ref.depth / scene.options["resolution"] / (np.sqrt(3.0) / 2.0)
    past = max(_past_walls(scene, f, ref.width, dx) for f in r.frames)
    y0 = np.asarray(scene.state.position)[:, 1]
    fluid0 = np.asarray(scene.state.kind) == m.FLUID
    hydro = 1.0 - y0[fluid0 & (y0 < scene.config.l0)].mean() / ref.depth
    edges = np.arange(0.0, t_end + 1e-9, 0.5)
    blocks = [float(pb[(t > a) & (t <= b)].mean()) for a, b in zip(edges[:-1], edges[1:])]
    late = pb[t >= t_end / 2]
    return {
        "particles": scene.num_particles,
        "fluid_particles": scene.num_fluid,
        "steps": r.stats["steps"],
        "wall_s": wall_s,
        "hydrostatic_at_bottom_depth": float(hydro),
        "bottom_p_first_half_second": float(pb[(t > 0) & (t <= 0.5)].mean()),
        "bottom_p_last_half": float(late.mean()),
        "bottom_p_last_half_std": float(late.std()),
        "bottom_p_block_means": blocks,
        "bottom_p_fitted_change_10s": float(t_end * np.polyfit(t[t > 0], pb[t > 0], 1)[0]),
        "max_speed_over_sqrt_gH": float(speed.max()),
        "first_time_speed_above_0.05": float(t[np.argmax(speed > 0.05)])
        if (speed > 0.05).any()
        else None,
        "max_speed_after_1s_over_sqrt_gH": float(speed[t > 1.0].max()),
        "deepest_past_wall_line_dx": past,
        "cg_residual_max": r.stats["cg_residual_max"],
        "series": {
            "t": t[::5].tolist(),
            "bottom_p": pb[::5].tolist(),
            "speed": speed[::5].tolist(),
        },
    }


def dam_break(options, t_end=10.0):
    a = 0.146
    scene = m.scenes.dam_break(tank=(4 * a, 8 * a), **options)
    ref = scene.reference
    tau = 1.0 / np.sqrt(2 * ref.g / a)
    t0 = time.perf_counter()
    r = m.simulate(scene, t_end * tau, save_every=0.1 * tau, progress=False)
    wall_s = time.perf_counter() - t0
    dx = a / scene.options["resolution"]
    width = ref.tank_width
    rows, xs = [], []
    for f in r.frames:
        fluid = np.asarray(f.kind) == m.FLUID
        x = np.asarray(f.position)[fluid]
        T = float(f.time / tau)
        rows.append(
            {
                "T": T,
                "front_over_a": float(x[:, 0].max() / a),
                "far_wall_height_over_a": float(
                    np.max(x[x[:, 0] > width - 0.25 * a, 1], initial=0.0) / a
                ),
                "back_wall_height_over_a": float(np.max(x[x[:, 0] < 0.25 * a, 1], initial=0.0) / a),
                "highest_over_a": float(x[:, 1].max() / a),
                "past_wall_line_dx": _past_walls(scene, f, width, dx),
            }
        )
        xs.append(x / a)
    times = np.array([row["T"] for row in rows])
    shots = {}
    for want in (0.0, 3.5, 5.0, 7.0, 9.0, 10.0):
        k = int(np.argmin(np.abs(times - want)))
        shots[f"{times[k]:.2f}"] = xs[k].tolist()
    return {
        "particles": scene.num_particles,
        "fluid_particles": scene.num_fluid,
        "steps": r.stats["steps"],
        "wall_s": wall_s,
        "cg_residual_max": r.stats["cg_residual_max"],
        "deepest_past_wall_line_dx": max(row["past_wall_line_dx"] for row in rows),
        "far_wall_run_up_over_a": max(row["far_wall_height_over_a"] for row in rows),
        "back_wall_run_up_after_T6_over_a": max(
            row["back_wall_height_over_a"] for row in rows if row["T"] >= 6.0
        ),
        "highest_over_a": max(row["highest_over_a"] for row in rows),
        "history": rows,
        "snapshots": shots,
    }


def main():
    plain = "--plain" in sys.argv[1:]
    options = dict(m.scenes.PLAIN_LIQUID) if plain else {}
    name = "long_runs" + ("_plain" if plain else "")
    out = {
        "machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "device": str(jax.devices()[0])},
        "options": options or "default",
        "hydrostatic": hydrostatic(options),
        "dam_break": dam_break(options),
    }
    for key, rec in out.items():
        if key in ("machine", "options"):
            continue
        print(key, {k: v for k, v in rec.items() if not isinstance(v, (dict, list))})
    (HERE / f"{name}.json").write_text(json.dumps(out, indent=1))

    fig, ax = plt.subplots(2, 2, figsize=(13, 8))
    h = out["hydrostatic"]
    s = h["series"]
    ax[0, 0].plot(s["t"], s["bottom_p"], lw=0.4, color="0.6", label="every 25th step")
    edges = np.arange(0.25, 10.0, 0.5)
    ax[0, 0].plot(edges, h["bottom_p_block_means"], "o-", label="0.5 s means")
    ax[0, 0].axhline(h["hydrostatic_at_bottom_depth"], color="k", ls=":", label="ρg(H − y)")
    ax[0, 0].set_ylim(0.0, 2.0)
    ax[0, 0].set_xlabel("t (s)")
    ax[0, 0].set_ylabel("bottom pressure / ρgH")
    ax[0, 0].legend(fontsize=8)
    setup = "plain MPS" if plain else "default set-up"
    ax[0, 0].set_title(f"resting tank, 10 s ({setup})")
    ax[0, 1].semilogy(s["t"], s["speed"], lw=0.6)
    ax[0, 1].axhline(0.05, color="k", ls=":", lw=1)
    ax[0, 1].set_xlabel("t (s)")
    ax[0, 1].set_ylabel("max |u| / √(gH)")
    ax[0, 1].set_title("spurious speeds (the 1 s test's bound dotted)")
    d = out["dam_break"]
    T = [row["T"] for row in d["history"]]
    for key, lab in (
        ("front_over_a", "front x/a"),
        ("far_wall_height_over_a", "water at the far wall, y/a"),
        ("back_wall_height_over_a", "water at the back wall, y/a"),
    ):
        ax[1, 0].plot(T, [row[key] for row in d["history"]], label=lab)
    ax[1, 0].axhline(3.0, color="k", ls=":", lw=1, label="default wall height 3a")
    ax[1, 0].set_xlabel("T = t √(2g/a)")
    ax[1, 0].legend(fontsize=8)
    ax[1, 0].set_title("dam break to T = 10 (8a walls)")
    for k, (key, pts) in enumerate(sorted(d["snapshots"].items(), key=lambda kv: float(kv[0]))):
        p = np.asarray(pts)
        ax[1, 1].scatter(p[:, 0] + 4.6 * k, p[:, 1], s=0.3)
        ax[1, 1].plot([4.6 * k, 4.6 * k, 4.6 * k + 4, 4.6 * k + 4], [3, 0, 0, 3], "k", lw=0.6)
        ax[1, 1].text(4.6 * k + 0.2, 5.6, f"T = {float(key):.1f}", fontsize=8)
    ax[1, 1].set_aspect("equal")
    ax[1, 1].set_xlabel("x/a (panels shifted)")
    ax[1, 1].set_ylabel("y/a")
    ax[1, 1].set_ylim(-0.2, 6.2)
    ax[1, 1].set_title("snapshots (default 3a wall height drawn)")
    fig.tight_layout()
    fig.savefig(HERE / f"{name}.png", dpi=110)
    print("wrote", HERE / f"{name}.json")


if __name__ == "__main__":
    main()
