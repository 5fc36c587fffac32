"""Two-dimensional blasts: the Sedov–Taylor point explosion and Noh's implosion.

Produces the blast figures of docs/validation.md and docs/limitations.md:

* Sedov (E = 1, rho0 = 1, gamma = 1.4, ``mpsas_jax.scenes.sedov``) at 40, 80 and 160 particles
  across the unit box, to t = 0.1 with a frame every 0.005: the shock radius (where the
  ring-averaged density falls through the mean of rho0 and its peak) against
  ``R = xi0 (E t^2/rho0)^(1/4)``, its error against R in spacings, the 8 sectors' spread, the
  energy drift, the smallest density and pressure and the peak density;
* Sedov at 80 with the artificial conductivity at 1 (the default), 0.25 and 0;
* Noh (gamma = 5/3, ``mpsas_jax.scenes.noh``) at 20, 30 and 40 spacings per unit length to
  t = 0.6: the shock radius against t/3, the density over 0.25 < r/R_s < 0.75 against 16 and
  the centre's wall-heating dip (r < R_s/4).

Writes ``experiments/blasts.json`` and ``blasts.png``. Runs in about twenty minutes on a 2-core
CPU (float64)::

    python experiments/blasts.py [--quick] [--plot-only]

``--quick`` runs Sedov at 40 and Noh at 20 only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import blast  # noqa: E402

HERE = Path(__file__).resolve().parent


def machine() -> str:
    """CPU model, core count and the JAX device, for the records."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, {jax.devices()[0]}"


def sedov_run(resolution, conductivity=None):
    scene = m.scenes.sedov(resolution=resolution)
    if conductivity is not None:
        scene = scene.replace(av_conductivity=conductivity)
    t0 = time.perf_counter()
    r = m.simulate(scene, save_every=0.005, progress=False)
    wall = time.perf_counter() - t0
    e0 = blast.total_energy(r.frames[0], scene)
    dx = 1.0 / resolution
    rows = []
    for f in r.frames[1:]:
        radius = blast.shock_radius(f, scene)
        sectors = blast.shock_radius(f, scene, sectors=8)
        rows.append(
            dict(
                t=f.time,
                radius=radius,
                exact=float(scene.reference.shock_radius(f.time)),
                radius_over_dx=radius / dx,
                sector_std=float(np.std(sectors) / np.mean(sectors)),
                energy_drift=blast.total_energy(f, scene) / e0 - 1.0,
                min_density=float(np.min(f.density)),
                min_pressure=float(np.min(f.pressure)),
                max_density=float(np.max(f.density)),
            )
        )
        rows[-1]["error"] = rows[-1]["radius"] / rows[-1]["exact"] - 1.0
    last = r.frames[-1]
    prof_r, prof = blast.radial_profile(last, "density", scene.config.l0, 0.45)
    return dict(
        resolution=resolution,
        particles=scene.num_particles,
        conductivity=float(scene.params.av_conductivity),
        steps=int(r.stats["steps"]),
        wall_s=wall,
        frames=rows,
        within_3pct_from_dx=_within_from(
            [x["radius_over_dx"] for x in rows], [x["error"] for x in rows], 0.03
        ),
        profile=dict(r=prof_r.tolist(), density=prof[0].tolist()),
    )


def _within_from(radius, error, bound):
    """The smallest radius (in spacings) from which every later |error| is within ``bound``."""
    radius, error = np.asarray(radius), np.abs(np.asarray(error))
    bad = np.nonzero(error > bound)[0]
    if len(bad) == 0:
        return float(radius[0])
    return float(radius[bad[-1] + 1]) if bad[-1] + 1 < len(radius) else None


def noh_run(resolution):
    scene = m.scenes.noh(resolution=resolution)
    t0 = time.perf_counter()
    r = m.simulate(scene, save_every=0.1, progress=False)
    wall = time.perf_counter() - t0
    f, prob = r.frames[-1], scene.reference
    rs = float(prob.shock_radius(f.time))
    rad = np.sqrt(np.sum(np.asarray(f.position) ** 2, -1))
    sectors = blast.shock_radius(f, scene, sectors=8)
    e0 = blast.total_energy(r.frames[0], scene)
    return dict(
        resolution=resolution,
        particles=scene.num_particles,
        steps=int(r.stats["steps"]),
        neighbour_capacity=int(r.stats["neighbor_occupancy"]),
        wall_s=wall,
        shock_radius=blast.shock_radius(f, scene),
        exact_radius=rs,
        radius_error=blast.shock_radius(f, scene) / rs - 1.0,
        radius_over_dx=rs * resolution,
        plateau_density=float(np.mean(f.density[(rad > 0.25 * rs) & (rad < 0.75 * rs)])),
        plateau_std=float(np.std(f.density[(rad > 0.25 * rs) & (rad < 0.75 * rs)])),
        core_density=float(np.mean(f.density[rad < 0.25 * rs])),
        sector_std=float(np.std(sectors) / np.mean(sectors)),
        energy_drift=blast.total_energy(f, scene) / e0 - 1.0,
        min_density=float(min(np.min(g.density) for g in r.frames)),
        min_pressure=float(min(np.min(g.pressure) for g in r.frames)),
        scatter=dict(r=rad[::3].tolist(), density=np.asarray(f.density)[::3].tolist()),
    )


def plot(out):
    fig, ax = plt.subplots(1, 4, figsize=(19, 4.2))
    for s in out["sedov"]:
        x = [f["radius_over_dx"] for f in s["frames"]]
        ax[0].plot(
            x,
            [100 * f["error"] for f in s["frames"]],
            "o-",
            ms=3,
            label=f"{s['resolution']} across (AC {s['conductivity']:g})",
        )
    ax[0].axhspan(-3, 3, color="0.9")
    ax[0].axvline(10, color="0.5", lw=0.8, ls=":")
    ax[0].set(
        xlabel="R / dx", ylabel="shock radius error (%)", title="Sedov: R against xi0 (E t²/ρ)^¼"
    )
    ax[0].legend(fontsize=7)
    xi, f_, g, h = blast.sedov_profiles(1.4, 2)
    best = max((s for s in out["sedov"] if s["conductivity"] == 1.0), key=lambda s: s["resolution"])
    big_r = best["frames"][-1]["exact"]
    ax[1].plot(
        np.array(best["profile"]["r"]) / big_r,
        best["profile"]["density"],
        ".-",
        label=f"MPS-AS, {best['resolution']} across (ring means)",
    )
    ax[1].plot(np.r_[xi, 1.0, 1.4], np.r_[g, 1.0, 1.0], "k-", lw=1, label="similarity solution")
    ax[1].set(xlabel="r / R", ylabel="density", title="Sedov at t = 0.1", xlim=(0, 1.4))
    ax[1].legend(fontsize=7)
    if out["noh"]:
        n = out["noh"][-1]
        ax[2].plot(
            n["scatter"]["r"],
            n["scatter"]["density"],
            ".",
            ms=1.5,
            alpha=0.5,
            label=f"MPS-AS, {n['resolution']} per unit length",
        )
        re = np.linspace(1e-3, 0.6, 600)
        ax[2].plot(re, blast.NohProblem().sample(re, 0.6)[0], "k-", lw=1, label="exact")
        ax[2].set(xlabel="r", ylabel="density", title="Noh at t = 0.6", xlim=(0, 0.6), ylim=(0, 20))
        ax[2].legend(fontsize=7)
        res = [n["resolution"] for n in out["noh"]]
        ax[3].plot(
            res, [100 * n["radius_error"] for n in out["noh"]], "o-", label="shock radius error (%)"
        )
        ax[3].plot(
            res,
            [100 * (n["plateau_density"] / 16 - 1) for n in out["noh"]],
            "s-",
            label="plateau density error (%)",
        )
        ax[3].plot(
            res,
            [100 * (n["core_density"] / 16 - 1) for n in out["noh"]],
            "^-",
            label="centre (r < R_s/4) density error (%)",
        )
        ax[3].axhline(0, color="k", lw=0.6)
        ax[3].set(xlabel="spacings per unit length", title="Noh at t = 0.6")
        ax[3].legend(fontsize=7)
    fig.suptitle(f"{out['machine']} — float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "blasts.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    path = HERE / "blasts.json"
    if args.plot_only:
        plot(json.loads(path.read_text()))
        return
    out = dict(
        machine=machine(),
        sedov=[],
        noh=[],
    )
    for res in (40,) if args.quick else (40, 80, 160):
        out["sedov"].append(sedov_run(res))
        print(f"sedov {res}: last error {out['sedov'][-1]['frames'][-1]['error']:+.4f}", flush=True)
    if not args.quick:
        for ac in (0.25, 0.0):
            out["sedov"].append(sedov_run(80, conductivity=ac))
            print(f"sedov 80, AC {ac}: {out['sedov'][-1]['frames'][-1]['error']:+.4f}", flush=True)
    for res in (20,) if args.quick else (20, 30, 40):
        out["noh"].append(noh_run(res))
        print(f"noh {res}: {out['noh'][-1]['radius_error']:+.4f}", flush=True)
    path.write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    main()
