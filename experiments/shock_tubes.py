"""Shock-tube study: Sod convergence, the hard Riemann problems, and the acoustic sound speed.

Produces every shock-tube figure quoted in docs/validation.md and docs/limitations.md:

* Sod at 25/50/100/200/400 particles along the tube: L1 errors of rho, u, P against the exact
  solution, shock/contact position errors, overshoot, the contact's pressure blip and the
  velocity's ringing between contact and shock, energy drift, the fitted orders of L1(rho)
  in l0 over 25-100, 50-100, 50-200, 100-200 and 100-400 (and of L1(u), L1(P) over 100-400),
  wall time (compile excluded: a warm-up run of the same shape precedes the timed one);
* Toro 3, Toro 4, Einfeldt 123, Toro 5 and LeBlanc at 50 particles: finiteness, minimum density
  and pressure, energy drift, worst CG residual, shock position error (or the error raised);
* the standing acoustic wave of ``tests/test_acoustics.py``: measured c / exact c (and the
  largest transverse velocity) for the conservative pressure force on the hexagonal lattice
  (the shock tube's) and the square one, at 64 and 128 particles per wavelength, with the
  tube's Wendland weight (hexagonal) and the MPS weight, at kernel radius 4.0 l0 (square),
  and for the difference form (square).

Writes ``experiments/shock_tubes.json``, ``shock_tubes.png`` (convergence and the hard cases)
and ``shock_tubes_sod.png`` (Sod at 100 particles against the exact solution). Runs in about
fifteen minutes on a 2-core CPU (float64; Sod at 400 takes two thirds of it)::

    python experiments/shock_tubes.py [--quick]

``--quick`` runs Sod at 25/50/100 only and skips LeBlanc; ``--plot-only`` redraws
``shock_tubes.png`` from the JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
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
from mpsas_jax import plot, riemann  # noqa: E402
from mpsas_jax.scenes.gas import gas_material  # noqa: E402
from mpsas_jax.validation import (  # noqa: E402
    contact_pressure_error,
    plateau_velocity,
    shock_tube_errors,
)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))


def total_energy(state):
    f = np.asarray(state.kind) == m.FLUID
    v = np.asarray(state.velocity)[f]
    e = np.asarray(state.energy)[f]
    return float(np.sum(np.asarray(state.mass)[f] * (0.5 * np.sum(v * v, -1) + e)))


def run_timed(scene, t_end):
    m.simulate(scene, t_end)  # compile (and cache) this shape
    t0 = time.perf_counter()
    result = m.simulate(scene, t_end)
    return result, time.perf_counter() - t0


def sod_study(resolutions):
    rows, states = [], {}
    for res in resolutions:
        scene = m.scenes.shock_tube(resolution=res)
        result, wall = run_timed(scene, 0.2)
        err = shock_tube_errors(result.state, scene)
        st = result.state
        vy = np.abs(np.asarray(st.velocity)[np.asarray(st.kind) == m.FLUID, 1]).max()
        rows.append(
            dict(
                resolution=res,
                l0=scene.config.l0,
                particles=scene.num_particles,
                steps=result.stats["steps"],
                wall_s=wall,
                l1_density=err["l1_density"],
                l1_velocity=err["l1_velocity"],
                l1_pressure=err["l1_pressure"],
                shock_error=err["right_shock_error"],
                contact_error=err["contact_error"],
                overshoot=err["overshoot"],
                contact_pressure_error=contact_pressure_error(st, scene),
                plateau_velocity_max_std=_plateau(st, scene),
                energy_drift=total_energy(st) / total_energy(scene.state) - 1,
                max_transverse_velocity=float(vy),
                cg_residual_max=result.stats["cg_residual_max"],
            )
        )
        states[res] = (scene, st)
        print(f"sod {res}: {rows[-1]}", flush=True)
    return rows, states


def _plateau(state, scene):
    """``(max u, std u)/u*`` between contact and shock, or None where no gas lies 3 spacings
    inside both (at 25 particles the plateau is under 6 spacings wide)."""
    try:
        return list(plateau_velocity(state, scene))
    except ValueError:
        return None


def fitted_order(rows, resolutions, key="l1_density"):
    """Log-log slope of ``key`` (L1(rho)) against l0 over the given resolutions (None if fewer
    than 2)."""
    sel = [r for r in rows if r["resolution"] in resolutions]
    if len(sel) < 2:
        return None
    l0 = np.array([r["l0"] for r in sel])
    l1 = np.array([r[key] for r in sel])
    return float(np.polyfit(np.log(l0), np.log(l1), 1)[0])


def hard_cases(names, resolution=50):
    probs = riemann.standard_problems()
    out = {}
    for name in names:
        prob, _, _ = probs[name]
        scene = m.scenes.shock_tube_for(prob, resolution)
        t0 = time.perf_counter()
        try:
            result = m.simulate(scene, prob.t_end)
        except m.SimulationError as exc:
            out[name] = dict(ok=False, error=str(exc).splitlines()[0])
            print(f"{name}: FAILED {out[name]['error']}", flush=True)
            continue
        st = result.state
        f = np.asarray(st.kind) == m.FLUID
        err = shock_tube_errors(st, scene)
        rec = dict(
            ok=True,
            wall_s_with_compile=time.perf_counter() - t0,
            steps=result.stats["steps"],
            finite=all(
                bool(np.all(np.isfinite(np.asarray(getattr(st, k)))))
                for k in ("position", "velocity", "density", "pressure", "energy")
            ),
            min_density=float(np.asarray(st.density)[f].min()),
            min_pressure=float(np.asarray(st.pressure)[f].min()),
            energy_drift=total_energy(st) / total_energy(scene.state) - 1,
            closed=bool(prob.left[1] == 0 and prob.right[1] == 0),
            cg_residual_max=result.stats["cg_residual_max"],
            l1_density=err["l1_density"],
        )
        x = np.asarray(st.position)[f, 0]
        p = np.asarray(st.pressure)[f]
        p_star, _ = prob.star()
        for side in ("right_shock", "left_shock"):
            if side not in err["exact_waves"]:
                continue
            rec[f"{side}_travel"] = abs(err["exact_waves"][side] - prob.x0)
            if f"{side}_error" in err:
                rec[f"{side}_error"] = err[f"{side}_error"]
            else:
                # no mid-pressure crossing near the exact shock: record how far the disturbed
                # gas reaches instead (the outermost particle above the mid pressure) and how
                # hot the gas ahead of the exact shock is
                far = prob.right[2] if side == "right_shock" else prob.left[2]
                mid = 0.5 * (p_star + far)
                xs = err["exact_waves"][side]
                ahead = x > xs if side == "right_shock" else x < xs
                hot = x[p > mid]
                if hot.size:
                    edge = hot.max() if side == "right_shock" else hot.min()
                    rec[f"{side}_disturbed_edge_error"] = float(edge - xs)
                if ahead.any():
                    rec[f"{side}_max_p_ahead_over_p_star"] = float(p[ahead].max() / p_star)
        out[name] = rec
        print(f"{name}: {rec}", flush=True)
    return out


#: the default tube's gas: the Wendland weight at 3.0 l0, counted through strong shocks
WENDLAND_GAS = gas_material("wendland", 20.0)


def acoustic_speeds():
    from test_acoustics import measured_speed, standing_wave

    out = {}
    for label, gas, hexagonal, nx in [
        ("wendland_re3.0_hex", WENDLAND_GAS, True, 64),
        ("wendland_re3.0_hex_nx128", WENDLAND_GAS, True, 128),
        ("conservative_re3.5_hex", fx.IdealGas(), True, 64),
        ("conservative_re3.5_hex_nx128", fx.IdealGas(), True, 128),
        ("conservative_re3.5_square", fx.IdealGas(), False, 64),
        ("conservative_re3.5_square_nx128", fx.IdealGas(), False, 128),
        ("conservative_re4.0_square", fx.IdealGas(radius=4.0), False, 64),
        ("difference_form_re3.5_square", fx.IdealGas(conservative=False), False, 64),
    ]:
        c, _ = measured_speed(standing_wave(gas, nx=nx, hexagonal=hexagonal))
        out[label] = c
        out[label + "_max_transverse_velocity"] = measured_speed.transverse
        print(f"acoustic {label}: c/c_exact = {c:.4f}", flush=True)
    return out


def convergence_figure(record):
    """Sod's L1 errors against l0 and the hard cases' and sound speed's figures, from the JSON
    record."""
    from matplotlib.ticker import NullFormatter

    sod, orders = record["sod"], record["sod_l1_density_order"]
    cases, acoustic = record["hard_cases"], record["acoustic_speed_ratio"]
    fig, (ax, ax_t) = plt.subplots(1, 2, figsize=(13, 4.2), width_ratios=(1, 2))
    l0 = [r["l0"] for r in sod]
    ax.loglog(l0, [r["l1_density"] for r in sod], "o-", label="L1(rho)")
    ax.loglog(l0, [r["l1_velocity"] for r in sod], "s-", label="L1(u)")
    ax.loglog(l0, [r["l1_pressure"] for r in sod], "^-", label="L1(P)")
    ax.set_xlabel("l0")
    ax.set_title(
        f"Sod at t = 0.2: L1(rho) order {orders['25-100']:.2f} (25-100), "
        f"{orders['100-400'] or float('nan'):.2f} (100-400)"
    )
    ax.legend(fontsize=8)
    lines = []
    for k, v in cases.items():
        if not v["ok"]:
            lines.append(f"{k}: FAILED {v['error'][:90]}")
            continue
        shock = v.get("right_shock_error", v.get("left_shock_error"))
        shock_txt = f"shock err {shock:+.4f}, " if shock is not None else ""
        lines.append(
            f"{k}: {shock_txt}energy drift {v['energy_drift']:+.1e}, min rho {v['min_density']:.3g}"
        )
    lines += [
        f"acoustic c/c_exact, {k}: {v:.4f}"
        for k, v in acoustic.items()
        if not k.endswith("_velocity")
    ]
    ax_t.axis("off")
    ax_t.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xticks(l0, [f"{v:.3g}" for v in l0], fontsize=7)
    fig.tight_layout()
    return fig


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--plot-only", action="store_true", help="redraw shock_tubes.png from the JSON")
    args = ap.parse_args()
    if args.plot_only:
        record = json.loads((HERE / "shock_tubes.json").read_text())
        convergence_figure(record).savefig(HERE / "shock_tubes.png", dpi=100)
        return
    resolutions = [25, 50, 100] if args.quick else [25, 50, 100, 200, 400]
    hard = ["toro3_blast_left", "toro4_blast_right", "einfeldt_123", "toro5_shock_collision"]
    if not args.quick:
        hard.append("leblanc")

    sod, states = sod_study(resolutions)
    # the order up to the default resolution (the test's range) and above it (where the
    # transverse lattice instability sets the error)
    orders = {
        f"{a}-{b}": fitted_order(sod, [r for r in resolutions if a <= r <= b])
        for a, b in ((25, 100), (50, 100), (50, 200), (100, 200), (100, 400))
    }
    print("fitted orders of L1(rho):", orders, flush=True)
    above = [r for r in resolutions if 100 <= r <= 400]
    orders_u_p = {key: fitted_order(sod, above, key) for key in ("l1_velocity", "l1_pressure")}
    cases = hard_cases(hard)
    acoustic = acoustic_speeds()
    record = dict(
        machine=dict(
            cpu=platform.processor() or platform.machine(),
            devices=[str(d) for d in jax.devices()],
            jax=jax.__version__,
            dtype="float64",
        ),
        sod=sod,
        sod_l1_density_order=orders,
        sod_order_100_400=orders_u_p,
        hard_cases=cases,
        acoustic_speed_ratio=acoustic,
    )
    (HERE / "shock_tubes.json").write_text(json.dumps(record, indent=2))

    convergence_figure(record).savefig(HERE / "shock_tubes.png", dpi=100)
    scene, st = states[100]
    plot.profiles(st, scene.reference).savefig(HERE / "shock_tubes_sod.png", dpi=90)
    print("wrote", HERE / "shock_tubes.json", HERE / "shock_tubes.png")


if __name__ == "__main__":
    main()
