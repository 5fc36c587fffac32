"""The 3D scenes against their 2D counterparts and the exact or experimental references.

Each case runs in its own process, so that its peak resident memory can be set beside
``resources.estimate_bytes`` for the same particles:

* ``tank``: ``hydrostatic(dim=3, resolution=12)`` with walls on every side, and with a
  periodic span, each in plain MPS (``scenes.PLAIN_LIQUID``) and as the undamped quiet tank
  (``surface="extrapolated", corrected_projection=True, damping=0``), for 1 s, sampled every 0.01 s: the
  bottom-row pressure over ``rho g (H - y_b)`` and the largest speed over ``sqrt(g H)``;
* ``dam_break``: ``dam_break(dim=3, resolution=10, periodic_span=True)`` (the column spans the
  tank) and the 2D ``dam_break(resolution=10)``, both plain MPS, to ``T = 2.8``: each front's deviation from
  Martin & Moyce (``validation.front_deviation``) and the largest ``|Z_3D - Z_2D| / Z_2D``;
* ``dam_break_fine``: the same at resolution 14; ``dam_break_default``: the same at resolution
  10 with the scenes' default set-up;
* ``tank_long``: the damped quiet tank (``surface="extrapolated", corrected_projection=True,
  damping=0.05``) at resolution 12 for 20 s, walled and with a periodic span, sampled at every
  step (``still_water.tank``: the largest speed after the first second, the bottom-row pressure's
  mean and standard deviation over [1, 20] s, the mean number density); drawn in
  ``three_d_tank_long.png``; ``tank_long_conservative``: the same with the conservative
  projection (``conservative_projection=True``), the scenes' default set-up;
* ``sod``: Sod's problem in the 3D duct (``shock_tube(dim=3)``) and the 2D strip at 50 and 100
  particles along the tube: L1 errors and the largest transverse speed over ``u*``.

Every run is timed after a short run that compiles it; the cost per particle-step (all
particles, walls included) of the 3D runs is set beside the 2D one. Writes
``experiments/three_d.json``, ``three_d.png`` and ``three_d_dam_break.png`` (the 3D dam break:
mid-span slices and the fluid in perspective). About 13 minutes on a 2-core CPU
(float64) without the two ``tank_long`` cases; ``tank_long`` took 43 more while it shared the CPU
with another run (30 walled, 12 with a periodic span)::

    python experiments/three_d.py [--plot-only]
        [--case tank|tank_long|tank_long_conservative|dam_break|dam_break_fine|
                dam_break_default|sod]

``--case`` reruns one case and merges it into the JSON.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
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
from mpsas_jax.resources import estimate_bytes  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    bottom_pressure,
    dam_break_front_errors,
    hydrostatic_bottom_pressure,
    martin_moyce,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402  (the same record of the machine)

OUT = HERE / "three_d.json"
CASES = (
    "tank",
    "tank_long",
    "tank_long_conservative",
    "dam_break",
    "dam_break_fine",
    "dam_break_default",
    "sod",
)
U_STAR = 0.92745


def timed(scene, t_end, **kw):
    """``(result, wall seconds, microseconds per particle-step)`` after a compiling run."""
    m.simulate(scene, min(0.02 * t_end, 5 * scene.config.dt_max), progress=False)
    t0 = time.perf_counter()
    r = m.simulate(scene, t_end, progress=False, **kw)
    wall = time.perf_counter() - t0
    steps = int(r.stats["steps"])
    return r, wall, 1e6 * wall / (steps * scene.num_particles)


def peak_rss() -> int:
    """This process's peak resident memory in bytes (Linux reports KiB)."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def memory_record(scene) -> dict:
    return dict(
        particles=scene.num_particles,
        estimate_bytes=estimate_bytes(scene.num_particles, scene.config),
        peak_rss_bytes=peak_rss(),
    )


def tank() -> dict:
    out = tank_run(m.scenes.hydrostatic(dim=3, resolution=12, **m.scenes.PLAIN_LIQUID))
    out["periodic_span"] = tank_run(
        m.scenes.hydrostatic(dim=3, resolution=12, periodic_span=True, **m.scenes.PLAIN_LIQUID)
    )
    quiet = dict(surface="extrapolated", corrected_projection=True, damping=0.0)
    out["quiet"] = tank_run(m.scenes.hydrostatic(dim=3, resolution=12, **quiet))
    out["quiet_periodic_span"] = tank_run(
        m.scenes.hydrostatic(dim=3, resolution=12, periodic_span=True, **quiet)
    )
    return out


def tank_run(scene) -> dict:
    r, wall, cost = timed(scene, 1.0, save_every=0.01)
    ref = scene.reference
    t = [float(f.time) for f in r.frames]
    fluid = np.asarray(scene.state.kind) == m.FLUID
    speed = [float(np.sqrt((np.asarray(f.velocity)[fluid] ** 2).sum(-1)).max()) for f in r.frames]
    ratio = [bottom_pressure(f, scene) / hydrostatic_bottom_pressure(f, scene) for f in r.frames]
    return dict(
        options=scene.options,
        fluid=scene.num_fluid,
        times=t,
        bottom_pressure_over_hydrostatic=ratio,
        max_speed_over_sqrt_gH=(np.array(speed) / np.sqrt(ref.g * ref.depth)).tolist(),
        steps=int(r.stats["steps"]),
        wall_s=wall,
        us_per_particle_step=cost,
        memory=memory_record(scene),
    )


def tank_long(t_end=20.0, projection="corrected") -> dict:
    """The damped quiet 3D tank over ``t_end`` seconds, a frame after every step, with the
    ``projection`` (``"corrected"`` or ``"conservative"``) gradient."""
    from still_water import tank as sampled_tank  # experiments/ is on sys.path

    quiet = {"surface": "extrapolated", f"{projection}_projection": True, "damping": 0.05}
    out = {}
    for key, span in (("walls", False), ("periodic_span", True)):
        scene = m.scenes.hydrostatic(dim=3, resolution=12, periodic_span=span, **quiet)
        out[key] = sampled_tank(f"3D, {key.replace('_', ' ')}", scene, t_end)
        out[key]["options"] = scene.options
    return out


def tank_long_conservative(t_end=20.0) -> dict:
    """:func:`tank_long` with the conservative projection."""
    return tank_long(t_end, "conservative")


def long_plot(*records):
    """``three_d_tank_long.png``: the long 3D tanks' largest speed and bottom pressure."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for projection, out in zip(("corrected", "conservative"), records):
        for rec in out.values():
            s, label = rec["series"], f"{rec['label']}, {projection}"
            axes[0].semilogy(s["t"], np.maximum(s["max_speed"], 1e-15), lw=0.8, label=label)
            axes[1].plot(s["t"], s["bottom_p_over_rho_g_H"], lw=0.8, label=label)
    axes[0].axhline(0.01, color="k", ls=":", lw=0.8)
    axes[0].set(xlabel="t (s)", ylabel="max |u| / sqrt(gH)", title="largest speed")
    axes[1].set(xlabel="t (s)", ylabel="bottom-row P / (rho g H)", title="bottom pressure",
                ylim=(0.9, 1.02))  # fmt: skip
    axes[0].legend(fontsize=8)
    fig.suptitle(f"damped quiet 3D tank, resolution 12; {machine()}, float64", fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "three_d_tank_long.png", dpi=110)
    plt.close(fig)


def dam_break(resolution=10, pictures=True, options=m.scenes.PLAIN_LIQUID) -> dict:
    t_end = 2.8 / np.sqrt(2 * 9.81 / 0.146)
    out = {}
    for dim, scene in (
        (3, m.scenes.dam_break(dim=3, resolution=resolution, periodic_span=True, **options)),
        (2, m.scenes.dam_break(resolution=resolution, **options)),
    ):
        r, wall, cost = timed(scene, t_end, save_every=t_end / 56)
        fe = dam_break_front_errors(r.frames, scene)
        out[f"{dim}d"] = dict(
            options=scene.options,
            particles=scene.num_particles,
            fluid=scene.num_fluid,
            times=np.asarray(fe["times"]).tolist(),
            fronts=np.asarray(fe["fronts"]).tolist(),
            front_deviation=fe["front_deviation"],
            front_signed_deviation=fe["front_signed_deviation"],
            steps=int(r.stats["steps"]),
            wall_s=wall,
            us_per_particle_step=cost,
        )
        if dim == 3:
            out["memory_3d"] = memory_record(scene)
            if pictures:
                picture(r.frames, scene)
    z3, z2 = (np.asarray(out[k]["fronts"]) for k in ("3d", "2d"))
    n = min(len(z3), len(z2))
    out["max_front_difference_3d_vs_2d"] = float(np.max(np.abs(z3[:n] - z2[:n]) / z2[:n]))
    out["cost_ratio_3d_over_2d"] = (
        out["3d"]["us_per_particle_step"] / out["2d"]["us_per_particle_step"]
    )
    return out


def dam_break_fine() -> dict:
    """:func:`dam_break` at resolution 14 (about 25,000 particles in 3D)."""
    return dam_break(14, pictures=False)


def dam_break_default() -> dict:
    """:func:`dam_break` at resolution 10 with the scenes' default set-up (the extrapolated
    surface, the conservative projection, the pair damping) instead of plain MPS."""
    return dam_break(10, pictures=False, options={})


def sod() -> dict:
    out = {}
    for dim in (3, 2):
        for res in (50, 100):
            scene = m.scenes.shock_tube(resolution=res, dim=dim)
            r, wall, cost = timed(scene, 0.2)
            e = shock_tube_errors(r.state, scene)
            fluid = np.asarray(r.state.kind) == m.FLUID
            across = np.abs(np.asarray(r.state.velocity)[fluid, 1:]).max() / U_STAR
            out[f"{dim}d_{res}"] = dict(
                particles=scene.num_particles,
                l1_density=e["l1_density"],
                l1_velocity=e["l1_velocity"],
                l1_pressure=e["l1_pressure"],
                transverse=float(across),
                steps=int(r.stats["steps"]),
                wall_s=wall,
                us_per_particle_step=cost,
            )
    out["l1_3d_over_2d_at_100"] = out["3d_100"]["l1_density"] / out["2d_100"]["l1_density"]
    return out


def picture(frames, scene):
    """``three_d_dam_break.png``: the 3D dam break at T = 1 and 2.8, a slice through the middle
    of the span and the fluid in perspective, coloured by pressure."""
    t_scale = np.sqrt(2 * 9.81 / 0.146)
    times = np.array([float(f.time) for f in frames]) * t_scale
    picks = [int(np.argmin(np.abs(times - T))) for T in (1.0, 2.8)]
    fig = plt.figure(figsize=(14, 9))
    vmax = max(float(np.percentile(frames[k].pressure[frames[k].kind == 0], 99)) for k in picks)
    for col, k in enumerate(picks):
        title = f"T = {times[k]:.2f}"
        m.plot.scatter(
            frames[k],
            "pressure",
            ax=fig.add_subplot(2, 2, 1 + col),
            vmin=0,
            vmax=vmax,
            title=title + ", slice through the middle of the span",
        )
        m.plot.scatter3d(frames[k], "pressure", ax=fig.add_subplot(2, 2, 3 + col, projection="3d"),
                         vmin=0, vmax=vmax, title=title)  # fmt: skip
    fig.suptitle(
        f"3D dam break, resolution {scene.options['resolution']}, periodic span "
        f"({scene.num_fluid} fluid particles)"
    )
    fig.tight_layout()
    fig.savefig(HERE / "three_d_dam_break.png", dpi=100)
    plt.close(fig)


def run_case(name: str) -> dict:
    """Run ``name`` in a fresh process (its own peak memory) and return its record."""
    tmp = HERE / f".three_d_{name}.json"
    subprocess.run([sys.executable, __file__, "--worker", name, str(tmp)], check=True)
    data = json.loads(tmp.read_text())
    tmp.unlink()
    return data


def plot(data):
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    if "tank_long" in data:
        long_plot(data["tank_long"], *[data[k] for k in ("tank_long_conservative",) if k in data])
    if "tank" in data:
        d = data["tank"]
        ax = axes[0]
        ax.plot(d["times"], d["bottom_pressure_over_hydrostatic"], label="bottom P / ρg(H − y_b)")
        ax.plot(d["times"], np.array(d["max_speed_over_sqrt_gH"]) * 10, label="10 × max|u| / √(gH)")
        if "periodic_span" in d:
            q = d["periodic_span"]
            ax.plot(q["times"], np.array(q["max_speed_over_sqrt_gH"]) * 10, "--",
                    label="10 × max|u| / √(gH), periodic span")  # fmt: skip
        if "quiet" in d:
            q = d["quiet"]
            ax.plot(q["times"], np.array(q["max_speed_over_sqrt_gH"]) * 10, "-",
                    label="10 × max|u| / √(gH), extrapolated surface")  # fmt: skip
        ax.axhspan(0.95, 1.05, color="0.9", label="±5%")
        ax.axhline(0.5, color="r", lw=0.8, ls=":", label="speed bound 0.05 (×10)")
        ax.set_xlabel("t (s)")
        ax.set_title(f"3D resting tank ({d['fluid']} fluid particles)")
        ax.legend(fontsize=7)
    if "dam_break" in data:
        d, ax = data["dam_break"], axes[1]
        a = 0.146
        runs = [(d[k], "-", lab, "") for k, lab in (("2d", "2D"), ("3d", "3D, periodic span"))]
        if "dam_break_fine" in data:
            fine = data["dam_break_fine"]
            runs += [(fine[k], "--", lab, " at 14") for k, lab in (("2d", "2D"), ("3d", "3D"))]
        for r, style, lab, where in runs:
            T = np.asarray(r["times"]) * np.sqrt(2 * 9.81 / a)
            dev = 100 * r["front_deviation"]
            ax.plot(T, np.asarray(r["fronts"]) / a, style, label=f"{lab}{where}: {dev:.1f}%")
        for name, (tt, zz) in martin_moyce().items():
            ax.plot(tt, zz, "k.", ms=3, label=name)
        ax.set(xlim=(0, 3.0), ylim=(0.9, 4.0))
        ax.set_xlabel("T = t √(2g/a)")
        ax.set_ylabel("Z / a")
        ax.set_title("dam break at resolution 10 (dashed: 14)")
        ax.legend(fontsize=7)
    if "sod" in data:
        d, ax = data["sod"], axes[2]
        for dim in (2, 3):
            res = [50, 100]
            ax.loglog(res, [d[f"{dim}d_{r}"]["l1_density"] for r in res], "o-", label=f"{dim}D")
        ax.set_xlabel("particles along the tube")
        ax.set_ylabel("Sod L1(ρ)")
        ax.set_title("Sod: 3D duct against the 2D strip")
        ax.legend(fontsize=8)
    fig.suptitle(data.get("machine", ""), fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "three_d.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--case", choices=CASES)
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        name, path = args.worker
        Path(path).write_text(json.dumps(globals()[name]()))
        return
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    if not args.plot_only:
        data["machine"] = machine()
        for name in [args.case] if args.case else CASES:
            t0 = time.perf_counter()
            data[name] = run_case(name)
            print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
            OUT.write_text(json.dumps(data, indent=1))
    plot(data)


if __name__ == "__main__":
    main()
