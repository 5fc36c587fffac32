"""The liquid at a finite sound speed: the same step from c = 20 m/s to the incompressible limit.

* ``column``: a resting column of water (``hydrostatic(resolution=40)``, 0.2 m deep) with
  gravity switched on at ``t = 0`` and ``p = 0``: the floor stops the falling water, and a
  compression front runs up at ``c``, behind which ``p = rho g (c t - y)``. The front's speed
  is the slope of the heights 0.1-0.7 H against the times the pressure there reaches
  ``0.1 rho g H`` (:func:`mpsas_jax.validation.compression_front_speed`). The time step is
  ``0.25 l0/c`` for this run (backward Euler slows a wave of ``c k dt = θ`` by
  ``atan(θ)/θ``).
* ``tank``: the resting tank at ``c = 30`` m/s for 2 s (largest speed after the first second,
  bottom pressure against ``rho g (H - y_b)``).
* ``quiet_tank``: the quiet tank (extrapolated surface, corrected projection) at ``c = 30``
  m/s for 5 s, started unloaded (``p = 0``, gravity on at ``t = 0``) or preloaded (in its
  hydrostatic equilibrium at ``c``, ``hydrostatic(preloaded=True)``), with the surface value
  from the last step's pressure gradient or from gravity
  (``ExtrapolatedSurface.body_force_head``); largest speed and bottom pressure to 2 s.
* ``dam_break``: the dam break (resolution 20, to ``T = 2.8``; MPS's gradient, undamped) at ``c = 20, 30, 50`` and
  1500 m/s: the front's deviation from Martin & Moyce and its largest relative difference from
  the run at 1500 m/s.

Each for both forms of the density-error relaxation (``Liquid.state_relaxation``): ``state``,
the error relaxing the carried pressure toward the equation of state (default), and ``added``,
the error added on top of the carried pressure. Writes ``experiments/finite_sound_speed.json`` and ``.png``::

    python experiments/finite_sound_speed.py [--surface flagged|extrapolated]
"""

from __future__ import annotations

import argparse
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
from differentiable_benchmark import cpu_name  # noqa: E402  (experiments/ is on sys.path)

import mpsas_jax as m  # noqa: E402
from mpsas_jax import effects as fx  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    bottom_pressure,
    compression_front_arrivals,
    compression_front_speed,
    dam_break_front_errors,
    hydrostatic_bottom_pressure,
)

HERE = Path(__file__).resolve().parent
FORMS = {"state": True, "added": False}


def with_form(scene, state_relaxation):
    """The scene with its :class:`~mpsas_jax.effects.Liquid` set to the given relaxation form."""
    effects = tuple(
        dataclasses.replace(e, state_relaxation=state_relaxation) if isinstance(e, fx.Liquid) else e
        for e in scene.config.effects
    )
    return scene.replace(config=scene.config.replace(effects=effects))


def column(surface, c, form, resolution=40):
    """Speed of the compression front in a column of water at sound speed ``c``."""
    scene = with_form(
        m.scenes.hydrostatic(
            resolution=resolution, surface=surface, conservative_projection=False, damping=0.0
        ),
        FORMS[form],
    )
    dt = 0.25 * scene.config.l0 / c
    scene = scene.replace(config=scene.config.replace(dt_max=dt))
    params = scene.params.replace(sound_speed=c)
    t_end = 0.95 * scene.reference.depth / c
    r = m.simulate(scene, t_end, params=params, save_every=1e-12, chunk_steps=10, progress=False)
    heights = np.linspace(0.1, 0.7, 7)
    arrival = compression_front_arrivals(r.frames, scene, heights)
    speed = compression_front_speed(r.frames, scene, heights)
    out = dict(
        surface=surface,
        form=form,
        sound_speed=c,
        resolution=resolution,
        dt=dt,
        steps=int(r.stats["steps"]),
        heights_over_depth=heights.tolist(),
        arrival_s=arrival.tolist(),
        front_speed=speed,
        front_speed_over_c=speed / c,
    )
    print(out, flush=True)
    return out


def tank(surface, c, form, t_end=2.0, preloaded=False, body_force_head=False):
    """The resting tank at sound speed ``c``; with the extrapolated surface also the corrected
    projection (the quiet tank of ``still_water.py``), optionally preloaded (started in its
    hydrostatic equilibrium at ``c``) and with the surface value from gravity."""
    extrapolated = surface == "extrapolated"
    scene = m.scenes.hydrostatic(
        surface=surface,
        corrected_projection=extrapolated,
        sound_speed=c,
        preloaded=preloaded,
        conservative_projection=False,
        damping=0.0,
    )
    scene = with_form(scene, FORMS[form])
    if body_force_head:
        effects = tuple(
            dataclasses.replace(e, body_force_head=True)
            if isinstance(e, fx.ExtrapolatedSurface)
            else e
            for e in scene.config.effects
        )
        scene = scene.replace(config=scene.config.replace(effects=effects))
    ref = scene.reference
    t0 = time.perf_counter()
    r = m.simulate(
        scene,
        t_end,
        save_every=1e-9,
        chunk_steps=1,
        progress=False,
    )
    wall = time.perf_counter() - t0
    fluid = np.asarray(scene.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    speed = np.array(
        [np.sqrt(np.sum(np.asarray(f.velocity)[fluid] ** 2, -1)).max() for f in r.frames]
    ) / np.sqrt(ref.g * ref.depth)
    pb = np.array(
        [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in r.frames]
    )
    late = t >= 1.0
    first = t <= 2.0
    out = dict(
        surface=surface,
        form=form,
        sound_speed=c,
        preloaded=preloaded,
        body_force_head=body_force_head,
        t_end=t_end,
        steps=int(r.stats["steps"]),
        wall_s=wall,
        max_speed_after_1s=float(speed[late].max()),
        bottom_p_over_hydrostatic_range_after_1s=[float(pb[late].min()), float(pb[late].max())],
        bottom_p_over_hydrostatic_mean_after_1s=float(pb[late].mean()),
        max_speed_to_2s=float(speed[first].max()),
        bottom_p_over_hydrostatic_range_to_2s=[float(pb[first].min()), float(pb[first].max())],
        max_speed_by_second={
            f"({k - 1},{k}]": float(speed[(t > k - 1) & (t <= k)].max())
            for k in range(1, int(round(t_end)) + 1)
        },
        series=dict(t=t[::5].tolist(), max_speed=speed[::5].tolist(), bottom_p=pb[::5].tolist()),
    )
    print({k: v for k, v in out.items() if k != "series"}, flush=True)
    return out


def dam_break(surface, c, form, T_end=2.8):
    scene = with_form(
        m.scenes.dam_break(surface=surface, conservative_projection=False, damping=0.0), FORMS[form]
    )
    tau = 1.0 / np.sqrt(2 * scene.reference.g / scene.reference.a)
    t0 = time.perf_counter()
    r = m.simulate(
        scene,
        T_end * tau,
        params=scene.params.replace(sound_speed=c),
        save_every=0.025 * tau,
        progress=False,
    )
    wall = time.perf_counter() - t0
    e = dam_break_front_errors(r.frames, scene)
    out = dict(
        surface=surface,
        form=form,
        sound_speed=c,
        steps=int(r.stats["steps"]),
        wall_s=wall,
        front_deviation=e["front_deviation"],
        T=(e["times"] / tau).tolist(),
        Z_over_a=(e["fronts"] / scene.reference.a).tolist(),
    )
    print({k: v for k, v in out.items() if k not in ("T", "Z_over_a")}, flush=True)
    return out


def _compare_fronts(runs):
    """Largest relative difference of each run's front from the run at 1500 m/s (same form)."""
    for r in runs:
        ref = next(q for q in runs if q["form"] == r["form"] and q["sound_speed"] == 1500.0)
        z, z_ref = np.array(r["Z_over_a"]), np.array(ref["Z_over_a"])
        k = min(len(z), len(z_ref))
        r["max_front_difference_from_1500"] = float(np.max(np.abs(z[:k] - z_ref[:k]) / z_ref[:k]))


def _plot(out, path):
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2))
    for col in out["column"]:
        if col["sound_speed"] == 30.0:
            y = np.array(col["heights_over_depth"])
            axes[0].plot(np.array(col["arrival_s"]) * 1e3, y, "o-", label=f"{col['form']}")
    c = 30.0
    y = np.linspace(0, 1, 3)
    depth = 0.2
    axes[0].plot(y * depth / c * 1e3, y, "k:", label="y = c t")
    axes[0].set(xlabel="arrival (ms)", ylabel="y / H", title="compression front, c = 30 m/s")
    axes[0].legend(fontsize=7)
    for tk in out["tank"]:
        s = tk["series"]
        axes[1].semilogy(s["t"], np.maximum(s["max_speed"], 1e-6), lw=0.8, label=tk["form"])
    axes[1].axhline(0.05, color="k", ls=":", lw=0.8)
    axes[1].set(xlabel="t (s)", ylabel="max |u| / sqrt(gH)", title="resting tank, c = 30 m/s")
    axes[1].legend(fontsize=7)
    for d in out["dam_break"]:
        ls = "-" if d["form"] == "state" else "--"
        axes[2].plot(
            d["T"], d["Z_over_a"], ls, lw=0.9, label=f"{d['form']}, c = {d['sound_speed']:g}"
        )
    for Te, Ze in m.validation.martin_moyce().values():
        axes[2].plot(Te, Ze, "k.", ms=4)
    axes[2].set(xlabel="T", ylabel="Z / a", title="dam break front")
    axes[2].legend(fontsize=7)
    for tk in out["quiet_tank"]:
        s = tk["series"]
        label = ("preloaded" if tk["preloaded"] else "unloaded") + (
            ", gravity head" if tk["body_force_head"] else ""
        )
        axes[3].semilogy(s["t"], np.maximum(s["max_speed"], 1e-6), lw=0.8, label=label)
    axes[3].axhline(0.05, color="k", ls=":", lw=0.8)
    axes[3].set(xlabel="t (s)", ylabel="max |u| / sqrt(gH)", title="quiet tank, c = 30 m/s")
    axes[3].legend(fontsize=7)
    fig.suptitle(f"{out['arguments']['surface']} free surface; {out['machine']['cpu']}, float64")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surface", choices=m.scenes.liquid.SURFACES, default="flagged")
    args = ap.parse_args()
    s = args.surface
    out = dict(machine=dict(cpu=cpu_name(), cores=os.cpu_count()), arguments=vars(args))
    out["column"] = [column(s, c, f) for f in FORMS for c in (20.0, 30.0, 50.0)]
    out["tank"] = [tank(s, 30.0, f) for f in FORMS]
    out["quiet_tank"] = [
        tank("extrapolated", 30.0, "state", 5.0, preloaded, head)
        for preloaded in (False, True)
        for head in (False, True)
    ]
    out["dam_break"] = [dam_break(s, c, f) for f in FORMS for c in (20.0, 30.0, 50.0, 1500.0)]
    _compare_fronts(out["dam_break"])
    stem = f"finite_sound_speed_{s}" if s != "flagged" else "finite_sound_speed"
    (HERE / f"{stem}.json").write_text(json.dumps(out, indent=1))
    _plot(out, HERE / f"{stem}.png")
    print("wrote", HERE / f"{stem}.json")


if __name__ == "__main__":
    main()
