"""The liquid scenes against experiment and hydrostatics, at several resolutions.

* dam break (Martin & Moyce 1952): the front ``Z/a`` against ``T = t sqrt(2g/a)`` to ``T = 6``
  (through the impact on the far wall) at 15, 20 (default), 30 and 40 particles across the
  column, a frame every 0.05 ``T``;
  the mean relative deviation over the points before the far wall (the largest-x
  front and the connected front), particle counts, steps, wall time, how high the water ran up
  the far wall, how high any particle got and how far into the walls the water got; and the
  convergence between 20 and 40: both deviations, their difference and the largest relative
  difference of the two fronts ``max |Z_40 - Z_20| / Z_20`` at ``T <= 2.8``;
* hydrostatic tank at 10, 20 (default) and 30 rows over the depth, run to 2 s: bottom pressure
  over ``rho g H`` and the largest fluid speed over ``sqrt(g H)`` every 0.05 s, and the first
  time that speed passes 0.05 (``tests/test_liquid.py`` holds the 1 s and 10 s runs).

The default scenes; ``--plain`` runs plain MPS (``scenes.PLAIN_LIQUID``: the flagged surface,
MPS's gradient, no damping). Writes ``experiments/liquid_validation.json`` and
``liquid_validation.png`` (``liquid_validation_plain.*`` with ``--plain``)::

    python experiments/liquid_validation.py [--plain]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.validation import bottom_pressure, dam_break_front_errors, martin_moyce  # noqa: E402

HERE = Path(__file__).resolve().parent


def dam_break(resolution, options):
    scene = m.scenes.dam_break(resolution=resolution, **options)
    a, g, width = scene.reference.a, scene.reference.g, scene.reference.tank_width
    height = float(scene.options["tank"][1])  # the walls' top
    dx = a / resolution
    t_end = 6.0 / np.sqrt(2 * g / a)
    m.simulate(scene, 0.01 * t_end)  # compile outside the timing
    t0 = time.perf_counter()
    try:
        r = m.simulate(scene, t_end, save_every=t_end / 120)
    except m.SimulationError as e:
        return {"resolution": resolution, "error": str(e)}
    wall = time.perf_counter() - t0
    fe = dam_break_front_errors(r.frames, scene)
    xs = [np.asarray(f.position)[np.asarray(f.kind) == m.FLUID] for f in r.frames]
    return {
        "resolution": resolution,
        "particles": scene.num_particles,
        "fluid": scene.num_fluid,
        "steps": int(r.stats["steps"]),
        "wall_s": wall,
        "steps_per_s": r.stats["steps"] / wall,
        "cg_iterations_per_step": r.stats["cg_iterations_per_step"],
        "cg_residual_max": r.stats["cg_residual_max"],
        "front_deviation": fe["front_deviation"],
        "front_signed_deviation": fe["front_signed_deviation"],
        "front_deviation_connected": fe["front_deviation_connected"],
        "T": (fe["times"] * np.sqrt(2 * g / a)).tolist(),
        "Z_over_a": (fe["fronts"] / a).tolist(),
        "highest_over_a": max(float(x[:, 1].max()) for x in xs) / a,
        # how high the water ran up the far wall (particles within a/4 of it)
        "run_up_over_a": max(
            float(np.max(x[x[:, 0] > width - 0.25 * a, 1], initial=0.0)) for x in xs
        )
        / a,
        # below the walls' top: through a wall; above it: spray thrown over the wall
        "deepest_into_side_walls_over_dx": max(
            max(
                float(np.max(-x[x[:, 1] < height, 0], initial=-np.inf)),
                float(np.max(x[x[:, 1] < height, 0] - width, initial=-np.inf)),
            )
            for x in xs
        )
        / dx,
        "thrown_over_the_walls_at_the_end": int(
            np.sum((xs[-1][:, 0] < 0) | (xs[-1][:, 0] > width))
        ),
        "deepest_into_floor_over_dx": max(float(-x[:, 1].min()) for x in xs) / dx,
    }


def hydrostatic(resolution, options, t_end=2.0):
    scene = m.scenes.hydrostatic(resolution=resolution, **options)
    ref = scene.reference
    rgh, u_ref = ref.rho * ref.g * ref.depth, np.sqrt(ref.g * ref.depth)
    t0 = time.perf_counter()
    try:
        r = m.simulate(scene, t_end, save_every=0.05)
        frames, error = r.frames, None
    except m.SimulationError as e:
        frames, error = [], str(e)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    t = [float(f.time) for f in frames]
    speed = [
        float(np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() / u_ref) for f in frames
    ]
    pb = [bottom_pressure(f, scene) / rgh for f in frames]
    over = [tt for tt, s in zip(t, speed) if s >= 0.05]
    one = [i for i, tt in enumerate(t) if tt <= 1.0 + 1e-9]
    half = [i for i in one if t[i] >= 0.5]
    return {
        "resolution": resolution,
        "particles": scene.num_particles,
        "fluid": scene.num_fluid,
        "wall_s": time.perf_counter() - t0,
        "error": error,
        "t": t,
        "max_speed_over_sqrt_gH": speed,
        "bottom_pressure_over_rho_g_H": pb,
        "first_t_speed_over_0.05": over[0] if over else None,
        "at_1s": {
            "bottom_pressure": pb[one[-1]] if one else None,
            "bottom_pressure_std_last_half": float(np.std([pb[i] for i in half])) if half else None,
            "max_speed": max(speed[i] for i in one) if one else None,
        },
    }


def convergence(coarse, fine, t_max=2.8):
    """The fine run against the coarse one: both deviations from Martin & Moyce, the fine
    minus the coarse, and ``max |Z_fine - Z_coarse| / Z_coarse`` over the coarse run's frames
    at ``T <= t_max`` (the fine front interpolated)."""
    Tc, Zc = np.array(coarse["T"]), np.array(coarse["Z_over_a"])
    Tf, Zf = np.array(fine["T"]), np.array(fine["Z_over_a"])
    keep = Tc <= t_max
    gap = np.abs(np.interp(Tc[keep], Tf, Zf) - Zc[keep]) / Zc[keep]
    return {
        "resolutions": [coarse["resolution"], fine["resolution"]],
        "front_deviations": [coarse["front_deviation"], fine["front_deviation"]],
        "fine_minus_coarse": fine["front_deviation"] - coarse["front_deviation"],
        "max_relative_front_difference": float(gap.max()),
    }


def main():
    plain = "--plain" in sys.argv[1:]
    options = dict(m.scenes.PLAIN_LIQUID) if plain else {}
    name = "liquid_validation" + ("_plain" if plain else "")
    out = {
        "options": options or "default",
        "dam_break": [dam_break(r, options) for r in (15, 20, 30, 40)],
    }
    for d in out["dam_break"]:
        print({k: v for k, v in d.items() if not isinstance(v, list)})
    runs = {d["resolution"]: d for d in out["dam_break"] if "T" in d}
    if 20 in runs and 40 in runs:
        out["convergence_20_40"] = convergence(runs[20], runs[40])
        print(out["convergence_20_40"])
    out["hydrostatic"] = [hydrostatic(r, options) for r in (10, 20, 30)]
    for h in out["hydrostatic"]:
        print({k: v for k, v in h.items() if not isinstance(v, list)})
    (HERE / f"{name}.json").write_text(json.dumps(out, indent=1))

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    for series, (Te, Ze) in martin_moyce().items():
        ax[0].plot(Te, Ze, "ks", mfc="none", ms=5, label=f"Martin & Moyce ({series})")
    for d in out["dam_break"]:
        if "T" in d:
            ax[0].plot(
                d["T"],
                d["Z_over_a"],
                label=f"{d['fluid']} fluid: {100 * d['front_deviation']:.1f}%",
            )
    ax[0].set_xlim(0, 3.5)
    ax[0].set_ylim(1, 4.2)
    ax[0].set_xlabel("T = t sqrt(2g/a)")
    ax[0].set_ylabel("Z / a")
    ax[0].legend(fontsize=7)
    ax[0].set_title("dam break front")
    for h in out["hydrostatic"]:
        lab = f"{h['fluid']} fluid"
        ax[1].semilogy(h["t"], h["max_speed_over_sqrt_gH"], label=lab)
        ax[2].plot(h["t"], h["bottom_pressure_over_rho_g_H"], label=lab)
    ax[1].axhline(0.05, color="k", ls=":", lw=1)
    ax[1].axvline(1.0, color="0.6", lw=1)
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("max |u| / sqrt(gH)")
    ax[1].legend(fontsize=7)
    ax[1].set_title("hydrostatic tank: spurious speed")
    ax[2].set_xlabel("t (s)")
    ax[2].set_ylabel("bottom pressure / rho g H")
    ax[2].set_ylim(0.8, 1.2)
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.suptitle("plain MPS" if plain else "default set-up", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / f"{name}.png", dpi=110)
    print("wrote", HERE / f"{name}.json")


if __name__ == "__main__":
    main()
