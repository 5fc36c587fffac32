"""Command line: ``mpsas list`` and ``mpsas run SCENE [--set NAME=VALUE ...] [--t-end T] [--out DIR]``.

``run`` writes ``DIR/final.npz`` (every field of the final state, positions in the scene's own
coordinates; read it with :func:`mpsas_jax.io.load_state`),
``DIR/summary.json`` (scene, params, steps, wall time, errors against the reference where the
scene has one) and PNG pictures. A bad scene, parameter or option exits with status 2 and a
one-line message listing the valid names.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main"]


class UsageError(Exception):
    pass


def _parse_sets(items, scene):
    builder, params = {}, {}
    opts = set(scene.options)
    for item in items or []:
        if "=" not in item:
            raise UsageError(f"--set expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        try:
            val = json.loads(value)
        except json.JSONDecodeError:
            # Python spellings of the booleans too (JSON has only true/false)
            val = {"true": True, "false": False}.get(value.strip().lower(), value)
        # a scene option first: the builder may do more with it than set the parameter (a
        # blast's exact solution depends on gamma, a preloaded tank on the sound speed)
        if name in opts:
            builder[name] = val
        elif name in scene.params:
            params[name] = val
        else:
            raise UsageError(
                f"unknown parameter {name!r} for scene {scene.name!r}; valid names are "
                f"{sorted(opts)} (scene options) and {scene.params.names()} (params)"
            )
    return builder, params


def _summary(scene, result, out: Path) -> dict:

    from . import validation as val

    st = result.state
    summary = {
        "scene": scene.name,
        "options": scene.options,
        "effects": scene.config.effect_names,
        "params": result.params.to_dict(),
        "t_end": float(st.time),
        "num_particles": scene.num_particles,
        "num_fluid": scene.num_fluid,
        "stats": result.stats,
    }
    ref = scene.reference
    from .blast import NohProblem, SedovProblem
    from .riemann import RiemannProblem
    from .scenes.liquid import DamBreakReference
    from .scenes.tank import HydrostaticReference

    if isinstance(ref, RiemannProblem):
        summary["errors"] = val.shock_tube_errors(st, scene)
    elif isinstance(ref, DamBreakReference):
        fe = val.dam_break_front_errors(result.frames, scene)
        summary["errors"] = {
            "front_deviation": fe["front_deviation"],
            "front_signed_deviation": fe["front_signed_deviation"],
            # the leading edge of the connected water (>= 4 fluid neighbours), for comparison
            "front_deviation_connected": fe["front_deviation_connected"],
            "points": fe["points"],
        }
        summary["front"] = {"t": fe["times"].tolist(), "Z": fe["fronts"].tolist()}
    elif isinstance(ref, (SedovProblem, NohProblem)):
        summary["errors"] = _blast_errors(scene, result)
    elif isinstance(ref, HydrostaticReference):
        pb, exact = val.bottom_pressure(st, scene), val.hydrostatic_bottom_pressure(st, scene)
        summary["errors"] = {
            "bottom_pressure": pb,
            "bottom_pressure_exact": exact,
            "relative_error": (pb - exact) / exact,
        }
    return summary


def _blast_errors(scene, result) -> dict:
    """Shock radius (whole and per 45-degree sector) against the exact one, energy drift."""
    import numpy as np

    from . import blast

    last = result.frames[-1]
    exact = float(scene.reference.shock_radius(last.time))
    sectors = blast.shock_radius(last, scene, sectors=8)
    e0 = blast.total_energy(scene.state, scene)  # the scene's start, also after a resume
    radius = blast.shock_radius(last, scene)
    return {
        "shock_radius": radius,
        "shock_radius_exact": exact,
        "shock_radius_relative_error": radius / exact - 1.0,
        "sector_radius_relative_std": float(np.std(sectors) / np.mean(sectors)),
        "energy_drift": blast.total_energy(last, scene) / e0 - 1.0,
        "min_density": float(np.min(last.density)),
        "min_pressure": float(np.min(last.pressure)),
    }


def _pictures(scene, result, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from . import plot
    from . import validation as val
    from .blast import NohProblem, SedovProblem
    from .riemann import RiemannProblem
    from .scenes.liquid import DamBreakReference

    files = []
    ref = scene.reference
    if isinstance(ref, RiemannProblem):
        fig = plot.profiles(result.state, ref)
        fig.savefig(out / "profiles.png", dpi=110)
        files.append("profiles.png")
    elif isinstance(ref, (SedovProblem, NohProblem)):
        fig = plot.radial_profiles(result.frames[-1], scene)
        fig.savefig(out / "profiles.png", dpi=110)
        fig = plot.scatter(result.frames[-1], "density")
        fig.savefig(out / "snapshots.png", dpi=100)
        files += ["profiles.png", "snapshots.png"]
    else:
        frames = result.frames
        picks = sorted(set(np.linspace(0, len(frames) - 1, min(4, len(frames))).astype(int)))
        fig, axes = plt.subplots(1, len(picks), figsize=(4.2 * len(picks), 3.6), squeeze=False)
        # a robust colour scale: impact spikes would otherwise wash out the picture
        vmax = (
            max(float(np.percentile(frames[k].pressure[frames[k].kind == 0], 99)) for k in picks)
            or 1.0
        )
        for ax, k in zip(axes[0], picks):
            plot.scatter(frames[k], "pressure", ax=ax, vmin=0, vmax=vmax)
        fig.tight_layout()
        fig.savefig(out / "snapshots.png", dpi=100)
        files.append("snapshots.png")
        if scene.config.dim == 3:
            fig = plot.scatter3d(frames[-1], "pressure", vmin=0, vmax=vmax)
            fig.savefig(out / "scatter3d.png", dpi=100)
            files.append("scatter3d.png")
        if isinstance(ref, DamBreakReference):
            times = [f.time for f in frames]
            fronts = [val.dam_break_front(f, scene) for f in frames]
            fig = plot.front_plot(times, fronts, ref)
            fig.tight_layout()  # keeps the axis label inside the picture
            fig.savefig(out / "front.png", dpi=110)
            files.append("front.png")
    plt.close("all")
    return files


def _run(args) -> int:

    from . import scenes
    from .simulate import simulate

    if args.scene not in scenes.available():
        raise UsageError(f"unknown scene {args.scene!r}; valid scenes are {scenes.available()}")
    if not args.float32:
        import jax

        jax.config.update("jax_enable_x64", True)
    scene = scenes.get(args.scene)
    builder, pvals = _parse_sets(args.set, scene)
    if args.t_end is not None and "t_end" in scene.options:
        # a builder that takes the end time checks it (a blast's shock must stay in its box)
        builder = {**builder, "t_end": args.t_end}
    try:
        if builder:
            # the builder's own defaults for the rest (an option that resolves from others, as
            # the projection does from corrected_projection, resolves again)
            scene = scenes.get(args.scene, **builder)
        if pvals:
            scene = scene.replace(params=scene.params.replace(**pvals))
    except (TypeError, ValueError) as e:
        raise UsageError(str(e)) from e
    t_end = scene.t_end if args.t_end is None else args.t_end
    if not t_end > 0:
        raise UsageError(f"--t-end must be > 0, got {t_end}")
    out = Path(args.out or f"mpsas_out/{scene.name}")
    out.mkdir(parents=True, exist_ok=True)
    save_every = t_end / max(args.frames, 1)
    print(
        f"mpsas: {scene.name}, {scene.num_particles} particles ({scene.num_fluid} fluid), "
        f"t_end = {t_end:g}, effects: {', '.join(scene.config.effect_names)}",
        flush=True,
    )
    from .errors import SimulationError
    from .io import save_state

    ckpt = dict(checkpoint_every=args.checkpoint_every, resume=args.resume)
    if args.checkpoint_every is not None or args.resume:
        ckpt["checkpoint_dir"] = out / "checkpoint"
    try:
        # the dtype explicitly: a caller that switched x64 on (a test, a notebook) would
        # otherwise get float64 from --float32
        dtype = "float32" if args.float32 else "float64"
        result = simulate(scene, t_end, dtype=dtype, save_every=save_every, progress=None, **ckpt)
    except SimulationError as e:
        if e.last_good_state is not None:
            path = save_state(out / "last_good.npz", e.last_good_state)
            print(f"mpsas: saved the last good state to {path}", file=sys.stderr)
        raise
    except (FileNotFoundError, ValueError) as e:
        if args.resume:
            raise UsageError(str(e)) from e
        raise
    save_state(out / "final.npz", result.state)
    summary = _summary(scene, result, out)
    summary["pictures"] = _pictures(scene, result, out)
    if args.format == "vtu":
        from .io import write_vtu_series

        summary["vtu"] = str(write_vtu_series(result.frames, out / "vtu"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    s = result.stats
    print(
        f"mpsas: {s['steps']} steps in {s['wall_time_s']:.1f} s (+{s['compile_time_s']:.1f} s "
        f"compile), {s['cg_iterations_per_step']:.1f} CG iterations per step, worst CG residual "
        f"{s['cg_residual_max']:.1e}; wrote {out}/",
        flush=True,
    )
    if "errors" in summary:
        errs = {k: v for k, v in summary["errors"].items() if isinstance(v, float)}
        print("mpsas: " + ", ".join(f"{k} = {v:.4g}" for k, v in errs.items()), flush=True)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="mpsas", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd")
    sub.add_parser("list", help="list the scenes")
    run = sub.add_parser("run", help="run a scene")
    run.add_argument("scene")
    run.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="a scene option or a parameter (repeatable)",
    )
    run.add_argument("--t-end", type=float, default=None)
    run.add_argument("--out", default=None, help="output folder (default mpsas_out/SCENE)")
    run.add_argument("--frames", type=int, default=40, help="frames to record")
    run.add_argument(
        "--format",
        choices=["npz", "vtu"],
        default="npz",
        help="also write ParaView .vtu/.pvd frames with 'vtu'",
    )
    run.add_argument("--float32", action="store_true", help="run in float32 (default float64)")
    run.add_argument(
        "--checkpoint-every",
        type=float,
        default=None,
        metavar="T",
        help="write OUT/checkpoint/checkpoint.npz every T of simulated time (atomic)",
    )
    run.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUT/checkpoint/checkpoint.npz (same scene, options and t_end)",
    )
    args = parser.parse_args(argv)
    try:
        if args.cmd == "list":
            from . import scenes

            for name in scenes.available():
                print(f"{name:12s} {scenes.describe(name)}")
            return 0
        if args.cmd == "run":
            return _run(args)
        parser.print_help()
        return 2
    except UsageError as e:
        print(f"mpsas: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a run that failed: say why in one line, exit 1
        from .errors import SimulationError

        if isinstance(e, SimulationError):
            print(f"mpsas: simulation failed: {e}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
