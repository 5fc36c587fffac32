"""Pictures of the three scenes for the README (one figure, three rows).

    python experiments/scene_pictures.py     # about 1 minute on 2 cores

* dam break (default scene, resolution 20): particles coloured by pressure at
  T = t sqrt(2g/a) = 0, 2, 4 and 6;
* shock tube (Sod, 100 particles along the tube) at t = 0.2: density against x with the
  exact solution, and the particles of the strip coloured by density;
* hydrostatic tank (resolution 20) at t = 0.1 s: pressure against depth with rho g (H - y),
  and the particles coloured by pressure (the tank's slow instability, see docs/limitations.md,
  has not grown by then).

Writes ``scene_pictures.png`` and ``scene_pictures.json`` (the times and headline numbers).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mpsas_jax as mps  # noqa: E402
from mpsas_jax.riemann import sample  # noqa: E402

HERE = Path(__file__).resolve().parent


def main():
    fig = plt.figure(figsize=(14, 9.5))
    grid = fig.add_gridspec(3, 4, height_ratios=[1.0, 0.8, 1.0])
    info = {}

    dam = mps.scenes.dam_break()
    a, g = dam.reference.a, dam.reference.g
    t_of = lambda T: T / math.sqrt(2 * g / a)  # noqa: E731
    res = mps.simulate(dam, t_of(6.0), save_every=t_of(0.5))
    times = [f.time for f in res.frames]
    # colour scale: the initial hydrostatic pressure at the column's foot, rho g h
    vmax = float(dam.params.rest_density) * g * dam.reference.column_height
    for k, T in enumerate((0.0, 2.0, 4.0, 6.0)):
        frame = res.frames[int(np.argmin(np.abs(np.asarray(times) - t_of(T))))]
        ax = fig.add_subplot(grid[0, k])
        mps.plot.scatter(
            frame,
            "pressure",
            ax=ax,
            size=2,
            vmin=0,
            vmax=vmax,
            title=f"dam break, T = {T:g}",
        )
    info["dam_break"] = dict(steps=res.stats["steps"], particles=dam.num_particles)

    sod = mps.scenes.shock_tube()
    r = mps.simulate(sod, 0.2)
    st = r.state
    fluid = np.asarray(st.kind) == 0
    x = np.asarray(st.position)[fluid, 0]
    ax = fig.add_subplot(grid[1, :2])
    xe = np.linspace(0, 1, 800)
    ax.plot(xe, sample(sod.reference, xe, 0.2)[0], "k-", lw=1, label="exact")
    ax.plot(x, np.asarray(st.density)[fluid], ".", ms=2, label="MPS-AS")
    ax.set(xlabel="x", ylabel="density", title="Sod shock tube, t = 0.2")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(grid[1, 2:])
    mps.plot.scatter(st, "density", ax=ax, size=3, title="the strip (density)")
    err = mps.validation.shock_tube_errors(st, sod)
    info["shock_tube"] = dict(l1_density=err["l1_density"], steps=r.stats["steps"])

    tank = mps.scenes.hydrostatic()
    r = mps.simulate(tank, 0.1)
    st = r.state
    fluid = np.asarray(st.kind) == 0
    y = np.asarray(st.position)[fluid, 1]
    depth, rho = tank.reference.depth, tank.reference.rho
    ax = fig.add_subplot(grid[2, :2])
    ax.plot(np.asarray(st.pressure)[fluid], y, ".", ms=2, label="MPS-AS")
    yy = np.linspace(0, depth, 50)
    ax.plot(rho * g * (depth - yy), yy, "k-", lw=1, label="ρ g (H − y)")
    ax.set(xlabel="pressure (Pa)", ylabel="height y (m)", title="hydrostatic tank, t = 0.1 s")
    ax.legend(fontsize=8)
    ax = fig.add_subplot(grid[2, 2:])
    mps.plot.scatter(st, "pressure", ax=ax, size=3, title="tank (pressure)")
    info["hydrostatic"] = dict(
        bottom_pressure=mps.validation.bottom_pressure(st, tank),
        exact=rho * g * (depth - 0.5 * tank.config.l0),
    )
    fig.tight_layout()
    fig.savefig(HERE / "scene_pictures.png", dpi=100)
    (HERE / "scene_pictures.json").write_text(json.dumps(info, indent=2))
    print(json.dumps(info, indent=2))


if __name__ == "__main__":
    main()
