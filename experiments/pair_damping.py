"""What the pair damping does to the resting liquid's step: its linearisation about the quiet tank.

The quiet tank (``hydrostatic(surface="extrapolated", corrected_projection=True)``, 20 rows)
settles for 3 s and its fluid is moved by 1e-6 spacings at random
(:func:`quiet_surface.settled`). About that state, for each variant:

* ``velocity_rates``: the fastest growth rates ``log|lambda|/dt`` of the map from ``u^n`` to
  ``u^{n+1}`` at fixed positions and pressures (the projection, the damping, the viscosity);
* ``rates`` and ``frequencies``: those of the whole step in ``(x, u, p)``
  (:func:`quiet_surface.step_jacobian`).

Variants: the pair damping (``effects.PairDamping``) at per-step shares ``beta = dt nu_d
(d + 2)/l0^2`` of 0 to 0.2 (``damping = beta/4`` in the scenes' units), the MPS Laplacian
viscosity at the value of ``beta = 0.2`` (3.8e-3 m^2/s), and a pure bulk damping
``zeta sum_j (D_i + D_j) g_ij`` (dissipative, the adjoint of the divergence) at ``zeta dt/l0^2
= 0.1`` and 0.3. The conservative projection (``conservative_projection=True``: the
projection's gradient the negative adjoint of the divergence) at ``beta`` 0, 0.05, 0.1 and
0.2. Writes ``experiments/pair_damping.json`` and ``.png``; ``--conservative-only`` reruns the
conservative variants and merges them into the JSON::

    python experiments/pair_damping.py [--conservative-only]
"""

from __future__ import annotations

import argparse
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
import quiet_surface as qs  # noqa: E402  (experiments/ is on sys.path)
from differentiable_benchmark import cpu_name  # noqa: E402

import mpsas_jax as m  # noqa: E402
from mpsas_jax.effects.base import Effect  # noqa: E402
from mpsas_jax.rollout import neighbor_search  # noqa: E402
from mpsas_jax.step import make_step  # noqa: E402

HERE = Path(__file__).resolve().parent
BETAS = (0.0, 0.003, 0.01, 0.03, 0.1, 0.2)
CONSERVATIVE_BETAS = (0.0, 0.05, 0.1, 0.2)


@dataclasses.dataclass(frozen=True)
class BulkDamping(Effect):
    """``u_i += dt zeta sum_j (D_i + D_j) g_ij`` after the projection, ``D`` the material's
    divergence over moving neighbours: minus the gradient of ``zeta |D u|^2/2``, so it only
    removes kinetic energy, and only from motions the divergence sees."""

    share: float = 0.1

    def after_correction(self, ctx, u):
        c = ctx.config
        geometry = c.material.geometry(ctx, include=ctx.moving.astype(u.dtype))
        a = geometry.symmetric_gradient(geometry.divergence(u))
        return jnp.where(ctx.moving[:, None], u + self.share * c.l0**2 * a, u)


def damped(beta):
    """The quiet tank with the pair damping at the per-step share ``beta``."""
    return qs.quiet_tank(damping=beta / 4.0)


def conservative(beta):
    """The tank with the extrapolated surface, the conservative projection and the pair
    damping at the per-step share ``beta``."""
    return m.scenes.hydrostatic(
        surface="extrapolated", conservative_projection=True, damping=beta / 4.0
    )


def with_bulk(share):
    scene = qs.quiet_tank()
    effects = scene.config.effects + (BulkDamping(share=share),)
    return scene.replace(config=scene.config.replace(effects=effects))


def velocity_rates(scene, count=5):
    """Fastest rates of ``u^n -> u^{n+1}`` at the state's positions and pressures."""
    s0 = scene.state
    fluid = np.flatnonzero(np.asarray(s0.kind) == m.FLUID)
    idx = neighbor_search(scene.config, scene.domain).allocate(s0.position).idx
    step = make_step(scene.config, scene.domain)
    dt = jnp.asarray(scene.config.dt_max)

    def one(u):
        st = s0.replace(velocity=s0.velocity.at[fluid].set(u.reshape(len(fluid), -1)))
        return step(st, idx, scene.params, dt)[0].velocity[fluid].ravel()

    lam = np.linalg.eigvals(np.asarray(jax.jacfwd(jax.jit(one))(s0.velocity[fluid].ravel())))
    lam = lam[np.argsort(-np.abs(lam))][:count]
    return [float(np.log(np.abs(v)) / float(dt)) for v in lam]


def variant(label, scene, **extra):
    t0 = time.perf_counter()
    settled = qs.settled(scene, 0)
    J, _ = qs.step_jacobian(settled)
    lam = np.linalg.eigvals(J)
    lam = lam[np.argsort(-np.abs(lam))][:6]
    dt = float(scene.config.dt_max)
    out = dict(
        label=label,
        **extra,
        velocity_rates=velocity_rates(settled),
        rates=[float(np.log(np.abs(v)) / dt) for v in lam],
        frequencies=[float(np.abs(np.angle(v)) / dt) for v in lam],
        wall_s=time.perf_counter() - t0,
    )
    print(out, flush=True)
    return out


def _plot(out, path):
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for projection, style in (("corrected", "-"), ("conservative", "--")):
        rows = [r for r in out["variants"] if "beta" in r and r.get("projection") == projection]
        b = [max(r["beta"], 1e-3) for r in rows]
        ax.semilogx(b, [r["velocity_rates"][0] for r in rows], "o" + style,
                    label=f"{projection}: velocity map alone")  # fmt: skip
        ax.semilogx(b, [r["rates"][0] for r in rows], "s" + style,
                    label=f"{projection}: whole step")  # fmt: skip
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(
        xlabel="pair damping's share per step beta (0 drawn at 1e-3)",
        ylabel="fastest growth rate (1/s)",
        title=f"quiet tank's step, linearised; {out['machine']['cpu']}",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conservative-only", action="store_true")
    args = ap.parse_args()
    cons = [
        variant(
            f"conservative projection, beta {b:g}",
            conservative(b),
            beta=b,
            projection="conservative",
        )  # fmt: skip
        for b in CONSERVATIVE_BETAS
    ]
    if args.conservative_only:
        out = json.loads((HERE / "pair_damping.json").read_text())
        out["variants"] = [r for r in out["variants"] if r.get("projection") != "conservative"]
        out["variants"] += cons
        (HERE / "pair_damping.json").write_text(json.dumps(out, indent=1))
        _plot(out, HERE / "pair_damping.png")
        return
    runs = [
        variant(f"pair damping, beta {b:g}", damped(b), beta=b, projection="corrected")
        for b in BETAS
    ]
    nu = 0.2 / 4.0 * qs.quiet_tank().config.l0 ** 2 / qs.quiet_tank().config.dt_max
    runs.append(variant(f"Laplacian viscosity {nu:.2g} m^2/s", qs.quiet_tank(viscosity=nu)))
    runs += [variant(f"bulk damping, share {z:g}", with_bulk(z), bulk=z) for z in (0.1, 0.3)]
    out = dict(machine=dict(cpu=cpu_name(), cores=os.cpu_count()), variants=runs + cons)
    (HERE / "pair_damping.json").write_text(json.dumps(out, indent=1))
    _plot(out, HERE / "pair_damping.png")
    print("wrote", HERE / "pair_damping.json")


if __name__ == "__main__":
    main()
