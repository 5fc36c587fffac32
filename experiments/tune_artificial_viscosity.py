"""Tune the artificial-viscosity parameters with optax (Adam) by differentiating whole Sod runs.

The loss is the L1 density error of Sod at t = 0.2 against the exact Riemann solution, taken by
``jax.grad`` through ``mpsas_jax.simulate`` (the pure rollout; the CG pressure solves are
differentiated through their adjoint). The parameters are the Monaghan coefficients ``alpha``,
``beta`` and the Morris–Monaghan switch constants ``alpha_min`` and ``decay``, optimised in log
space (they stay positive). Tuning runs at ``--tune-resolution`` particles along the tube (default
50, for speed); the result is then checked with host runs at the default resolution (100) on Sod
and on a held-out problem not used in tuning (Toro's test 1, the modified Sod with a sonic
rarefaction), before and after. Tuning runs with adaptive steps, whose gradient is the
derivative of the run (the step size is differentiated too); ``--fixed-steps`` tunes on fixed
steps, as many as the adaptive run takes, as the package's defaults were tuned.

Writes ``experiments/tune_artificial_viscosity.json`` and ``tune_artificial_viscosity.png``
(loss curve, parameter paths, held-out profiles)::

    python experiments/tune_artificial_viscosity.py [--iterations 12] [--tune-resolution 50]
        [--tag res50]   # writes tune_artificial_viscosity_res50.{json,png}
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.riemann import sample, standard_problems  # noqa: E402
from mpsas_jax.validation import shock_tube_errors  # noqa: E402

HERE = Path(__file__).resolve().parent
TUNED = ("av_alpha", "av_beta", "av_alpha_min", "av_decay")
# The starting point: Monaghan's (1992) alpha = 1, beta = 2 and Morris & Monaghan's (1997) switch
# constants, the package defaults until this experiment's result (run from here) replaced them.
START = {"av_alpha": 1.0, "av_beta": 2.0, "av_alpha_min": 0.1, "av_decay": 0.2}


def scene_for(name, resolution):
    return m.scenes.shock_tube_for(name, resolution)


def l1_loss(scene):
    """``mean |rho - rho_exact(x)|`` over the tube's fluid particles (differentiable)."""
    t_end = scene.t_end
    lo, hi = scene.reference.x_range
    x_ref = np.linspace(lo, hi, 4001)
    rho_ref = jnp.asarray(sample(scene.reference, x_ref, t_end)[0])

    def loss(params):
        st = m.simulate(scene, t_end, params=params).state
        x = st.position[:, 0]
        inside = (st.kind == m.FLUID) & (x >= lo) & (x <= hi)
        err = jnp.abs(st.density - jnp.interp(x, jnp.asarray(x_ref), rho_ref))
        return jnp.sum(jnp.where(inside, err, 0.0)) / jnp.sum(inside)

    return loss


def with_theta(params, theta):
    return params.replace(**{k: jnp.exp(theta[k]) for k in TUNED})


def host_errors(name, resolution, params):
    sc = scene_for(name, resolution)
    r = m.simulate(sc, sc.t_end, params=params)
    e = shock_tube_errors(r.state, sc)
    return {k: e[k] for k in ("l1_density", "l1_velocity", "l1_pressure")}, r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=12)
    ap.add_argument("--tune-resolution", type=int, default=50)
    ap.add_argument("--learning-rate", type=float, default=0.15)
    ap.add_argument("--tag", default="", help="suffix of the output file names")
    ap.add_argument(
        "--fixed-steps",
        action="store_true",
        help="tune on fixed steps (as many as the adaptive run takes), as the package's "
        "defaults were tuned; by default the runs are adaptive and the gradient is theirs",
    )
    args = ap.parse_args()
    stem = "tune_artificial_viscosity" + (f"_{args.tag}" if args.tag else "")

    sc = scene_for("sod", args.tune_resolution)
    adaptive_steps = m.simulate(sc, sc.t_end).stats["steps"]
    if args.fixed_steps:
        # the package's defaults were tuned this way, when gradients were taken at frozen step
        # sizes: the same scheme with fixed steps (as many as the adaptive run takes), checked
        # with the default adaptive runs
        dt = sc.t_end / adaptive_steps
        sc = sc.replace(config=sc.config.replace(fixed_dt=True, dt_max=dt, force_cfl=0.0))
    p0 = sc.params.replace(**START).astype(np.float64)
    loss = l1_loss(sc)
    value_and_grad = jax.value_and_grad(lambda th: loss(with_theta(p0, th)))
    theta = {k: jnp.log(jnp.asarray(getattr(p0, k))) for k in TUNED}
    opt = optax.adam(args.learning_rate)
    state = opt.init(theta)
    history = []
    best = (np.inf, theta)
    for it in range(args.iterations + 1):
        t0 = time.perf_counter()
        val, g = value_and_grad(theta)
        seconds = time.perf_counter() - t0
        vals = {k: float(jnp.exp(theta[k])) for k in TUNED}
        grads = {k: float(g[k]) for k in TUNED}
        history.append(
            dict(iteration=it, loss=float(val), params=vals, grad=grads, seconds=seconds)
        )
        print(f"it {it:2d} loss {float(val):.5f} {vals} ({seconds:.1f} s)", flush=True)
        if not np.isfinite(float(val)):
            raise SystemExit("the loss became non-finite; lower --learning-rate")
        if float(val) < best[0]:
            best = (float(val), theta)
        if it == args.iterations:
            break
        updates, state = opt.update(g, state)
        theta = optax.apply_updates(theta, updates)

    tuned = with_theta(p0, best[1]).astype(np.float64)
    tuned_vals = {k: float(np.asarray(getattr(tuned, k))) for k in TUNED}
    checks = {}
    runs = {}
    for name in ("sod", "toro1_modified_sod"):
        before, rb = host_errors(name, 100, p0)
        after, ra = host_errors(name, 100, tuned)
        checks[name] = dict(before=before, after=after)
        runs[name] = (rb, ra)
        print(name, "before", before, "after", after)

    out = dict(
        machine=dict(
            processor=platform.processor() or platform.machine(), cores=jax.device_count()
        ),
        device=str(jax.devices()[0]),
        tune_problem="sod",
        tune_resolution=args.tune_resolution,
        tune_steps=f"fixed, {adaptive_steps} steps" if args.fixed_steps else "adaptive",
        check_resolution=100,
        held_out="toro1_modified_sod",
        optimizer=f"optax.adam({args.learning_rate})",
        defaults={k: float(np.asarray(getattr(p0, k))) for k in TUNED},
        tuned=tuned_vals,
        best_tuning_loss=best[0],
        history=history,
        checks=checks,
    )
    (HERE / f"{stem}.json").write_text(json.dumps(out, indent=2))

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].plot([h["loss"] for h in history], "o-")
    ax[0].set_xlabel("Adam iteration")
    ax[0].set_ylabel(f"L1(rho), Sod, {args.tune_resolution} particles")
    ax[0].set_title("tuning loss")
    for k in TUNED:
        ax[1].plot([h["params"][k] for h in history], "o-", label=k)
    ax[1].set_yscale("log")
    ax[1].set_xlabel("Adam iteration")
    ax[1].legend()
    ax[1].set_title("parameters")
    name = "toro1_modified_sod"
    prob = standard_problems()[name][0]
    rb, ra = runs[name]
    xs = np.linspace(*prob.x_range, 1000)
    ax[2].plot(xs, sample(prob, xs, prob.t_end)[0], "k-", lw=1, label="exact")
    for r, lab in ((rb, "defaults"), (ra, "tuned")):
        fl = np.asarray(r.state.kind) == m.FLUID
        x = np.asarray(r.state.position)[fl, 0]
        ax[2].plot(x, np.asarray(r.state.density)[fl], ".", ms=2, label=lab)
    ax[2].set_xlim(*prob.x_range)
    ax[2].set_title(f"held out: {name}, 100 particles, t = {prob.t_end}")
    ax[2].set_xlabel("x")
    ax[2].set_ylabel("rho")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(HERE / f"{stem}.png", dpi=110)
    print("wrote", HERE / f"{stem}.json")


if __name__ == "__main__":
    main()
