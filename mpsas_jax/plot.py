"""Plots: particle scatter, shock-tube profiles against the exact solution, dam-break front
against experiment, and an animation writer. Matplotlib only; every function returns its figure.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "scatter",
    "scatter3d",
    "profiles",
    "radial_profiles",
    "front_plot",
    "animate",
    "FIELDS",
]

FIELDS = ("pressure", "speed", "density", "velocity_x", "velocity_y", "kind")


def _field(frame, name):
    if name == "speed":
        return np.sqrt((np.asarray(frame.velocity) ** 2).sum(-1))
    if name == "velocity_x":
        return np.asarray(frame.velocity)[:, 0]
    if name == "velocity_y":
        return np.asarray(frame.velocity)[:, 1]
    if name in ("pressure", "density", "kind"):
        return np.asarray(getattr(frame, name))
    raise ValueError(f"unknown field {name!r}; valid fields are {FIELDS}")


def mid_slice(position, slab=None):
    """``(M,)`` mask of a slice through the middle of ``z`` (3D; every particle in 2D): the
    particles within ``slab / 2`` of the particle plane nearest the mid-plane (so the slice is
    never empty). ``slab`` defaults to a twelfth of the particles' extent in ``z``."""
    pos = np.asarray(position)
    if pos.shape[1] < 3:
        return np.ones(len(pos), bool)
    z = pos[:, 2]
    lo, hi = float(z.min()), float(z.max())
    half = 0.5 * (slab if slab is not None else (hi - lo) / 12.0)
    offset = np.abs(z - 0.5 * (lo + hi))
    return offset <= offset.min() + half


def scatter(
    frame,
    field="pressure",
    *,
    ax=None,
    show_walls=True,
    vmin=None,
    vmax=None,
    size=None,
    title=None,
    slab=None,
):
    """Particles of a :class:`~mpsas_jax.Frame` (or State) coloured by ``field``, in the
    ``x``-``y`` plane; of a 3D frame the slice :func:`mid_slice` (``slab`` thick) through the
    middle of the span.

    Positions are the scene's own coordinates (as every frame and state holds them).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    keep = mid_slice(frame.position, slab)
    pos = np.asarray(frame.position)[keep]
    kind = np.asarray(frame.kind)[keep]
    vals = _field(frame, field)[keep]
    fluid = kind == 0
    s = size if size is not None else max(1.0, 4000.0 / max(len(pos), 1))
    if show_walls:
        ax.scatter(pos[~fluid, 0], pos[~fluid, 1], s=s, c="0.6", marker="s", lw=0)
    sc = ax.scatter(
        pos[fluid, 0], pos[fluid, 1], s=s, c=vals[fluid], cmap="viridis", lw=0, vmin=vmin, vmax=vmax
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.figure.colorbar(sc, ax=ax, label=field, shrink=0.8)
    t = float(np.asarray(frame.time))
    ax.set_title(title or f"t = {t:.4g}" + (" (mid-span slice)" if pos.shape[1] == 3 else ""))
    return ax.figure


def scatter3d(frame, field="pressure", *, ax=None, vmin=None, vmax=None, size=None, title=None):
    """The fluid particles of a 3D frame in perspective (``y`` up), coloured by ``field``."""
    import matplotlib.pyplot as plt

    pos = np.asarray(frame.position)
    if pos.shape[1] != 3:
        raise ValueError(f"scatter3d draws 3D frames, got positions of dimension {pos.shape[1]}")
    if ax is None:
        ax = plt.figure(figsize=(7, 5)).add_subplot(projection="3d")
    fluid = np.asarray(frame.kind) == 0
    p, vals = pos[fluid], _field(frame, field)[fluid]
    s = size if size is not None else max(0.5, 8000.0 / max(len(p), 1))
    sc = ax.scatter(p[:, 0], p[:, 2], p[:, 1], s=s, c=vals, cmap="viridis", vmin=vmin, vmax=vmax)
    from matplotlib.ticker import MaxNLocator

    ax.set_xlabel("x")
    ax.set_ylabel("z")
    ax.set_zlabel("y")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(3))
    span = np.maximum(np.ptp(p, axis=0), 1e-12)
    ax.set_box_aspect((span[0], span[2], span[1]))
    ax.figure.colorbar(sc, ax=ax, label=field, shrink=0.6)
    ax.set_title(title or f"t = {float(np.asarray(frame.time)):.4g}")
    return ax.figure


def profiles(state, problem, *, t=None, fields=("density", "velocity", "pressure", "energy")):
    """Shock-tube profiles against ``x`` with the exact Riemann solution overlaid."""
    import matplotlib.pyplot as plt

    from .riemann import sample

    t = float(np.asarray(state.time)) if t is None else t
    pos = np.asarray(state.position)
    fluid = np.asarray(state.kind) == 0
    x = pos[fluid, 0]
    vals = {
        "density": np.asarray(state.density)[fluid],
        "velocity": np.asarray(state.velocity)[fluid, 0],
        "pressure": np.asarray(state.pressure)[fluid],
        "energy": np.asarray(state.energy)[fluid],
    }
    xe = np.linspace(*problem.x_range, 1000)
    re, ue, pe = sample(problem, xe, t)
    exact = {
        "density": re,
        "velocity": ue,
        "pressure": pe,
        "energy": pe / ((problem.gamma - 1) * re),
    }
    fig, axes = plt.subplots(1, len(fields), figsize=(4 * len(fields), 3.4))
    for ax, name in zip(np.atleast_1d(axes), fields):
        ax.plot(x, vals[name], ".", ms=2, label="MPS-AS")
        ax.plot(xe, exact[name], "k-", lw=1, label="exact")
        ax.set_xlabel("x")
        ax.set_title(name)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(f"{problem.name}, t = {t:.4g}")
    fig.tight_layout()
    return fig


def radial_profiles(frame, scene, *, fields=("density", "radial_velocity", "pressure")):
    """A blast's particles against the radius (dots) with the exact solution (line): density,
    radial velocity and pressure (:mod:`mpsas_jax.blast`)."""
    import matplotlib.pyplot as plt

    prob = scene.reference
    t = float(np.asarray(frame.time))
    fluid = np.asarray(frame.kind) == 0
    x = np.asarray(frame.position)[fluid]
    r = np.sqrt(np.sum(x**2, -1))
    u = np.asarray(frame.velocity)[fluid]
    vals = {
        "density": np.asarray(frame.density)[fluid],
        "radial_velocity": np.sum(u * x, -1) / np.where(r > 0, r, 1.0),
        "pressure": np.asarray(frame.pressure)[fluid],
    }
    r_max = 1.6 * float(prob.shock_radius(t))
    re = np.linspace(1e-4 * r_max, r_max, 800)
    rho_e, speed_e, p_e = prob.sample(re, t)
    sign = -1.0 if type(prob).__name__ == "NohProblem" else 1.0  # Noh's inflow points inwards
    exact = {"density": rho_e, "radial_velocity": sign * speed_e, "pressure": p_e}
    fig, axes = plt.subplots(1, len(fields), figsize=(4 * len(fields), 3.4))
    near = r <= r_max
    for ax, name in zip(np.atleast_1d(axes), fields):
        ax.plot(r[near], vals[name][near], ".", ms=2.5, alpha=0.6, label="MPS-AS")
        ax.plot(re, exact[name], "k-", lw=1, label="exact")
        ax.set_xlabel("r")
        ax.set_title(name.replace("_", " "))
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(f"{scene.name}, t = {t:.4g}")
    fig.tight_layout()
    return fig


def front_plot(times, fronts, reference, *, label="MPS-AS", ax=None, experiment=None):
    """Dam-break front ``Z/a`` against ``T = t sqrt(2g/a)`` over Martin & Moyce (1952)."""
    import matplotlib.pyplot as plt

    from .validation import martin_moyce

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    a, g = reference.a, reference.g
    T = np.asarray(times) * np.sqrt(2 * g / a)
    ax.plot(T, np.asarray(fronts) / a, "-", label=label)
    exp = martin_moyce() if experiment is None else experiment
    for series, (Te, Ze) in exp.items():
        ax.plot(Te, Ze, "o", mfc="none", label=f"Martin & Moyce {series}")
    ax.axhline(reference.tank_width / a, color="0.5", ls=":", lw=1)
    ax.set_xlabel(r"$T = t\sqrt{2g/a}$")
    ax.set_ylabel("Z / a")
    ax.legend(fontsize=8)
    return ax.figure


def animate(frames, path, *, field="pressure", fps=10, vmin=None, vmax=None):
    """Write frames as a GIF (pillow) or MP4 (ffmpeg, when installed), chosen by ``path``."""
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if not frames:
        raise ValueError("animate needs at least one frame")
    vals = np.concatenate([_field(f, field)[f.kind == 0] for f in frames])
    vmin = np.nanmin(vals) if vmin is None else vmin
    vmax = np.nanmax(vals) if vmax is None else vmax
    fig, ax = plt.subplots(figsize=(7, 4))

    def draw(k):
        fig.clear()
        scatter(frames[k], field, ax=fig.add_subplot(111), vmin=vmin, vmax=vmax)

    anim = animation.FuncAnimation(fig, draw, frames=len(frames))
    path = str(path)
    if path.endswith(".mp4"):
        writer = animation.FFMpegWriter(fps=fps)
    else:
        writer = animation.PillowWriter(fps=fps)
    anim.save(path, writer=writer)
    plt.close(fig)
    return path
