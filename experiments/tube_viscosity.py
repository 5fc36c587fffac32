"""The default shock tube's viscosity constants: what they do to the velocity behind Sod's
shock and to the blast waves.

Settings (``SETTINGS``): the package constants, the constants tuned on Sod by
``tune_artificial_viscosity.py --tag default`` (read from its JSON), two settings between them
(alpha = 1.5, beta = 3; alpha_min = 0.2 alone), the package constants with Price's
conductivity, and the MPS scheme (``scenes.MPS_GAS``) for comparison. For each: Sod at 100 particles (L1(rho), the velocity between contact and shock
over ``u*``: largest and standard deviation, the contact's worst pressure), Toro 1, 3 and 4
at 50. For the tuned constants also Sod at 200 and 400, Toro 1, 3, 4 and 5 at 100, Toro 5 at
50 and LeBlanc at 50 (its pre-heating over the shock's travel). Writes
``experiments/tube_viscosity.json`` and ``.png`` (about 7 minutes on a 2-core CPU,
float64)::

    python experiments/tube_viscosity.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import riemann  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    contact_pressure_error,
    preheating_extent,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402

TUNED = json.loads((HERE / "tune_artificial_viscosity_default.json").read_text())["tuned"]
#: label: (params to change, scene options)
SETTINGS = {
    "package constants": ({}, {}),
    "tuned on Sod": (TUNED, {}),
    "alpha 1.5, beta 3": (dict(av_alpha=1.5, av_beta=3.0), {}),
    "alpha_min 0.2": (dict(av_alpha_min=0.2), {}),
    "package constants, conductivity": ({}, dict(conductivity=True)),
    "MPS scheme": ({}, dict(m.scenes.MPS_GAS)),
}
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


def ringing(state, scene):
    """The velocity between the contact and the shock (3 spacings in from each) over ``u*``:
    its largest value and its standard deviation."""
    prob, t = scene.reference, float(np.asarray(state.time))
    waves = riemann.wave_positions(prob, t)
    dx = (prob.x_range[1] - prob.x_range[0]) / scene.options["resolution"]
    x, u = np.asarray(state.position)[:, 0], np.asarray(state.velocity)[:, 0]
    band = (np.asarray(state.kind) == m.FLUID) & (x > waves["contact"] + 3 * dx)
    band &= x < waves["right_shock"] - 3 * dx
    u_star = prob.star()[1]
    return float(u[band].max() / u_star), float(u[band].std() / u_star)


def run(name, n, changes, options):
    prob = riemann.standard_problems()[name][0]
    scene = m.scenes.shock_tube_for(prob, n, **options)
    st = m.simulate(scene, prob.t_end, params=scene.params.replace(**changes), progress=False)
    st = st.state
    row = dict(problem=name, resolution=n, l1_density=shock_tube_errors(st, scene)["l1_density"])
    if name == "sod":
        row["velocity_max"], row["velocity_std"] = ringing(st, scene)
        row["contact"] = contact_pressure_error(st, scene)
    if name == "leblanc":
        travel = riemann.wave_positions(prob, prob.t_end)["right_shock"] - prob.x0
        row["preheating_over_travel"] = preheating_extent(st, scene) / travel
    print(row, flush=True)
    return row


def plot(out):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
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
    axes[0].set_xticklabels(labels, rotation=20, fontsize=7)
    axes[1].set(
        xticks=[0.35, 4.35, 8.35], title="L1(rho) at 50 over that with the package constants"
    )
    axes[1].set_xticklabels(["Toro 1", "Toro 3", "Toro 4"])
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[1].legend(fontsize=7)
    fig.suptitle(f"the default tube's viscosity constants; {out['machine']}, float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "tube_viscosity.png", dpi=110)


def main():
    out = dict(machine=machine(), tuned=TUNED, settings={})
    for label, (changes, options) in SETTINGS.items():
        cases = BASE + (MORE if label == "tuned on Sod" else [])
        out["settings"][label] = [run(name, n, changes, options) for name, n in cases]
        (HERE / "tube_viscosity.json").write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
