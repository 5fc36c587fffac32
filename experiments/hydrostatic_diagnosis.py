"""Why the resting tank went unstable, and what is left: lattices, side walls and noise.

The default-size ``hydrostatic()`` water (0.2 m deep, 20 rows) in plain MPS
(``scenes.PLAIN_LIQUID``, ``Walls(neumann=True)``), in these set-ups, each run in segments of 0.1 s to 1 s (or until it
fails), recording the largest fluid speed over ``sqrt(g H)`` and the bottom pressure over
``rho g H``:

* ``tank`` / ``tank_square``: the scene on its default hexagonal lattice / on the square one;
* ``periodic_hex`` / ``periodic_square``: the side walls removed, periodic across (bottom wall
  only);
* ``periodic_hex_noise``: ``periodic_hex`` started with random velocities of 1% of
  ``sqrt(g H)`` (what the hexagonal lattice does with particle-scale noise).

And a test of the cause: the periodic square layer relaxed with damping (velocities scaled
by 0.9 after every step, 3 x 1500 steps at the scene's ``dt``), recording the largest speed and
the mean horizontal offset between neighbouring rows (0 on the square lattice, ``l0/2`` for
staggered rows). A resting square lattice under the stabilised-gradient pressure force (a
pairwise repulsion) is not in a stable equilibrium: even damped it does not settle, and its rows
begin to slide against each other; inside side walls that cannot happen uniformly, and it
became the circulation that ended the square tank at 0.3-0.4 s.

Writes ``experiments/hydrostatic_diagnosis.json`` and ``hydrostatic_diagnosis.png``::

    python experiments/hydrostatic_diagnosis.py
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.validation import bottom_pressure  # noqa: E402

HERE = Path(__file__).resolve().parent


def _select(state, keep):
    n = keep.shape[0]
    return jax.tree_util.tree_map(
        lambda a: a[keep] if getattr(a, "ndim", 0) >= 1 and a.shape[0] == n else a, state
    )


def periodic(scene):
    """The scene's water and bottom wall, periodic across (no side walls)."""
    st = scene.state
    x = np.asarray(st.position)
    width = scene.reference.width
    keep = (x[:, 0] > 0) & (x[:, 0] < width)
    new = _select(st, keep)
    domain = m.Domain(
        box=(width, scene.domain.box[1]),
        periodic=(True, False),
        lower=(0.0, scene.domain.lower[1]),
    )
    return dataclasses.replace(scene, state=new, domain=domain)


def history(scene, t_end=1.0, segment=0.1):
    ref = scene.reference
    u_ref = np.sqrt(ref.g * ref.depth)
    rows, error = [], None
    for k in range(int(round(t_end / segment))):
        t = segment * (k + 1)
        try:
            res = m.simulate(scene, t)
        except m.SimulationError as e:
            error = str(e).split(";")[0]
            break
        scene = dataclasses.replace(scene, state=res.state)
        fluid = np.asarray(res.state.kind) == m.FLUID
        speed = np.sqrt(np.sum(np.asarray(res.state.velocity)[fluid] ** 2, -1)).max()
        pb = bottom_pressure(res.state, scene) / (ref.rho * ref.g * ref.depth)
        rows.append({"t": t, "max_speed_over_sqrt_gH": float(speed / u_ref), "bottom_p": pb})
        print(f"  t = {t:.1f}: max|u|/sqrt(gH) = {speed / u_ref:.4f}, P_bottom/rho g H = {pb:.3f}")
    return {"history": rows, "error": error}


def noisy(scene, amplitude, seed=0):
    """The scene with random fluid velocities of ``amplitude sqrt(g H)`` (per component)."""
    rng = np.random.default_rng(seed)
    fluid = np.asarray(scene.state.kind) == m.FLUID
    u = np.zeros((scene.num_particles, 2))
    u[fluid] = rng.normal(size=(fluid.sum(), 2)) * amplitude * np.sqrt(9.81 * scene.reference.depth)
    return dataclasses.replace(scene, state=scene.state.replace(velocity=jnp.asarray(u)))


def damped_relaxation(scene, rounds=3, steps=1500, damping=0.9):
    """Relax the scene with its own step, scaling velocities by ``damping`` after each step."""
    from mpsas_jax.rollout import neighbor_search
    from mpsas_jax.step import make_step, stable_dt

    state = jax.tree_util.tree_map(jnp.asarray, scene.state)
    search = neighbor_search(scene.config, scene.domain)
    step = make_step(scene.config, scene.domain)
    dt = stable_dt(scene.config, state, scene.params)
    fluid = np.asarray(state.kind) == m.FLUID
    l0 = scene.config.l0
    rows0 = np.round(np.asarray(state.position)[:, 1] / l0 - 0.5).astype(int)

    def body(s, idx):
        new, _ = step(s, idx, scene.params, dt)
        new = new.replace(velocity=damping * new.velocity, time=s.time)
        return new, jnp.max(jnp.abs(jnp.where(fluid[:, None], new.velocity, 0.0)))

    out = []
    for k in range(rounds):
        nbrs = search.allocate(state.position)
        run = jax.jit(lambda s, idx: jax.lax.scan(lambda c, _: body(c, idx), s, None, length=steps))
        state, vmax = run(state, nbrs.idx)
        x = np.asarray(state.position)[:, 0]
        offs = []
        for r in range(rows0[fluid].max()):
            a = np.sort(x[fluid & (rows0 == r)] % l0)
            b = np.sort(x[fluid & (rows0 == r + 1)] % l0)
            d = np.abs(np.median(a) - np.median(b))
            offs.append(min(d, l0 - d) / l0)
        out.append(
            {
                "steps": steps * (k + 1),
                "max_speed_end_over_sqrt_gH": float(vmax[-1])
                / np.sqrt(9.81 * scene.reference.depth),
                "mean_row_offset_over_l0": float(np.mean(offs)),
            }
        )
        print("  damped:", out[-1])
    return out


def main():
    hexa = m.scenes.hydrostatic(**m.scenes.PLAIN_LIQUID)
    square = m.scenes.hydrostatic(hexagonal=False, **m.scenes.PLAIN_LIQUID)
    setups = {
        "tank": hexa,
        "tank_square": square,
        "periodic_hex": periodic(hexa),
        "periodic_square": periodic(square),
        "periodic_hex_noise": noisy(periodic(hexa), 0.01),
    }
    out = {}
    for name, sc in setups.items():
        print(name, sc.num_particles, "particles")
        out[name] = history(sc)
        out[name]["particles"] = sc.num_particles
    print("periodic_square, damped relaxation")
    out["periodic_square_damped"] = damped_relaxation(periodic(square))
    (HERE / "hydrostatic_diagnosis.json").write_text(json.dumps(out, indent=2))
    fig, ax = plt.subplots(1, 3, figsize=(15, 3.8))
    for name, rec in out.items():
        if name.endswith("damped"):
            continue
        t = [r["t"] for r in rec["history"]]
        ax[0].semilogy(t, [r["max_speed_over_sqrt_gH"] for r in rec["history"]], "o-", label=name)
        ax[1].plot(t, [r["bottom_p"] for r in rec["history"]], "o-", label=name)
    ax[0].axhline(0.05, color="k", ls=":", lw=1)
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("max |u| / sqrt(gH)")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("bottom pressure / rho g H")
    ax[1].set_ylim(0.5, 1.5)
    d = out["periodic_square_damped"]
    ax[2].plot([r["steps"] for r in d], [r["mean_row_offset_over_l0"] for r in d], "o-")
    ax[2].set_xlabel("damped steps")
    ax[2].set_ylabel("mean offset of neighbouring rows / l0")
    ax[2].set_title("periodic square layer, damped: rows stagger")
    fig.suptitle("resting water: hexagonal and square lattices, with and without side walls")
    fig.tight_layout()
    fig.savefig(HERE / "hydrostatic_diagnosis.png", dpi=110)
    print("wrote", HERE / "hydrostatic_diagnosis.json")


if __name__ == "__main__":
    main()
