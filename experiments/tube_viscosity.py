"""The default shock tube's viscosity: its switch and constants, and what they do to the
velocity behind Sod's shock and to the blast waves.

Settings (``SETTINGS``): the package's tube (Cullen & Dehnen's switch), the same tube with
Morris & Monaghan's switch, the constants tuned on Sod by ``tune_artificial_viscosity.py --tag
default`` (read from its JSON), Morris & Monaghan's switch with the constants tuned for it
(``_default_mm.json``), ``alpha_max = 2`` with ``beta`` kept (a setting between the package's
and the tuned ones), the package's tube with Price's conductivity, and the MPS scheme
(``scenes.MPS_GAS``) for comparison. Every setting but the MPS scheme keeps the tube's
particle shift. For each: Sod at 100 particles (L1(rho), the velocity between contact and
shock over ``u*`` (``validation.plateau_velocity``): largest and standard deviation, the
contact's worst pressure), Toro 1, 3 and 4 at 50. For the first four also Sod at 200 and
400, Toro 1, 3, 4 and 5 at 100, Toro 5 at 50 and LeBlanc at 50 (its pre-heating over the
shock's travel). Every row records its wall time (compile included). Writes
``experiments/tube_viscosity.json`` and ``.png`` (about 15 minutes on a 2-core CPU,
float64)::

    python experiments/tube_viscosity.py [--plot-only]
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

import mpsas_jax as m  # noqa: E402
from mpsas_jax import riemann  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    contact_pressure_error,
    plateau_velocity,
    preheating_extent,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402

TUNED = json.loads((HERE / "tune_artificial_viscosity_default.json").read_text())["tuned"]
TUNED_MM = json.loads((HERE / "tune_artificial_viscosity_default_mm.json").read_text())["tuned"]
#: label: (params to change, scene options)
SETTINGS = {
    "package constants": ({}, {}),
    "Morris & Monaghan switch": ({}, dict(switch="morris_monaghan")),
    "tuned on Sod": (TUNED, {}),
    "Morris & Monaghan, tuned on Sod for it": (TUNED_MM, dict(switch="morris_monaghan")),
    "alpha_max 2": (dict(av_alpha=2.0), {}),
    "package constants, conductivity": ({}, dict(conductivity=True)),
    "MPS scheme": ({}, dict(m.scenes.MPS_GAS)),
}
#: the settings that also run ``MORE``
FULL = (
    "package constants",
    "Morris & Monaghan switch",
    "tuned on Sod",
    "Morris & Monaghan, tuned on Sod for it",
)
BASE = [
    ("sod", 100),
    ("toro1_modified_sod", 50),
    ("toro3_blast_left", 50),
    ("toro4_blast_right", 50),
]
MORE = (
    [("sod", 200), ("sod", 400), ("toro5_shock_collision", 50), ("leblanc", 50)]
    + [(name, 100) for name in ("toro1_modified_sod", "toro3_blast_left", "toro4_blast_right")]
    + [("toro5_shock_collision", 100)]
)


def run(name, n, changes, options):
    prob = riemann.standard_problems()[name][0]
    scene = m.scenes.shock_tube_for(prob, n, **options)
    t0 = time.perf_counter()
    st = m.simulate(scene, prob.t_end, params=scene.params.replace(**changes), progress=False)
    wall, st = time.perf_counter() - t0, st.state
    err = shock_tube_errors(st, scene)
    row = dict(problem=name, resolution=n, wall_s_with_compile=wall)
    row.update({k: err[k] for k in ("l1_density", "l1_velocity", "l1_pressure")})
    if name == "sod":
        row["velocity_max"], row["velocity_std"] = plateau_velocity(st, scene)
        row["contact"] = contact_pressure_error(st, scene)
    if name == "leblanc":
        travel = riemann.wave_positions(prob, prob.t_end)["right_shock"] - prob.x0
        row["preheating_over_travel"] = preheating_extent(st, scene) / travel
    print(row, flush=True)
    return row


def plot(out):
    fig, axes = plt.subplots(1, 3, figsize=(16, 4))
    labels = list(out["settings"])
    for i, label in enumerate(labels):
        rows = {(r["problem"], r["resolution"]): r for r in out["settings"][label]}
        sod = rows["sod", 100]
        axes[0].bar(i, sod["velocity_max"] - 1, color=f"C{i}")
        for k, name in enumerate(("toro1_modified_sod", "toro3_blast_left", "toro4_blast_right")):
            base = out["settings"]["package constants"]
            ref = {(r["problem"], r["resolution"]): r for r in base}[name, 50]["l1_density"]
            axes[1].bar(4 * k + 0.7 * i / len(labels), rows[name, 50]["l1_density"] / ref,
                        width=0.7 / len(labels), color=f"C{i}", label=label if k == 0 else None)  # fmt: skip
    axes[0].set(xticks=range(len(labels)), title="Sod at 100: largest u behind the shock / u* - 1")
    axes[0].set_xticklabels(labels, rotation=30, ha="right", fontsize=7)
    axes[1].set(
        xticks=[0.35, 4.35, 8.35], title="L1(rho) at 50 over that with the package constants"
    )
    axes[1].set_xticklabels(["Toro 1", "Toro 3", "Toro 4"])
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[1].set_ylim(0.0, 2.6)  # room for the legend above the bars
    axes[1].legend(fontsize=6, loc="upper left")
    for i, label in enumerate(labels):
        sod = sorted((r["resolution"], r["l1_density"]) for r in out["settings"][label]
                     if r["problem"] == "sod")  # fmt: skip
        if len(sod) > 1:
            axes[2].loglog(*zip(*sod), "o-", color=f"C{i}", label=label)
    axes[2].set(xlabel="particles along the tube", ylabel="L1(rho)", title="Sod")
    axes[2].legend(fontsize=7)
    fig.suptitle(f"the default tube's viscosity constants; {out['machine']}, float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "tube_viscosity.png", dpi=110)


def main():
    if "--plot-only" in sys.argv[1:]:  # redraw the figure from the JSON
        return plot(json.loads((HERE / "tube_viscosity.json").read_text()))
    out = dict(machine=machine(), tuned=TUNED, settings={})
    for label, (changes, options) in SETTINGS.items():
        cases = BASE + (MORE if label in FULL else [])
        out["settings"][label] = [run(name, n, changes, options) for name, n in cases]
        (HERE / "tube_viscosity.json").write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
