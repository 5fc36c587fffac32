"""Plots: particle scatter, shock-tube profiles against the exact solution, dam-break front
against experiment, and an animation writer. Matplotlib only; every function returns its figure.
"""

from __future__ import annotations

import numpy as np

__all__ = ["scatter", "profiles", "front_plot", "animate", "FIELDS"]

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
):
    """Particles of a :class:`~mpsas_jax.Frame` (or State) coloured by ``field``.

    Positions are the scene's own coordinates (as every frame and state holds them).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    pos = np.asarray(frame.position)
    kind = np.asarray(frame.kind)
    vals = _field(frame, field)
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
    ax.set_title(title or f"t = {t:.4g}")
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
