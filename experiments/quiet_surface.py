"""Why the quiet tank still grows: the extrapolated surface's balance and its slow instability.

The quiet tank (``hydrostatic(surface="extrapolated", corrected_projection=True)``, 20 rows)
stays below 0.01 ``sqrt(g H)`` for about a second, then its speeds grow by about e a second.
This script measures where that comes from:

* ``balance``: one step from the exact hydrostatic state (every particle but the dummies at
  ``rho g (H - y)``): the acceleration over ``g`` of each of the top rows in the middle of the
  tank. Then the periodic layer (the same water and floor, periodic across, no side walls) run
  for 3 s from rest: how far its top row sinks, its largest speed before the last frame, and in
  the last frame, whose two steps the run splits evenly (a shorter step); with the density
  error relaxed on the largest step (``Liquid.steady_relaxation``, the scenes' default) and on
  the current one.
* ``growth``: the periodic layer started with random fluid velocities (normal, per component,
  of ``amplitude sqrt(g H)``), 5 s, at amplitudes 1e-6, 1e-4 and 1e-3; at 1e-4 also with the
  density-error relaxation at 0 and 0.1 (default 0.01), with a viscosity of 1e-3 m^2/s
  (1000 times water's) and with half the time step; and the walled tank from rest. For each,
  the median and largest fluid speed every 0.25 s and the e-folding time of the median over
  [2, 5] s (a least-squares fit of its logarithm).

* ``spectrum``: the linear stability of the step itself. About a state settled for 3 s from
  rest, the Jacobian of one step (fluid positions and velocities, every pressure; forward-mode
  differentiation through the pressure solve, the neighbour list held) and its eigenvalues
  ``lambda``: a mode grows at ``ln|lambda|/dt`` per second and turns at ``|arg lambda|/dt``.
  The settled state is moved by up to 1e-6 spacings at random first (at rest the neighbours
  of a row tie in pressure, where the stabiliser's minimum has no derivative); a second random
  move checks that the rates do not depend on it.
  For the periodic layer at viscosities 1e-6 (water), 1e-4, 3e-4 and 1e-3 m^2/s and at half the
  step, and for the walled tank at 1e-6 and 3e-4: the four fastest rates, their frequencies, and
  where the fastest mode lives (its share of speed in the top row, and its horizontal
  wavenumber along the top row in columns of the layer).

Writes ``experiments/quiet_surface.json`` and ``quiet_surface.png``::

    python experiments/quiet_surface.py
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from differentiable_benchmark import cpu_name  # noqa: E402  (experiments/ is on sys.path)
from hydrostatic_diagnosis import noisy, periodic  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.rollout import neighbor_search  # noqa: E402
from mpsas_jax.step import make_step  # noqa: E402

HERE = Path(__file__).resolve().parent
T_GROWTH = 5.0
FIT = (2.0, 5.0)


def quiet_tank(**options):
    options = {"damping": 0.0, **options}  # the pair damping off unless asked (as measured)
    return m.scenes.hydrostatic(surface="extrapolated", corrected_projection=True, **options)


def _u_ref(scene):
    return float(np.sqrt(scene.reference.g * scene.reference.depth))


def hydrostatic_start(scene):
    """The scene with every wall and fluid particle at ``rho g (H - y)``."""
    st = scene.state
    y = np.asarray(st.position)[:, 1]
    ref = scene.reference
    p = np.where(np.asarray(st.kind) != m.DUMMY, ref.rho * ref.g * np.maximum(ref.depth - y, 0), 0)
    return dataclasses.replace(scene, state=st.replace(pressure=jnp.asarray(p)))


def first_step_balance(scene):
    """``a/g`` of the top five rows in the middle of the tank after one step from rest."""
    scene = hydrostatic_start(scene)
    r = m.simulate(scene, 1.5 * scene.config.dt_max, save_every=1e-9, chunk_steps=1, progress=False)
    frame = r.frames[1]
    fluid = np.asarray(scene.state.kind) == m.FLUID
    x = np.asarray(scene.state.position)[fluid]
    a = np.asarray(frame.velocity)[fluid] / float(frame.time) / scene.reference.g
    l0 = scene.config.l0
    depth = (x[:, 1].max() - x[:, 1]) / l0
    middle = np.abs(x[:, 0] - scene.reference.width / 2) < 2 * l0
    rows = []
    for d in np.unique(np.round(depth[middle], 2))[:5]:
        sel = middle & (np.abs(depth - d) < 0.1)
        rows.append(dict(depth_over_l0=float(d), a_y_over_g=float(a[sel, 1].mean())))
        print(f"  row {d:.2f} l0 deep: a_y/g = {rows[-1]['a_y_over_g']:+.4f}", flush=True)
    return dict(rows=rows, largest_a_over_g=float(np.abs(a).max()))


def with_steady_relaxation(scene, steady):
    effects = tuple(
        dataclasses.replace(e, steady_relaxation=steady) if isinstance(e, m.effects.Liquid) else e
        for e in scene.config.effects
    )
    return dataclasses.replace(scene, config=dataclasses.replace(scene.config, effects=effects))


def layer_at_rest(scene, t_end=3.0):
    """The periodic layer from rest: the top row's mean drop and the largest speeds, with the
    density error relaxed on the largest step (the scenes' default) and on the current one."""
    out = {}
    for steady in (True, False):
        layer = with_steady_relaxation(periodic(scene), steady)
        r = m.simulate(layer, t_end, save_every=0.25, progress=False)
        fluid = np.asarray(layer.state.kind) == m.FLUID
        x0 = np.asarray(layer.state.position)[fluid]
        top = x0[:, 1] > x0[:, 1].max() - 0.5 * layer.config.l0
        u = [np.sqrt((np.asarray(f.velocity)[fluid] ** 2).sum(-1)).max() for f in r.frames]
        drop = (np.asarray(r.frames[-1].position)[fluid][top, 1] - x0[top, 1]).mean()
        key = "steady_relaxation" if steady else "relaxation_on_the_current_step"
        out[key] = dict(
            top_row_drop_over_l0=float(-drop / layer.config.l0),
            max_speed_before_last_frame=float(u[-2] / _u_ref(scene)),
            max_speed_last_frame=float(u[-1] / _u_ref(scene)),
        )
        print(f"  periodic layer at rest, {key}:", out[key], flush=True)
    return out


def growth(label, scene, params=None):
    """Median and largest fluid speed every 0.25 s, and the median's e-folding time."""
    t0 = time.perf_counter()
    r = m.simulate(scene, T_GROWTH, params=params, save_every=0.25, progress=False)
    wall = time.perf_counter() - t0
    fluid = np.asarray(scene.state.kind) == m.FLUID
    t = np.array([f.time for f in r.frames])
    speeds = [
        np.sqrt((np.asarray(f.velocity)[fluid] ** 2).sum(-1)) / _u_ref(scene) for f in r.frames
    ]
    median = np.array([np.median(s) for s in speeds])
    largest = np.array([s.max() for s in speeds])
    fit = (t >= FIT[0] - 1e-9) & (t <= FIT[1] + 1e-9)
    slope = np.polyfit(t[fit], np.log(median[fit]), 1)[0]
    out = dict(
        label=label,
        steps=int(r.stats["steps"]),
        wall_s=wall,
        e_folding_time_s=float(1.0 / slope) if slope > 0 else None,
        decay_rate_per_s=float(-slope) if slope <= 0 else None,
        median_at_2s=float(median[np.argmin(np.abs(t - 2))]),
        median_at_5s=float(median[-1]),
        largest_at_5s=float(largest[-1]),
        series=dict(t=t.tolist(), median=median.tolist(), largest=largest.tolist()),
    )
    print({k: v for k, v in out.items() if k != "series"}, flush=True)
    return out


def cases(base):
    layer = periodic(base)
    slow = dataclasses.replace(
        layer, config=dataclasses.replace(layer.config, dt_max=0.5 * layer.config.dt_max)
    )
    viscous = periodic(quiet_tank(viscosity=1e-3))
    p = layer.params
    yield "layer, noise 1e-6", noisy(layer, 1e-6), None
    yield "layer, noise 1e-4", noisy(layer, 1e-4), None
    yield "layer, noise 1e-3", noisy(layer, 1e-3), None
    yield "layer 1e-4, relaxation 0", noisy(layer, 1e-4), p.replace(relaxation=0.0)
    yield "layer 1e-4, relaxation 0.1", noisy(layer, 1e-4), p.replace(relaxation=0.1)
    yield "layer 1e-4, viscosity 1e-3", noisy(viscous, 1e-4), None
    yield "layer 1e-4, half step", noisy(slow, 1e-4), None
    yield "tank (side walls), from rest", base, None


def settled(scene, seed=0, t_settle=3.0, jitter=1e-6):
    """The scene settled from rest for ``t_settle``, its fluid then moved by up to ``jitter``
    spacings at random: at rest, neighbours of one row share a pressure, and the stabiliser's
    minimum has no derivative at such a tie."""
    r = m.simulate(scene, t_settle, progress=False)
    st = jax.tree_util.tree_map(jnp.asarray, r.state)
    fluid = np.asarray(st.kind) == m.FLUID
    shift = np.zeros(st.position.shape)
    rng = np.random.default_rng(seed)
    shift[fluid] = rng.uniform(-1, 1, (fluid.sum(), 2)) * jitter * scene.config.l0
    return dataclasses.replace(scene, state=st.replace(position=st.position + shift))


def step_jacobian(scene):
    """``(J, fluid)``: the Jacobian of one step about ``scene.state`` in the variables
    ``(x_fluid, u_fluid, p / rho0)``."""
    s0 = scene.state
    fluid = np.flatnonzero(np.asarray(s0.kind) == m.FLUID)
    nf = len(fluid)
    idx = neighbor_search(scene.config, scene.domain).allocate(s0.position).idx
    step = make_step(scene.config, scene.domain)
    dt = jnp.asarray(scene.config.dt_max)
    rho0 = float(scene.params.rest_density)

    def pack(s):
        return jnp.concatenate(
            [s.position[fluid].ravel(), s.velocity[fluid].ravel(), s.pressure / rho0]
        )

    def unpack(z):
        x = s0.position.at[fluid].set(z[: 2 * nf].reshape(nf, 2))
        u = s0.velocity.at[fluid].set(z[2 * nf : 4 * nf].reshape(nf, 2))
        return s0.replace(position=x, velocity=u, pressure=rho0 * z[4 * nf :])

    one = jax.jit(lambda z: pack(step(unpack(z), idx, scene.params, dt)[0]))
    return np.asarray(jax.jacfwd(one)(pack(s0))), fluid


def spectrum(label, scene, count=4, seed=0):
    """The fastest growth rates of the step's linearisation and where its fastest mode is."""
    scene = settled(scene, seed)
    t0 = time.perf_counter()
    J, fluid = step_jacobian(scene)
    lam, vec = np.linalg.eig(J)
    order = np.argsort(-np.abs(lam))
    dt = float(scene.config.dt_max)
    nf = len(fluid)
    mode = vec[:, order[0]]
    speed = np.sqrt((np.abs(mode[2 * nf : 4 * nf].reshape(nf, 2)) ** 2).sum(-1))
    x = np.asarray(scene.state.position)[fluid]
    top = x[:, 1] > x[:, 1].max() - 0.5 * scene.config.l0
    row = mode[2 * nf : 4 * nf].reshape(nf, 2)[top][np.argsort(x[top, 0])]
    power = np.abs(np.fft.rfft(row.real, axis=0)).sum(-1)
    wavenumber = int(np.argmax(power))
    out = dict(
        label=label,
        unknowns=int(J.shape[0]),
        wall_s=time.perf_counter() - t0,
        rates_per_s=[float(np.log(np.abs(lam[i])) / dt) for i in order[:count]],
        frequencies_rad_s=[float(np.abs(np.angle(lam[i])) / dt) for i in order[:count]],
        top_row_share_of_fastest=float(speed[top].sum() / speed.sum()),
        top_row_share_of_particles=float(top.mean()),
        fastest_top_row_wavenumber=wavenumber,
        top_row_columns=int(top.sum()),
    )
    print(out, flush=True)
    return out


def spectra(base):
    layer = periodic(base)
    slow = dataclasses.replace(
        layer, config=dataclasses.replace(layer.config, dt_max=0.5 * layer.config.dt_max)
    )
    runs = [spectrum("layer, water", layer), spectrum("layer, water, other jitter", layer, seed=1)]
    for nu in (1e-4, 3e-4, 1e-3):
        runs.append(spectrum(f"layer, viscosity {nu:g}", periodic(quiet_tank(viscosity=nu))))
    runs.append(spectrum("layer, half step", slow))
    runs.append(spectrum("tank, water", base))
    runs.append(spectrum("tank, viscosity 0.0003", quiet_tank(viscosity=3e-4)))
    return runs


def _plot(out, path):
    fig, ax = plt.subplots(1, 3, figsize=(18, 4.6))
    for g in out["growth"]:
        ax[0].semilogy(g["series"]["t"], g["series"]["median"], lw=1, label=g["label"])
    ax[0].set(xlabel="t (s)", ylabel="median |u| / sqrt(gH)", title="quiet surface: growth")
    ax[0].legend(fontsize=7)
    rows = out["balance"]["first_step"]["rows"]
    ax[1].bar([f"{r['depth_over_l0']:.2f}" for r in rows], [r["a_y_over_g"] for r in rows])
    ax[1].axhline(0, color="k", lw=0.8)
    ax[1].set(
        xlabel="row depth below the top row / l0",
        ylabel="a_y / g after one step",
        title="one step from the hydrostatic state (middle of the tank)",
    )
    spec = out["spectrum"]
    ax[2].barh([r["label"] for r in spec], [r["rates_per_s"][0] for r in spec])
    ax[2].axvline(0, color="k", lw=0.8)
    ax[2].set(xlabel="fastest growth rate of the step's linearisation (1/s)", title="spectrum")
    fig.suptitle(f"extrapolated surface, corrected projection, 20 rows; {out['machine']['cpu']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    base = quiet_tank()
    print("balance", flush=True)
    balance = dict(first_step=first_step_balance(base), periodic_layer=layer_at_rest(base))
    print("growth", flush=True)
    runs = [growth(label, scene, params) for label, scene, params in cases(base)]
    print("spectrum", flush=True)
    out = dict(
        machine=dict(cpu=cpu_name(), cores=os.cpu_count()),
        balance=balance,
        growth=runs,
        spectrum=spectra(base),
    )
    (HERE / "quiet_surface.json").write_text(json.dumps(out, indent=1))
    _plot(out, HERE / "quiet_surface.png")
    print("wrote", HERE / "quiet_surface.json", HERE / "quiet_surface.png")


if __name__ == "__main__":
    main()
