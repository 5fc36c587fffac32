"""The shock tube's contacts with and without particle shifting (``effects.ParticleShifting``).

For the default tube (shifting on) and the same tube with ``shifting=False``: Sod at 100, 200
and 400 particles along the tube, and Toro 1, Einfeldt 123, Toro 3, 4, 5 and LeBlanc at 50 and
100. Each row records the L1 errors of rho, u and P, the worst pressure within 3 spacings of
the contact over ``p*`` (``validation.contact_pressure_error``), Sod's velocity between contact
and shock (``validation.plateau_velocity``), LeBlanc's pre-heating over the shock's travel and
the wall time (compile included). Then Sod at 100 over the shift coefficient (0, 0.25, 0.5, 1,
2) and the pressure span (0.5, 1, 2). The figure shows Sod's contact at 100 (pressure and
density along one row of particles) and the trade between the contact and L1(rho). Writes
``experiments/contact_shifting.json`` and ``.png`` (about 10 minutes on a 2-core CPU,
float64)::

    python experiments/contact_shifting.py [--plot-only]
"""

from __future__ import annotations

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
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import effects as fx  # noqa: E402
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

CASES = [("sod", n) for n in (100, 200, 400)] + [
    (name, n)
    for name in (
        "toro1_modified_sod",
        "einfeldt_123",
        "toro3_blast_left",
        "toro4_blast_right",
        "toro5_shock_collision",
        "leblanc",
    )
    for n in (50, 100)
]
COEFFICIENTS = (0.0, 0.25, 0.5, 1.0, 2.0)
SPANS = (0.5, 1.0, 2.0)


def _scene(name, n, shifting=True, span=None):
    scene = m.scenes.shock_tube_for(riemann.standard_problems()[name][0], n, shifting=shifting)
    if span is not None:
        effects = tuple(
            dataclasses.replace(e, pressure_span=span) if isinstance(e, fx.ParticleShifting) else e
            for e in scene.config.effects
        )
        scene = scene.replace(config=scene.config.replace(effects=effects))
    return scene


def run(name, n, shifting=True, coefficient=None, span=None, keep=False):
    scene = _scene(name, n, shifting, span)
    params = scene.params
    if coefficient is not None:
        params = params.replace(shift_coefficient=coefficient)
    t0 = time.perf_counter()
    st = m.simulate(scene, scene.t_end, params=params, progress=False).state
    wall = time.perf_counter() - t0
    row = dict(problem=name, resolution=n, shifting=shifting, wall_s_with_compile=wall)
    if coefficient is not None:
        row["shift_coefficient"] = coefficient
    if span is not None:
        row["pressure_span"] = span
    err = shock_tube_errors(st, scene)
    row.update({k: err[k] for k in ("l1_density", "l1_velocity", "l1_pressure")})
    contact = contact_pressure_error(st, scene)  # NaN where no gas is near the contact
    row["contact"] = contact if np.isfinite(contact) else None
    if name == "sod":
        row["velocity_max"], row["velocity_std"] = plateau_velocity(st, scene)
    if name == "leblanc":
        travel = riemann.wave_positions(scene.reference, scene.t_end)["right_shock"]
        row["preheating_over_travel"] = preheating_extent(st, scene) / (travel - scene.reference.x0)
    if keep:
        row["profile"] = _contact_row(st, scene)
    print({k: v for k, v in row.items() if k != "profile"}, flush=True)
    return row


def _contact_row(state, scene):
    """x, rho and P of the lowest row of particles within 8 spacings of Sod's contact."""
    fluid = np.asarray(state.kind) == m.FLUID
    x, y = np.asarray(state.position)[:, 0], np.asarray(state.position)[:, 1]
    xc = riemann.wave_positions(scene.reference, scene.t_end)["contact"]
    dx = 1.0 / scene.options["resolution"]
    row = fluid & (y < y[fluid].min() + 0.5 * dx) & (np.abs(x - xc) < 8 * dx)
    order = np.argsort(x[row])
    pick = lambda q: np.asarray(q)[row][order].tolist()  # noqa: E731
    return dict(x=pick(x), density=pick(state.density), pressure=pick(state.pressure))


def plot(out):
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2))
    prob = riemann.standard_problems()["sod"][0]
    xs = np.linspace(0.6, 0.8, 801)
    rho_e, _, p_e = riemann.sample(prob, xs, prob.t_end)
    for row, style in ((out["sod_shifting"], "o-"), (out["sod_plain"], "s--")):
        lab = "shifting" if row["shifting"] else "no shifting"
        prof = row["profile"]
        axes[0].plot(prof["x"], prof["pressure"], style, ms=4, label=lab)
        axes[1].plot(prof["x"], prof["density"], style, ms=4, label=lab)
    axes[0].plot(xs, p_e, "k-", lw=0.8, label="exact")
    axes[1].plot(xs, rho_e, "k-", lw=0.8, label="exact")
    lo, hi = min(out["sod_plain"]["profile"]["x"]), max(out["sod_plain"]["profile"]["x"])
    for ax, what in zip(axes[:2], ("pressure", "density")):
        ax.set(xlim=(lo, hi), xlabel="x", title=f"Sod at 100, one row at the contact: {what}")
        ax.legend(fontsize=7)
    sweep = out["coefficients"]
    axes[2].plot([r["contact"] for r in sweep], [r["l1_density"] for r in sweep], "o-")
    for r in sweep:
        axes[2].annotate(f"C={r['shift_coefficient']:g}", (r["contact"], r["l1_density"]),
                         fontsize=7, xytext=(3, 3), textcoords="offset points")  # fmt: skip
    axes[2].axvline(0.05, color="k", lw=0.6, ls=":")
    axes[2].set(xlabel="worst P within 3 dx of the contact, off p*", ylabel="L1(rho)",
                title="Sod at 100 over the shift coefficient")  # fmt: skip
    fig.suptitle(f"particle shifting at the contact; {out['machine']}, float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "contact_shifting.png", dpi=110)


def main():
    path = HERE / "contact_shifting.json"
    if "--plot-only" in sys.argv[1:]:  # redraw the figure from the JSON
        return plot(json.loads(path.read_text()))
    out = dict(machine=machine())
    out["sod_shifting"] = run("sod", 100, True, keep=True)
    out["sod_plain"] = run("sod", 100, False, keep=True)
    out["tubes"] = [run(name, n, s) for name, n in CASES for s in (True, False)]
    path.write_text(json.dumps(out, indent=1))
    out["coefficients"] = [run("sod", 100, coefficient=c) for c in COEFFICIENTS]
    out["spans"] = [run("sod", 100, span=s) for s in SPANS]
    path.write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
