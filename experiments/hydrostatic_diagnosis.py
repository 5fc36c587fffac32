"""Where the hydrostatic tank goes unstable: the tank against the same water without side walls.

Three set-ups, all the default ``hydrostatic()`` water (0.2 m x 0.2 m, 20 particles over the
depth, the same effects and parameters):

* ``tank``: the scene itself (bottom and side walls, open top);
* ``periodic``: the side walls removed and the box periodic across (a bottom wall only);
* ``periodic_lid``: as ``periodic`` with the bottom wall mirrored above the water as a lid;
* ``closed_tank``: the tank with its side walls cut at the water line and the bottom block
  (walls, dummies and corners) mirrored above the water as a lid, so the water fills a closed
  box and has no free surface (``FreeSurface`` left out: no particle is on a surface). It tells
  whether the side walls alone, without the contact line where the surface meets them, seed
  the instability.

Each runs in segments of 0.1 s to 1 s (or until it fails); after each segment it records the
largest fluid speed over ``sqrt(g H)`` and the bottom pressure over ``rho g H``. Writes
``experiments/hydrostatic_diagnosis.json`` and ``hydrostatic_diagnosis.png``::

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


def periodic(scene, lid=False):
    """The scene's water and bottom wall, periodic across (no side walls); optionally a lid."""
    st = scene.state
    x = np.asarray(st.position) - np.asarray(scene.origin)
    width, depth = scene.reference.width, scene.reference.depth
    keep = (x[:, 0] > 0) & (x[:, 0] < width)
    new = _select(st, keep)
    pos = np.asarray(new.position) - np.asarray(scene.origin)
    if lid:
        bottom = pos[:, 1] < 0
        top = _select(new, bottom)
        top_pos = pos[bottom].copy()
        top_pos[:, 1] = depth - top_pos[:, 1]
        new = jax.tree_util.tree_map(
            lambda a, b: jnp.concatenate([a, b]) if getattr(a, "ndim", 0) >= 1 else a, new, top
        )
        pos = np.concatenate([pos, top_pos])
    pos[:, 1] += scene.origin[1]
    new = new.replace(position=jnp.asarray(pos))
    domain = m.Domain(box=(width, scene.domain.box[1]), periodic=(True, False))
    return dataclasses.replace(scene, state=new, domain=domain, origin=(0.0, scene.origin[1]))


def closed(scene):
    """The tank closed by a lid: side walls cut at the water line, the bottom block mirrored."""
    st = scene.state
    x = np.asarray(st.position) - np.asarray(scene.origin)
    depth = scene.reference.depth
    below = _select(st, x[:, 1] < depth)
    lid = _select(st, x[:, 1] < 0)
    lid_pos = x[x[:, 1] < 0].copy()
    lid_pos[:, 1] = depth - lid_pos[:, 1]
    lid = lid.replace(position=jnp.asarray(lid_pos + np.asarray(scene.origin)))
    new = jax.tree_util.tree_map(
        lambda a, b: jnp.concatenate([a, b]) if getattr(a, "ndim", 0) >= 1 else a, below, lid
    )
    effects = tuple(e for e in scene.config.effects if not isinstance(e, m.effects.FreeSurface))
    config = dataclasses.replace(scene.config, effects=effects)
    return dataclasses.replace(scene, state=new, config=config)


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


def main():
    base = m.scenes.hydrostatic()
    setups = {
        "tank": base,
        "periodic": periodic(base),
        "periodic_lid": periodic(base, lid=True),
        "closed_tank": closed(base),
    }
    out = {}
    for name, sc in setups.items():
        print(name, sc.num_particles, "particles")
        out[name] = history(sc)
        out[name]["particles"] = sc.num_particles
    (HERE / "hydrostatic_diagnosis.json").write_text(json.dumps(out, indent=2))
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    for name, rec in out.items():
        t = [r["t"] for r in rec["history"]]
        ax[0].semilogy(t, [r["max_speed_over_sqrt_gH"] for r in rec["history"]], "o-", label=name)
        ax[1].plot(t, [r["bottom_p"] for r in rec["history"]], "o-", label=name)
    ax[0].axhline(0.05, color="k", ls=":", lw=1)
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("max |u| / sqrt(gH)")
    ax[0].legend()
    ax[1].set_xlabel("t (s)")
    ax[1].set_ylabel("bottom pressure / rho g H")
    fig.suptitle("hydrostatic water: with side walls (tank, closed tank) and periodic across")
    fig.tight_layout()
    fig.savefig(HERE / "hydrostatic_diagnosis.png", dpi=110)
    print("wrote", HERE / "hydrostatic_diagnosis.json")


if __name__ == "__main__":
    main()
