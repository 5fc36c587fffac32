"""LeBlanc's shock tube over resolution: how far the numerical shock runs ahead, and why.

LeBlanc's problem (density ratio 10^3, pressure ratio 10^9, gamma = 5/3, the tube [0, 9] to
t = 6) with the default tube and with the MPS scheme (``shock_tube(**MPS_GAS)``) at 50, 100
and 200 particles along the tube (``--with-400`` adds both at 400, about 11 minutes more;
``--add MPS:400`` runs one case and merges it into the JSON). Each run records:

* the pre-heating: how far beyond the exact shock the gas has ``e > 1.01 e_R``
  (``validation.preheating_extent``), over the shock's travel, at t = 6;
* the numerical shock (the rightmost gas moving faster than ``u*/2``) ahead of the exact one,
  over its travel, at t = 1.5, 3, 4.5 and 6;
* the shocked light gas (the gas that started right of the diaphragm and moves faster than
  ``u*/2``): its median velocity and pressure at each of those times, against ``u*`` and ``p*``;
* the heavy gas (the gas that started left of the diaphragm): its largest entropy
  ``P/rho^gamma`` over its initial value, its smallest density (the exact star state's is
  0.0541) and its largest velocity over ``u*``, at each of those times;
* L1 errors of rho, u and P at t = 6, steps and wall time (compile included).

It also records how much heavy gas the exact solution puts between the rarefaction's tail
and the contact, in initial spacings of the heavy gas: that gas alone pushes the light gas,
and up to 200 particles it is at most about one particle per row. Writes
``experiments/leblanc.json`` and ``leblanc.png`` (about 6 minutes on a 2-core CPU, float64)::

    python experiments/leblanc.py [--plot-only] [--with-400] [--add SCHEME:N]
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
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax import riemann  # noqa: E402
from mpsas_jax.scenes import MPS_GAS  # noqa: E402
from mpsas_jax.validation import preheating_extent, shock_tube_errors  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402

PROBLEM = riemann.standard_problems()["leblanc"][0]
SCHEMES = {"default": {}, "MPS": dict(MPS_GAS)}
RESOLUTIONS = (50, 100, 200)
EVERY = 1.5  # frames at t = 1.5, 3, 4.5, 6


def star_gas_in_spacings(n: int) -> float:
    """Heavy gas between the exact rarefaction's tail and the contact at ``t_end``, in initial
    heavy-gas spacings ``dx`` along the tube: ``rho*_L (x_c - x_tail) / (rho_L dx)``."""
    w = riemann.wave_positions(PROBLEM, PROBLEM.t_end)
    mid = 0.5 * (w["left_tail"] + w["contact"])
    rho_star = float(riemann.sample(PROBLEM, np.array([mid]), PROBLEM.t_end)[0][0])
    dx = (PROBLEM.x_range[1] - PROBLEM.x_range[0]) / n
    return rho_star * (w["contact"] - w["left_tail"]) / (PROBLEM.left[0] * dx)


def _frame_row(frame, light, heavy):
    """The numerical shock's lead, the shocked light gas's state and the heavy gas's extremes
    in one frame."""
    p_star, u_star = PROBLEM.star()
    w = riemann.wave_positions(PROBLEM, frame.time)
    x, u = frame.position[:, 0], frame.velocity[:, 0]
    fluid = frame.kind == m.FLUID
    fast = fluid & (u > 0.5 * u_star)
    travel = w["right_shock"] - PROBLEM.x0
    shocked = fast & light
    entropy = frame.pressure / frame.density**PROBLEM.gamma
    s_left = PROBLEM.left[2] / PROBLEM.left[0] ** PROBLEM.gamma
    return dict(
        t=frame.time,
        shock_lead_over_travel=float((x[fast].max() - w["right_shock"]) / travel),
        light_velocity_over_u_star=float(np.median(u[shocked]) / u_star),
        light_pressure_over_p_star=float(np.median(frame.pressure[shocked]) / p_star),
        heavy_entropy_max=float(entropy[fluid & heavy].max() / s_left),
        heavy_density_min=float(frame.density[fluid & heavy].min()),
        heavy_velocity_max=float(u[fluid & heavy].max() / u_star),
    )


def run(n: int, scheme: str) -> dict:
    scene = m.scenes.shock_tube_for(PROBLEM, n, **SCHEMES[scheme])
    t0 = time.perf_counter()
    res = m.simulate(scene, scene.t_end, save_every=EVERY, progress=False)
    wall = time.perf_counter() - t0
    light = np.asarray(scene.state.position)[:, 0] >= PROBLEM.x0  # started right of x0
    travel = riemann.wave_positions(PROBLEM, PROBLEM.t_end)["right_shock"] - PROBLEM.x0
    err = shock_tube_errors(res.state, scene)
    row = dict(
        scheme=scheme,
        resolution=n,
        steps=int(res.stats["steps"]),
        wall_s_with_compile=wall,
        preheating_over_travel=preheating_extent(res.state, scene) / travel,
        star_gas_in_spacings=star_gas_in_spacings(n),
        frames=[_frame_row(f, light, ~light) for f in res.frames[1:]],
        **{k: err[k] for k in ("l1_density", "l1_velocity", "l1_pressure")},
    )
    row["profile"] = _binned(res.frames[-1], (PROBLEM.x_range[1] - PROBLEM.x_range[0]) / n)
    print({k: v for k, v in row.items() if k not in ("profile", "frames")}, flush=True)
    return row


def _binned(frame, dx):
    """Mean density and velocity of the gas in bins one spacing wide along the tube."""
    fluid = frame.kind == m.FLUID
    x = frame.position[fluid, 0]
    edges = np.arange(PROBLEM.x_range[0], PROBLEM.x_range[1] + dx, dx)
    k = np.digitize(x, edges)
    used = np.unique(k)
    mean = lambda q: [float(np.mean(q[k == b])) for b in used]  # noqa: E731
    return dict(
        x=mean(x), density=mean(frame.density[fluid]), velocity=mean(frame.velocity[fluid, 0])
    )


def plot(out):
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4))
    xs = np.linspace(*PROBLEM.x_range, 2001)
    rho_e, u_e, _ = riemann.sample(PROBLEM, xs, PROBLEM.t_end)
    axes[0].semilogy(xs, rho_e, "k-", lw=0.9, label="exact")
    axes[1].plot(xs, u_e, "k-", lw=0.9, label="exact")
    for row in out["runs"]:
        if row["scheme"] != "default":
            continue
        prof, lab = row["profile"], f"{row['resolution']} particles"
        axes[0].semilogy(prof["x"], prof["density"], ".-", ms=3, lw=0.7, label=lab)
        axes[1].plot(prof["x"], prof["velocity"], ".-", ms=3, lw=0.7, label=lab)
    axes[0].set(xlabel="x", ylabel="density", title="LeBlanc at t = 6, default tube", xlim=(1, 9))
    axes[1].set(xlabel="x", ylabel="velocity", title="LeBlanc at t = 6, default tube", xlim=(1, 9))
    for scheme, style in (("default", "o-"), ("MPS", "s--")):
        rows = [r for r in out["runs"] if r["scheme"] == scheme]
        n = [r["resolution"] for r in rows]
        axes[2].plot(n, [r["preheating_over_travel"] for r in rows], style,
                     label=f"{scheme}: e > 1.01 e_R beyond the exact shock")  # fmt: skip
        axes[2].plot(n, [r["frames"][-1]["shock_lead_over_travel"] for r in rows], style,
                     mfc="none", label=f"{scheme}: numerical shock ahead")  # fmt: skip
    axes[2].set(xscale="log", xlabel="particles along the tube",
                ylabel="over the exact shock's travel", title="lead at t = 6")  # fmt: skip
    for ax in axes:
        ax.legend(fontsize=7)
    fig.suptitle(f"LeBlanc's shock tube; {out['machine']}, float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / "leblanc.png", dpi=110)


def main():
    path = HERE / "leblanc.json"
    args = sys.argv[1:]
    if "--plot-only" in args:  # redraw the figure from the JSON
        return plot(json.loads(path.read_text()))
    cases = [(n, s) for s in SCHEMES for n in RESOLUTIONS]
    if "--with-400" in args:
        cases += [(400, s) for s in SCHEMES]
    out = dict(machine=machine(), runs=[])
    if "--add" in args:  # one more run, merged into the JSON: --add MPS:400
        scheme, n = args[args.index("--add") + 1].split(":")
        out, cases = json.loads(path.read_text()), [(int(n), scheme)]
    for n, scheme in cases:
        out["runs"] = [r for r in out["runs"] if (r["resolution"], r["scheme"]) != (n, scheme)]
        out["runs"].append(run(n, scheme))
        out["runs"].sort(key=lambda r: (list(SCHEMES).index(r["scheme"]), r["resolution"]))
        path.write_text(json.dumps(out, indent=1))
    plot(out)


if __name__ == "__main__":
    sys.exit(main())
