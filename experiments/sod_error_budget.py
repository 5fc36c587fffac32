"""Where Sod's error sits, and what the artificial viscosity can move of it.

* ``budget``: Sod with the MPS scheme (``shock_tube(**MPS_GAS)``, t = 0.2) at 100, 200 and
  400 particles along the tube. The fluid's L1(rho) split by region of the exact solution
  (undisturbed left, rarefaction, left plateau, right plateau between contact and shock,
  undisturbed right): each region's share of
  L1 and its mean error, the right plateau's signed density and pressure error, the L1 of the
  density averaged over the strip's rows (1 spacing bins along the tube), and the largest
  pressure error within 3 l0 of the contact over p*.
* ``dissipation``: L1(rho) at 200 particles with the Morris & Monaghan switch (the MPS scheme's),
  the Cullen & Dehnen switch at ``alpha_max`` 0.9, 1.5 and 2.5, and a constant alpha = 1.

Writes ``experiments/sod_error_budget.json`` and ``sod_error_budget.png`` (about 6 minutes on
2 cores, float64)::

    python experiments/sod_error_budget.py
"""

from __future__ import annotations

import dataclasses
import json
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
from mpsas_jax.riemann import sample, wave_positions  # noqa: E402
from mpsas_jax.scenes import MPS_GAS  # noqa: E402  (the scheme these studies measure)

HERE = Path(__file__).resolve().parent
P_STAR = 0.30313  # Toro (2009), table 4.2, test 1


def _with_switch(scene, switch):
    effects = tuple(
        dataclasses.replace(e, switch=switch) if isinstance(e, m.effects.ArtificialViscosity) else e
        for e in scene.config.effects
    )
    return scene.replace(config=scene.config.replace(effects=effects))


def _fluid(scene, state):
    """``x, rho, P`` of the fluid inside the tube."""
    fl = np.asarray(state.kind) == m.FLUID
    x = np.asarray(state.position)[fl, 0]
    rho, p = np.asarray(state.density)[fl], np.asarray(state.pressure)[fl]
    lo, hi = scene.reference.x_range
    inside = (x >= lo) & (x <= hi)
    return x[inside], rho[inside], p[inside]


def budget(res):
    scene = m.scenes.shock_tube(resolution=res, **MPS_GAS)
    t = scene.t_end
    st = m.simulate(scene, t, progress=False).state
    x, rho, p = _fluid(scene, st)
    rho_e, _, p_e = sample(scene.reference, x, t)
    w = wave_positions(scene.reference, t)
    err, n = np.abs(rho - rho_e), len(x)
    lo, hi = scene.reference.x_range
    names = [
        "undisturbed left",
        "rarefaction",
        "left plateau",
        "right plateau",
        "undisturbed right",
    ]
    edges = [lo, w["left_head"], w["left_tail"], w["contact"], w["right_shock"], hi]
    regions = {}
    for k, name in enumerate(names):
        s = (x >= edges[k]) & (x < edges[k + 1])
        regions[name] = dict(
            share_of_l1=float(err[s].sum() / err.sum()),
            mean_error=float(err[s].mean()),
            particles=int(s.sum()),
        )
    plateau = (x > w["contact"]) & (x < w["right_shock"])
    dx = (hi - lo) / res
    bins = np.floor((x - lo) / dx).astype(int)
    count = np.bincount(bins)
    ok = count > 0
    mean_rho = (np.bincount(bins, rho) / np.maximum(count, 1))[ok]
    mean_x = (np.bincount(bins, x) / np.maximum(count, 1))[ok]
    near = np.abs(x - w["contact"]) < 3 * scene.config.l0
    return dict(
        resolution=res,
        l1_density=float(err.mean()),
        regions=regions,
        right_plateau_signed_density_error=float((rho - rho_e)[plateau].mean()),
        right_plateau_signed_pressure_error=float((p - p_e)[plateau].mean()),
        row_averaged_l1_density=float(
            np.mean(np.abs(mean_rho - sample(scene.reference, mean_x, t)[0]))
        ),
        contact_max_pressure_error_over_p_star=float(np.abs(p[near] / P_STAR - 1).max()),
        n=n,
    )


def dissipation(res=200):
    variants = [
        ("Morris & Monaghan, alpha_max 0.9 (default)", m.effects.MorrisMonaghan(), 0.9),
        ("Cullen & Dehnen, alpha_max 0.9", m.effects.CullenDehnen(), 0.9),
        ("Cullen & Dehnen, alpha_max 1.5", m.effects.CullenDehnen(), 1.5),
        ("Cullen & Dehnen, alpha_max 2.5", m.effects.CullenDehnen(), 2.5),
        ("constant alpha 1", None, 1.0),
    ]
    rows = []
    for label, switch, a_max in variants:
        scene = _with_switch(m.scenes.shock_tube(resolution=res, **MPS_GAS), switch)
        st = m.simulate(scene, params=scene.params.replace(av_alpha=a_max), progress=False).state
        x, rho, _ = _fluid(scene, st)
        l1 = float(np.mean(np.abs(rho - sample(scene.reference, x, scene.t_end)[0])))
        rows.append(dict(variant=label, resolution=res, l1_density=l1))
        print(rows[-1], flush=True)
    return rows


def main():
    t0 = time.perf_counter()
    rows = []
    for res in (100, 200, 400):
        rows.append(budget(res))
        print({k: v for k, v in rows[-1].items() if k != "regions"}, flush=True)
    diss = dissipation()
    record = dict(
        machine=dict(cpu=platform.processor() or platform.machine(), jax=jax.__version__),
        budget=rows,
        dissipation=diss,
        wall_s=time.perf_counter() - t0,
    )
    (HERE / "sod_error_budget.json").write_text(json.dumps(record, indent=2))
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4))
    names = list(rows[0]["regions"])
    for name in names:
        a.plot(
            [r["resolution"] for r in rows],
            [r["regions"][name]["mean_error"] for r in rows],
            "o-",
            label=name,
        )
    a.set(
        xscale="log",
        yscale="log",
        xlabel="particles along the tube",
        ylabel="mean |rho - rho_exact|",
        title="Sod: error by region",
    )
    a.legend(fontsize=8)
    b.barh([d["variant"] for d in diss], [d["l1_density"] for d in diss])
    b.set(xlabel="L1(rho) at 200 particles", title="the viscosity barely moves it")
    fig.tight_layout()
    fig.savefig(HERE / "sod_error_budget.png", dpi=100)
    print("wrote", HERE / "sod_error_budget.json")


if __name__ == "__main__":
    main()
