"""The gas's own kernel: the MPS weight against the Wendland-equivalent weight on Sod's problem.

Every run starts from the MPS scheme's tube (``shock_tube(**MPS_GAS)``: a sharp start, the
continuity density, conductivity) and changes the weight. For each kernel
(``IdealGas(kernel=..., radius=...)``: ``MPSWeight`` at 3.5 l0, and ``WendlandWeight`` at 3.0
and 3.5 l0), Sod's problem at 50/100/200/400 particles along the tube
to t = 0.2: L1 errors of rho, u and P against the exact solution, the largest transverse speed
at the end (over u* = 0.927), the fitted order of L1(rho) over 100-400, steps and wall time
(compile included). Then the hard Riemann problems at 50 particles with the Wendland weight at
3.0 l0: whether they finish, their smallest density and pressure, the energy change where the
tube is closed and the blast waves' shock errors over their travel. Last, Sod's contact (the
largest pressure error within 3 spacings of it) at 100 and 200 with each kernel, and LeBlanc's
pre-heating (how far beyond the exact shock the gas has e > 1.01 e_R) at 50 and 100. And the
artificial conductivity's part (``--conductivity``): Sod at 100/200/400 (L1, transverse speed,
contact) and Toro 1, 3, 4 and 5 at 50/100 (L1), with the MPS weight, the Wendland weight, and
the Wendland weight without conductivity (``av_conductivity = 0``). Last (``--smoothing``),
Sod at 100/200/400 with the initial jump smoothed over 1 and 2 spacings
(``shock_tube(smoothing=...)``): L1, transverse speed and the contact's pressure error.

Writes ``experiments/gas_kernels.json`` and ``gas_kernels.png``. About 40 minutes in all on a
2-core CPU (float64)::

    python experiments/gas_kernels.py [--plot-only] [--contacts] [--conductivity] [--smoothing]

``--contacts``, ``--conductivity`` and ``--smoothing`` rerun only that part and merge it into the JSON.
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
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import effects as fx  # noqa: E402
from mpsas_jax import riemann  # noqa: E402
from mpsas_jax.kernel import MPSWeight, WendlandWeight  # noqa: E402
from mpsas_jax.scenes import MPS_GAS  # noqa: E402  (the scheme these studies measure)
from mpsas_jax.validation import (  # noqa: E402
    contact_pressure_error,
    preheating_extent,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402  (the same record of the machine)

KERNELS = {
    "MPS 3.5 l0": (MPSWeight(), 3.5),
    "Wendland 3.0 l0": (WendlandWeight(), 3.0),
    "Wendland 3.5 l0": (WendlandWeight(), 3.5),
}
U_STAR = 0.92745


def with_kernel(scene, kernel, radius):
    effects = tuple(
        dataclasses.replace(e, kernel=kernel, radius=radius) if isinstance(e, fx.IdealGas) else e
        for e in scene.config.effects
    )
    return scene.replace(config=scene.config.replace(effects=effects))


def total_energy(state):
    f = np.asarray(state.kind) == m.FLUID
    v, e = np.asarray(state.velocity)[f], np.asarray(state.energy)[f]
    return float(np.sum(np.asarray(state.mass)[f] * (0.5 * np.sum(v * v, -1) + e)))


def transverse(state):
    """The largest transverse speed of the gas over ``u*``."""
    fluid = np.asarray(state.kind) == m.FLUID
    return float(np.abs(np.asarray(state.velocity)[fluid, 1]).max() / U_STAR)


def order_100_400(rows, key="l1_density"):
    """The fitted order of an L1 error (``key``; default L1(rho)) between the rows at 100 and
    400 particles."""
    l1 = {r["resolution"]: r[key] for r in rows}
    return float(np.log(l1[100] / l1[400]) / np.log(4.0))


def sod(kernel, radius, resolution):
    scene = with_kernel(m.scenes.shock_tube(resolution=resolution, **MPS_GAS), kernel, radius)
    t0 = time.perf_counter()
    r = m.simulate(scene, 0.2, progress=False)
    wall = time.perf_counter() - t0
    err = shock_tube_errors(r.state, scene)
    return dict(
        resolution=resolution,
        l1_density=err["l1_density"],
        l1_velocity=err["l1_velocity"],
        l1_pressure=err["l1_pressure"],
        transverse=transverse(r.state),
        steps=int(r.stats["steps"]),
        wall_s=wall,
    )


def hard(name, kernel, radius):
    prob = riemann.standard_problems()[name][0]
    scene = with_kernel(m.scenes.shock_tube_for(prob, 50, **MPS_GAS), kernel, radius)
    try:
        r = m.simulate(scene, prob.t_end, progress=False)
    except m.SimulationError as exc:
        return dict(name=name, finished=False, error=str(exc).splitlines()[0])
    st = r.state
    f = np.asarray(st.kind) == m.FLUID
    out = dict(
        name=name,
        finished=True,
        min_density=float(np.asarray(st.density)[f].min()),
        min_pressure=float(np.asarray(st.pressure)[f].min()),
        energy_change=total_energy(st) / total_energy(scene.state) - 1.0,
    )
    err = shock_tube_errors(st, scene)
    for side in ("right_shock", "left_shock"):
        if f"{side}_error" in err and name.startswith(
            "toro3" if side == "right_shock" else "toro4"
        ):
            travel = abs(err["exact_waves"][side] - prob.x0)
            out["shock_error_over_travel"] = err[f"{side}_error"] / travel
    return out


def contacts_and_preheating():
    """Sod's contact (the largest pressure error within 3 spacings of it) with each kernel at
    100 and 200, and LeBlanc's pre-heating (how far beyond the exact shock e > 1.01 e_R) with
    the MPS weight at 50 and 100 (the Wendland run does not finish)."""
    out = dict(sod_contact={}, leblanc_preheating={})
    for label, (kernel, radius) in KERNELS.items():
        for n in (100, 200):
            scene = with_kernel(m.scenes.shock_tube(resolution=n, **MPS_GAS), kernel, radius)
            st = m.simulate(scene, 0.2, progress=False).state
            out["sod_contact"][f"{label}, {n}"] = contact_pressure_error(st, scene)
    prob = riemann.standard_problems()["leblanc"][0]
    for n in (50, 100):
        scene = m.scenes.shock_tube_for(prob, n, **MPS_GAS)
        st = m.simulate(scene, prob.t_end, progress=False).state
        extent = preheating_extent(st, scene)
        travel = riemann.wave_positions(prob, prob.t_end)["right_shock"] - prob.x0
        out["leblanc_preheating"][f"MPS 3.5 l0, {n}"] = dict(
            extent=extent, over_travel=extent / travel
        )
    return out


CONDUCTIVITY = {
    "MPS 3.5 l0": (MPSWeight(), 3.5, 1.0),
    "Wendland 3.0 l0": (WendlandWeight(), 3.0, 1.0),
    "Wendland 3.0 l0, no conductivity": (WendlandWeight(), 3.0, 0.0),
}
TUBES = ("toro1_modified_sod", "toro3_blast_left", "toro4_blast_right", "toro5_shock_collision")


SMOOTHED = {
    "MPS 3.5 l0, smoothing 1": (MPSWeight(), 3.5, 1.0, 1.0),
    "Wendland 3.0 l0, smoothing 1": (WendlandWeight(), 3.0, 1.0, 1.0),
    "Wendland 3.0 l0, smoothing 2": (WendlandWeight(), 3.0, 1.0, 2.0),
    "Wendland 3.0 l0, smoothing 1, no conductivity": (WendlandWeight(), 3.0, 0.0, 1.0),
    "Wendland 3.0 l0, smoothing 1.5, no conductivity": (WendlandWeight(), 3.0, 0.0, 1.5),
    "Wendland 3.0 l0, smoothing 2, no conductivity": (WendlandWeight(), 3.0, 0.0, 2.0),
}


def tube_errors(name, resolution, kernel, radius, conductivity, smoothing=0.0):
    """L1 errors (and for Sod the transverse speed and the contact's pressure error)."""
    prob = riemann.standard_problems()[name][0]
    scene = m.scenes.shock_tube_for(prob, resolution, **dict(MPS_GAS, smoothing=smoothing))
    scene = with_kernel(scene, kernel, radius)
    scene = scene.replace(params=scene.params.replace(av_conductivity=conductivity))
    st = m.simulate(scene, prob.t_end, progress=False).state
    err = shock_tube_errors(st, scene)
    row = dict(resolution=resolution)
    row.update({k: err[k] for k in ("l1_density", "l1_velocity", "l1_pressure")})
    if name == "sod":
        row["transverse"] = transverse(st)
        row["contact"] = contact_pressure_error(st, scene)
    return row


def conductivity():
    """Sod at 100/200/400 and Toro 1, 3, 4, 5 at 50/100 with each of ``CONDUCTIVITY``."""
    out = {}
    for label, (kernel, radius, alpha_u) in CONDUCTIVITY.items():
        res = {"sod": [tube_errors("sod", n, kernel, radius, alpha_u) for n in (100, 200, 400)]}
        for name in TUBES:
            res[name] = [tube_errors(name, n, kernel, radius, alpha_u) for n in (50, 100)]
        rows = res["sod"]
        res["sod_order_100_400"] = order_100_400(rows)
        out[label] = res
        print(label, res, flush=True)
    return out


def smoothed():
    """Sod at 100/200/400 from a smoothed initial jump, with each of ``SMOOTHED`` (the orders
    of L1 in density, velocity and pressure), and Toro 3 at 50/100 with the same set-up: a
    set-up that only suits Sod is not a scheme."""
    out = {}
    for label, (kernel, radius, alpha_u, width) in SMOOTHED.items():
        rows = [tube_errors("sod", n, kernel, radius, alpha_u, width) for n in (100, 200, 400)]
        toro3 = [
            tube_errors("toro3_blast_left", n, kernel, radius, alpha_u, width) for n in (50, 100)
        ]
        out[label] = dict(
            sod=rows,
            sod_order_100_400=order_100_400(rows),
            sod_order_100_400_velocity=order_100_400(rows, "l1_velocity"),
            sod_order_100_400_pressure=order_100_400(rows, "l1_pressure"),
            toro3=toro3,
        )
        print(label, out[label], flush=True)
    return out


def plot(out):
    fig, ax = plt.subplots(1, 4, figsize=(20, 4.2))
    for label, rows in out["sod"].items():
        n = [r["resolution"] for r in rows]
        ax[0].loglog(n, [r["l1_density"] for r in rows], "o-", label=label)
        ax[1].loglog(n, [r["l1_pressure"] for r in rows], "o-", label=label)
        ax[2].semilogy(n, [max(r["transverse"], 1e-16) for r in rows], "o-", label=label)
    for label, res in out.get("smoothed", {}).items():
        rows = res["sod"]
        n = [r["resolution"] for r in rows]
        ax[0].loglog(n, [r["l1_density"] for r in rows], "s--", label=label)
        ax[1].loglog(n, [r["l1_pressure"] for r in rows], "s--", label=label)
        ax[2].semilogy(n, [max(r["transverse"], 1e-16) for r in rows], "s--", label=label)
    ax[0].plot([200, 400], [6e-3, 4e-3], "k*", ms=9, label="targets")
    ax[0].set(xlabel="particles along the tube", ylabel="L1(ρ)", title="Sod, t = 0.2")
    ax[1].set(xlabel="particles along the tube", ylabel="L1(P)")
    ax[2].axhline(0.01, color="k", lw=0.7, ls=":")
    ax[2].set(xlabel="particles along the tube", ylabel="max |v_y| / u*", title="transverse speed")
    ax[0].legend(fontsize=7)
    for i, (label, res) in enumerate(out.get("conductivity", {}).items()):
        for name, style in (("sod", "-"), ("toro3_blast_left", "--")):
            rows = res[name]
            ax[3].loglog(
                [r["resolution"] for r in rows],
                [r["l1_density"] for r in rows],
                "o" + style,
                color=f"C{i}",
                label=f"{name.split('_')[0]}, {label}",
            )
    ax[3].set(
        xlabel="particles along the tube",
        ylabel="L1(ρ)",
        title="artificial conductivity: Sod (—) and Toro 3 (--)",
    )
    ax[3].legend(fontsize=6)
    fig.suptitle(f"{out['machine']} — float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "gas_kernels.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument(
        "--contacts", action="store_true", help="rerun only the contact and pre-heating part"
    )
    ap.add_argument("--conductivity", action="store_true", help="rerun only the conductivity part")
    ap.add_argument("--smoothing", action="store_true", help="rerun only the smoothed starts")
    args = ap.parse_args()
    path = HERE / "gas_kernels.json"
    if args.plot_only:
        plot(json.loads(path.read_text()))
        return
    if args.contacts or args.conductivity or args.smoothing:
        out = json.loads(path.read_text())
        if args.contacts:
            out["contacts_and_preheating"] = contacts_and_preheating()
        if args.conductivity:
            out["conductivity"] = conductivity()
        if args.smoothing:
            out["smoothed"] = smoothed()
        path.write_text(json.dumps(out, indent=1))
        plot(out)
        return
    out = dict(machine=machine(), sod={})
    for label, (kernel, radius) in KERNELS.items():
        out["sod"][label] = [sod(kernel, radius, n) for n in (50, 100, 200, 400)]
        rows = out["sod"][label]
        order = order_100_400(rows)
        out.setdefault("order_100_400", {})[label] = float(order)
        print(label, [round(r["l1_density"], 5) for r in rows], f"order {order:.2f}", flush=True)
    names = ("toro3_blast_left", "toro4_blast_right", "einfeldt_123", "toro5_shock_collision")
    out["hard_wendland_3.0"] = [hard(n, WendlandWeight(), 3.0) for n in names + ("leblanc",)]
    print(out["hard_wendland_3.0"], flush=True)
    out["contacts_and_preheating"] = contacts_and_preheating()
    out["conductivity"] = conductivity()
    out["smoothed"] = smoothed()
    path.write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
