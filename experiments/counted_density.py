"""The gas's density counted through strong shocks (``IdealGas(count_above=20)``) against the
continuity density, on every shock tube.

Set-ups (``SETUPS``): the MPS scheme (MPS weight at 3.5 l0), the Wendland weight at 3.0 l0
with and without the count, and the Wendland weight from a start smoothed over two spacings
with the count, with and without conductivity, and over one and 1.5 spacings without it, all
with Morris & Monaghan's switch; and over one spacing without conductivity with Cullen &
Dehnen's switch (the default scheme). For each:
Sod at 100 / 200 / 400 particles along the tube (L1 of rho, u and P, the fitted order over
100-400, the transverse speed over u*, the contact's pressure error), Toro 1, 3, 4, 5 and
Einfeldt 123 at 50 / 100 (Toro 3 also at 200), and LeBlanc at 50 / 100 (whether it finishes,
energy change, L1, the extent of ``e > 1.01 e_R`` beyond the exact shock over the shock's
travel). Writes ``experiments/counted_density.json`` and ``.png`` (about an hour on a
2-core CPU, float64)::

    python experiments/counted_density.py [--setups NAME ...] [--plot-only]

``--setups`` reruns only the named set-ups and merges them into the JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import effects as fx  # noqa: E402
from mpsas_jax import riemann  # noqa: E402
from mpsas_jax.kernel import MPSWeight, WendlandWeight  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    contact_pressure_error,
    preheating_extent,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402
from gas_kernels import order_100_400, total_energy, transverse  # noqa: E402

#: label: (kernel, radius, av_conductivity, smoothing in spacings, count_above, switch)
SETUPS = {
    "MPS 3.5 l0": (MPSWeight(), 3.5, 1.0, 0.0, 0.0, "morris_monaghan"),
    "Wendland 3.0 l0": (WendlandWeight(), 3.0, 1.0, 0.0, 0.0, "morris_monaghan"),
    "Wendland 3.0 l0, counted": (WendlandWeight(), 3.0, 1.0, 0.0, 20.0, "morris_monaghan"),
    "Wendland 3.0 l0, smoothing 2, counted": (
        WendlandWeight(), 3.0, 1.0, 2.0, 20.0, "morris_monaghan",
    ),
    "Wendland 3.0 l0, smoothing 2, no conductivity, counted": (
        WendlandWeight(), 3.0, 0.0, 2.0, 20.0, "morris_monaghan",
    ),
    "Wendland 3.0 l0, smoothing 1, no conductivity, counted": (
        WendlandWeight(), 3.0, 0.0, 1.0, 20.0, "morris_monaghan",
    ),
    "Wendland 3.0 l0, smoothing 1.5, no conductivity, counted": (
        WendlandWeight(), 3.0, 0.0, 1.5, 20.0, "morris_monaghan",
    ),
    "Wendland 3.0 l0, smoothing 1, no conductivity, counted, Cullen & Dehnen": (
        WendlandWeight(), 3.0, 0.0, 1.0, 20.0, "cullen_dehnen",
    ),
}  # fmt: skip
TUBES = {
    "toro1_modified_sod": (50, 100),
    "toro3_blast_left": (50, 100, 200),
    "toro4_blast_right": (50, 100),
    "toro5_shock_collision": (50, 100),
    "einfeldt_123": (50, 100),
}


def scene_for(name, resolution, setup):
    kernel, radius, alpha_u, smoothing, count_above, switch = setup
    prob = riemann.standard_problems()[name][0]
    # from the MPS scheme's tube, whose conductivity term the set-up's alpha_u then scales
    # (0: the term adds exactly nothing, as in the default tube without it)
    options = dict(m.scenes.MPS_GAS, smoothing=smoothing, switch=switch)
    scene = m.scenes.shock_tube_for(prob, resolution, **options)
    effects = tuple(
        dataclasses.replace(e, kernel=kernel, radius=radius, count_above=count_above)
        if isinstance(e, fx.IdealGas)
        else e
        for e in scene.config.effects
    )
    scene = scene.replace(config=scene.config.replace(effects=effects))
    return scene.replace(params=scene.params.replace(av_conductivity=alpha_u)), prob


def tube(name, resolution, setup):
    """One run: L1 errors, wall time; Sod's transverse speed and contact; LeBlanc's finish,
    energy and pre-heating."""
    scene, prob = scene_for(name, resolution, setup)
    t0 = time.perf_counter()
    try:
        st = m.simulate(scene, prob.t_end, progress=False).state
    except m.SimulationError as exc:
        return dict(resolution=resolution, finished=False, error=str(exc).splitlines()[0])
    row = dict(resolution=resolution, finished=True, wall_s=time.perf_counter() - t0)
    err = shock_tube_errors(st, scene)
    row.update({k: err[k] for k in ("l1_density", "l1_velocity", "l1_pressure")})
    if name == "sod":
        row["transverse"] = transverse(st)
        row["contact"] = contact_pressure_error(st, scene)
    if name == "leblanc":
        travel = riemann.wave_positions(prob, prob.t_end)["right_shock"] - prob.x0
        row["preheating_over_travel"] = preheating_extent(st, scene) / travel
        row["energy_change"] = total_energy(st) / total_energy(scene.state) - 1.0
    print(name, {k: v for k, v in row.items()}, flush=True)
    return row


def run_setup(setup):
    res = {"sod": [tube("sod", n, setup) for n in (100, 200, 400)]}
    for name, resolutions in TUBES.items():
        res[name] = [tube(name, n, setup) for n in resolutions]
    res["leblanc"] = [tube("leblanc", n, setup) for n in (50, 100)]
    for key in ("l1_density", "l1_velocity", "l1_pressure"):
        res[f"sod_order_100_400_{key}"] = order_100_400(res["sod"], key)
    return res


def plot(out):
    names = ["sod"] + list(TUBES) + ["leblanc"]
    fig, axes = plt.subplots(1, len(names), figsize=(3.1 * len(names), 3.6))
    labels = [label for label in SETUPS if label in out["setups"]]
    for i, label in enumerate(labels):
        res = out["setups"][label]
        for ax, name in zip(axes, names):
            rows = [r for r in res[name] if r.get("finished")]
            ax.loglog(
                [r["resolution"] for r in rows], [r["l1_density"] for r in rows], "o-",
                color=f"C{i}", label=label,
            )  # fmt: skip
            ax.set(title=name.split("_")[0], xlabel="particles along the tube")
            ns = [r["resolution"] for r in res[name]]
            ax.minorticks_off()
            ax.set_xticks(ns, [str(n) for n in ns])
    axes[0].set_ylabel("L1(ρ)")
    axes[0].plot([200, 400], [6e-3, 4e-3], "k*", ms=8, label="Sod targets")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=6, fontsize=7)
    fig.suptitle(f"counted density through strong shocks; {out['machine']}, float64", fontsize=9)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(HERE / "counted_density.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setups", nargs="*", choices=list(SETUPS), default=list(SETUPS))
    ap.add_argument("--plot-only", action="store_true")
    args = ap.parse_args()
    path = HERE / "counted_density.json"
    out = json.loads(path.read_text()) if path.exists() else dict(setups={})
    if not args.plot_only:
        out["machine"] = machine()
        for label in args.setups:
            out["setups"][label] = run_setup(SETUPS[label])
            path.write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
