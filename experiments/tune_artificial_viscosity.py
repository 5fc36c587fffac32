"""Tune every artificial-viscosity and conductivity constant with optax (Adam) by
differentiating whole Sod runs, and check the result on two held-out problems.

The loss is the L1 density error of Sod at t = 0.2 against the exact Riemann solution, taken by
``jax.grad`` through ``mpsas_jax.simulate`` (the pure rollout; the CG pressure solves are
differentiated through their adjoint). The parameters are every dissipation constant the gas
scheme has: Monaghan's ``alpha`` (``av_alpha``, the switch's ``alpha_max``) and ``beta``, the
switch's floor ``alpha_min`` and decay rate, Price's conductivity ``alpha_u``
(``av_conductivity``) and the particle shift's coefficient (``shift_coefficient``), optimised
in log space (they stay positive). The start is the published, untuned set: Monaghan (1992)
``alpha = 1, beta = 2``, Morris & Monaghan (1997) ``alpha_min = 0.1``, decay 0.2, Price
(2008) ``alpha_u = 1``, and the package's shift coefficient 0.5. ``--switch`` picks the switch the whole study
uses (Cullen & Dehnen 2010, the shock tube's default, or Morris & Monaghan 1997), ``--kernel`` the
gas's weight (``mps``: the MPS scheme, from a sharp start and without the count) and
``--conductivity`` adds Price's conductivity (the default tube has none, so its study tunes
the four viscosity constants and the shift's coefficient); ``--no-shifting`` takes the shift out
(``_noshift.json`` is that study, with ``--tag noshift``). ``--loss all`` tunes on the sum of the
relative L1 errors of rho, u and P instead (each over the exact solution's mean ``|q|``;
``_all_fields.json``, with ``--tag all_fields``); the checks then also record Sod's contact
(``validation.contact_pressure_error``), which L1(rho) barely sees.

Tuning runs at ``--tune-resolution`` particles along the tube with adaptive steps, whose
gradient is the derivative of the run (the step size is differentiated too); ``--fixed-steps``
tunes on fixed steps, as many as the adaptive run takes. The best iterate is then checked with
host runs at 100 and 200 particles on Sod and on two problems not used in tuning: Toro's test 1
(the modified Sod, a sonic rarefaction) and Toro's test 3 (the left half of the blast wave: a
strong shock and a contact with a density ratio of 10).

Writes ``experiments/tune_artificial_viscosity[_TAG].json`` and ``.png`` (loss curve, parameter
paths, the held-out blast's profile). About 15 minutes on a 2-core CPU (float64)::

    python experiments/tune_artificial_viscosity.py [--iterations 15] [--tune-resolution 100]
        [--switch morris-monaghan] [--kernel mps] [--conductivity] [--no-shifting]
        [--loss all] [--tag mm]
"""

from __future__ import annotations

import argparse
import json
import sys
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
from mpsas_jax.scenes.gas import GAS_KERNELS  # noqa: E402
from mpsas_jax.validation import contact_pressure_error, shock_tube_errors  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from blasts import machine  # noqa: E402  (the same record of the machine)

#: every dissipation constant a gas scheme may have, and the particle shift's coefficient; a
#: study tunes those its scene carries (the default tube has no conductivity:
#: ``--conductivity`` adds it; the MPS scheme has no shift)
TUNED = ("av_alpha", "av_beta", "av_alpha_min", "av_decay", "av_conductivity", "shift_coefficient")
# The published, untuned constants: Monaghan (1992), Morris & Monaghan (1997), Price (2008).
START = {
    "av_alpha": 1.0,
    "av_beta": 2.0,
    "av_alpha_min": 0.1,
    "av_decay": 0.2,
    "av_conductivity": 1.0,
    "shift_coefficient": 0.5,  # the package's (no published value: the shift is this code's)
}
#: the command line's switch names -> ``shock_tube(switch=...)``
SWITCHES = {"morris-monaghan": "morris_monaghan", "cullen-dehnen": "cullen_dehnen"}
HELD_OUT = ("toro1_modified_sod", "toro3_blast_left")
CHECK_RESOLUTIONS = (100, 200)


def tuned_names(params):
    return tuple(k for k in TUNED if k in params.names())


def scene_for(name, resolution, switch, kernel, conductivity=False, shifting=True):
    """The standard shock tube with the study's switch (and weight, if named)."""
    options = {} if kernel is None else dict(kernel=kernel)
    if kernel == "mps":  # the MPS scheme: its weight from a sharp start, no count, no shift
        options = dict(m.scenes.MPS_GAS)
    else:
        options.update(shifting=shifting)
    options.update(conductivity=conductivity, switch=SWITCHES[switch])
    return m.scenes.shock_tube_for(name, resolution, **options)


def l1_loss(scene, fields=("density",)):
    """``mean |rho - rho_exact(x)|`` over the tube's fluid particles (differentiable); with
    several ``fields`` (of density, velocity, pressure) the sum of their L1 errors, each over
    the exact solution's mean ``|q|`` (relative L1 errors, so that no field dominates)."""
    t_end = scene.t_end
    lo, hi = scene.reference.x_range
    x_ref = np.linspace(lo, hi, 4001)
    exact = dict(zip(("density", "velocity", "pressure"), sample(scene.reference, x_ref, t_end)))
    if len(fields) == 1:
        scale = {fields[0]: 1.0}
    else:
        scale = {f: float(np.mean(np.abs(exact[f]))) for f in fields}

    def loss(params):
        st = m.simulate(scene, t_end, params=params).state
        x = st.position[:, 0]
        inside = (st.kind == m.FLUID) & (x >= lo) & (x <= hi)
        got = dict(density=st.density, velocity=st.velocity[:, 0], pressure=st.pressure)
        total = 0.0
        for f in fields:
            err = jnp.abs(got[f] - jnp.interp(x, jnp.asarray(x_ref), jnp.asarray(exact[f])))
            total = total + jnp.sum(jnp.where(inside, err, 0.0)) / jnp.sum(inside) / scale[f]
        return total

    return loss


def with_theta(params, theta):
    return params.replace(**{k: jnp.exp(v) for k, v in theta.items()})


def tune(scene, p0, iterations, learning_rate, fields=("density",)):
    """Adam on the log-parameters; returns ``(best loss, best params, history)``."""
    value_and_grad = jax.value_and_grad(lambda th: l1_loss(scene, fields)(with_theta(p0, th)))
    theta = {k: jnp.log(jnp.asarray(getattr(p0, k))) for k in tuned_names(p0)}
    opt = optax.adam(learning_rate)
    state = opt.init(theta)
    history, best = [], (np.inf, theta)
    for it in range(iterations + 1):
        t0 = time.perf_counter()
        val, g = value_and_grad(theta)
        seconds = time.perf_counter() - t0
        vals = {k: float(jnp.exp(v)) for k, v in theta.items()}
        grads = {k: float(g[k]) for k in theta}
        history.append(
            dict(iteration=it, loss=float(val), params=vals, grad=grads, seconds=seconds)
        )
        print(f"it {it:2d} loss {float(val):.5f} {vals} ({seconds:.1f} s)", flush=True)
        if not np.isfinite(float(val)):
            raise SystemExit("the loss became non-finite; lower --learning-rate")
        if float(val) < best[0]:
            best = (float(val), theta)
        if it == iterations:
            break
        updates, state = opt.update(g, state)
        theta = optax.apply_updates(theta, updates)
    return best[0], with_theta(p0, best[1]).astype(np.float64), history


def check(switch, kernel, conductivity, p0, tuned, shifting=True):
    """Host runs before and after at each check resolution: L1 errors and the gain."""
    checks, runs = {}, {}
    for name in ("sod",) + HELD_OUT:
        for n in CHECK_RESOLUTIONS:
            row = {}
            for label, params in (("before", p0), ("after", tuned)):
                sc = scene_for(name, n, switch, kernel, conductivity, shifting)
                r = m.simulate(sc, sc.t_end, params=params, progress=False)
                e = shock_tube_errors(r.state, sc)
                row[label] = {k: e[k] for k in ("l1_density", "l1_velocity", "l1_pressure")}
                if name == "sod":  # the contact's blip, which L1(rho) barely sees
                    row[label]["contact"] = contact_pressure_error(r.state, sc)
                runs[(name, n, label)] = r
            for k in ("l1_density", "l1_velocity", "l1_pressure"):
                row[f"gain_{k}"] = 1.0 - row["after"][k] / row["before"][k]
            checks[f"{name}, {n}"] = row
            print(name, n, row, flush=True)
    return checks, runs


def plot(out, runs, stem):
    history = out["history"]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].plot([h["loss"] for h in history], "o-")
    ax[0].set_xlabel("Adam iteration")
    ax[0].set_ylabel(f"{out.get('tune_loss', 'L1(rho)')}, Sod, {out['tune_resolution']} particles")
    ax[0].set_title(f"tuning loss ({out['switch']}, {out['kernel']} weight)")
    for k in history[0]["params"]:
        ax[1].plot([h["params"][k] for h in history], "o-", label=k)
    ax[1].set_yscale("log")
    ax[1].set_xlabel("Adam iteration")
    ax[1].legend(fontsize=8)
    ax[1].set_title("parameters")
    name, n = HELD_OUT[-1], CHECK_RESOLUTIONS[0]
    prob = standard_problems()[name][0]
    xs = np.linspace(*prob.x_range, 1000)
    ax[2].plot(xs, sample(prob, xs, prob.t_end)[0], "k-", lw=1, label="exact")
    for label in ("before", "after"):
        st = runs[(name, n, label)].state
        fl = np.asarray(st.kind) == m.FLUID
        ax[2].plot(
            np.asarray(st.position)[fl, 0],
            np.asarray(st.density)[fl],
            ".",
            ms=2,
            label="published constants" if label == "before" else "tuned",
        )
    ax[2].set_xlim(*prob.x_range)
    ax[2].set_title(f"held out: {name}, {n} particles, t = {prob.t_end}")
    ax[2].set_xlabel("x")
    ax[2].set_ylabel("rho")
    ax[2].legend()
    fig.suptitle(f"{out['machine']} — float64", fontsize=9)
    fig.tight_layout()
    fig.savefig(HERE / f"{stem}.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--tune-resolution", type=int, default=100)
    ap.add_argument("--learning-rate", type=float, default=0.15)
    ap.add_argument("--switch", choices=sorted(SWITCHES), default="cullen-dehnen")
    ap.add_argument("--kernel", choices=sorted(GAS_KERNELS), default=None)
    ap.add_argument("--conductivity", action="store_true", help="add Price's conductivity")
    ap.add_argument("--no-shifting", action="store_true", help="the tube without particle shifting")
    ap.add_argument("--tag", default="", help="suffix of the output file names")
    ap.add_argument(
        "--loss",
        choices=("density", "all"),
        default="density",
        help="tune on L1(rho) (default) or on the sum of the relative L1 errors of rho, u and P",
    )
    ap.add_argument(
        "--fixed-steps",
        action="store_true",
        help="tune on fixed steps (as many as the adaptive run takes); by default the runs "
        "are adaptive and the gradient is theirs",
    )
    args = ap.parse_args()
    stem = "tune_artificial_viscosity" + (f"_{args.tag}" if args.tag else "")
    shifting = not args.no_shifting
    sc = scene_for(
        "sod", args.tune_resolution, args.switch, args.kernel, args.conductivity, shifting
    )
    adaptive_steps = m.simulate(sc, sc.t_end, progress=False).stats["steps"]
    if args.fixed_steps:
        dt = sc.t_end / adaptive_steps
        sc = sc.replace(config=sc.config.replace(fixed_dt=True, dt_max=dt, force_cfl=0.0))
    p0 = sc.params.replace(**{k: START[k] for k in tuned_names(sc.params)}).astype(np.float64)
    fields = ("density",) if args.loss == "density" else ("density", "velocity", "pressure")
    best_loss, tuned, history = tune(sc, p0, args.iterations, args.learning_rate, fields)
    checks, runs = check(args.switch, args.kernel, args.conductivity, p0, tuned, shifting)
    out = dict(
        machine=machine(),
        switch=args.switch,
        kernel=sc.options["kernel"],
        conductivity=args.conductivity,
        shifting=bool(sc.options.get("shifting", False)),
        tune_problem="sod",
        tune_loss="L1(rho)" if args.loss == "density" else "relative L1 of rho + u + P",
        tune_resolution=args.tune_resolution,
        tune_steps=f"fixed, {adaptive_steps} steps" if args.fixed_steps else "adaptive",
        held_out=list(HELD_OUT),
        check_resolutions=list(CHECK_RESOLUTIONS),
        optimizer=f"optax.adam({args.learning_rate})",
        start={k: START[k] for k in tuned_names(p0)},
        tuned={k: float(np.asarray(getattr(tuned, k))) for k in tuned_names(p0)},
        best_tuning_loss=best_loss,
        history=history,
        checks=checks,
    )
    (HERE / f"{stem}.json").write_text(json.dumps(out, indent=2))
    plot(out, runs, stem)
    print("wrote", HERE / f"{stem}.json")


if __name__ == "__main__":
    main()
