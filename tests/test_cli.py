import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax.cli import main


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for name in ("dam_break", "hydrostatic", "shock_tube"):
        assert name in out


def test_unknown_scene_exits_2(capsys):
    assert main(["run", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown scene 'nope'" in err and "shock_tube" in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_parameter_exits_2(capsys):
    assert main(["run", "shock_tube", "--set", "alpha=1"]) == 2
    err = capsys.readouterr().err
    assert "unknown parameter 'alpha'" in err and "av_alpha" in err


def test_bad_value_exits_2(capsys):
    assert main(["run", "shock_tube", "--set", "resolution=-3"]) == 2
    assert "resolution must be" in capsys.readouterr().err


def test_boolean_options(capsys):
    """``--set hexagonal=False`` (Python spelling) reaches the scene as ``False``; a value that
    is not a boolean exits 2 naming the field (it used to run as a truthy string)."""
    from mpsas_jax import cli

    scene = m.scenes.hydrostatic(resolution=6)
    for text, want in (("False", False), ("false", False), ("True", True), ("true", True)):
        builder, _ = cli._parse_sets([f"hexagonal={text}"], scene)
        assert builder["hexagonal"] is want
        assert m.scenes.hydrostatic(resolution=6, **builder).config.hexagonal is want
    assert main(["run", "hydrostatic", "--set", "hexagonal=maybe"]) == 2
    assert "hexagonal must be True or False, got 'maybe'" in capsys.readouterr().err


def test_run_writes_outputs(tmp_path):
    out = tmp_path / "st"
    rc = main(
        [
            "run",
            "shock_tube",
            "--set",
            "resolution=40",
            "--set",
            "av_alpha=0.8",
            "--t-end",
            "0.02",
            "--out",
            str(out),
            "--frames",
            "2",
        ]
    )
    assert rc == 0
    data = np.load(out / "final.npz")
    assert set(data.files) == {f.name for f in dataclasses.fields(m.State)} | {"format_version"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scene"] == "shock_tube"
    assert summary["params"]["av_alpha"] == pytest.approx(0.8)
    assert summary["stats"]["steps"] > 0
    assert "l1_density" in summary["errors"]
    assert (out / "profiles.png").stat().st_size > 1000


def test_console_script_entry_point():
    r = subprocess.run(
        [sys.executable, "-m", "mpsas_jax.cli", "list"], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0 and "dam_break" in r.stdout


def test_vtu_output_reads_back(tmp_path):
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "st"
    rc = main(
        [
            "run",
            "shock_tube",
            "--set",
            "resolution=30",
            "--t-end",
            "0.01",
            "--out",
            str(out),
            "--frames",
            "2",
            "--format",
            "vtu",
        ]
    )
    assert rc == 0
    pvd = (out / "vtu" / "frame.pvd").read_text()
    files = sorted((out / "vtu").glob("frame_*.vtu"))
    assert len(files) >= 2 and all(f.name in pvd for f in files)
    final = np.load(out / "final.npz")
    mesh = meshio.read(files[-1])
    assert set(mesh.point_data) >= {"velocity", "density", "pressure", "energy", "kind"}
    # the same float64 array written to two files: exact up to the VTU text/binary round trip
    for field in ("pressure", "energy"):
        np.testing.assert_allclose(mesh.point_data[field], final[field], rtol=1e-12)
    assert mesh.points.shape == (len(final["kind"]), 3)


def test_progress_default_follows_the_environment(monkeypatch):
    from mpsas_jax.progress import interactive

    monkeypatch.setenv("MPSAS_PROGRESS", "1")
    assert interactive()
    monkeypatch.setenv("MPSAS_PROGRESS", "0")
    assert not interactive()
    monkeypatch.delenv("MPSAS_PROGRESS")
    monkeypatch.setenv("CI", "true")
    assert not interactive()


def test_progress_bar_shows_cg_iterations(capsys):
    scene = m.scenes.dam_break(resolution=6)
    m.simulate(scene, 0.01, progress=True, chunk_steps=4)
    err = capsys.readouterr().err
    assert "cg_it=" in err and "steps_per_s=" in err


def test_the_main_job_runs(tmp_path):
    """The README's main job, ``mpsas run dam_break``, at its defaults to a small end time:
    it writes the final state in the scene's own coordinates (the water inside its tank), the
    summary with the front and the pictures."""
    from mpsas_jax.io import load_state

    out = tmp_path / "db"
    assert main(["run", "dam_break", "--t-end", "0.01", "--out", str(out), "--frames", "2"]) == 0
    st = load_state(out / "final.npz")
    fluid = np.asarray(st.kind) == m.FLUID
    ref = m.scenes.dam_break().reference
    x = np.asarray(st.position)[fluid]
    assert x[:, 0].min() > 0 and x[:, 0].max() < ref.a * 1.01 and x[:, 1].min() > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stats"]["steps"] > 0 and "front_deviation" in summary["errors"]
    for name in ("snapshots.png", "front.png"):
        assert (out / name).stat().st_size > 1000


def test_final_npz_gives_the_sod_error_directly(tmp_path):
    """``mpsas run shock_tube --set resolution=50``'s final.npz fed straight into the exact
    solution (no shift, no package helper) gives the documented L1(rho) of Sod at 50
    particles along the tube (0.01420; the default resolution's 0.00743 is checked in
    tests/test_shock_tube.py)."""
    from mpsas_jax.io import load_state
    from mpsas_jax.riemann import RiemannProblem, sample

    out = tmp_path / "sod"
    args = ["run", "shock_tube", "--set", "resolution=50", "--out", str(out), "--frames", "1"]
    assert main(args) == 0
    st = load_state(out / "final.npz")
    x = np.asarray(st.position)[:, 0]
    fluid = (np.asarray(st.kind) == m.FLUID) & (x >= 0) & (x <= 1)
    rho_exact = sample(
        RiemannProblem(left=(1.0, 0.0, 1.0), right=(0.125, 0.0, 0.1)), x[fluid], 0.2
    )[0]
    l1 = float(np.mean(np.abs(np.asarray(st.density)[fluid] - rho_exact)))
    print(f"L1(rho) from final.npz {l1:.5f}")
    # measured 0.014196 (as the package's own run at 50); 3% above it catches a slip well below
    # the 20% the net is for
    assert l1 <= 0.01462
    assert json.loads((out / "summary.json").read_text())["errors"]["l1_density"] == pytest.approx(
        l1
    )


def test_checkpoint_and_resume_from_the_command_line(tmp_path):
    """``--checkpoint-every`` writes OUT/checkpoint/checkpoint.npz; a run interrupted there (by
    the Python API, the same scene and arguments) and finished with ``--resume`` writes the
    final state of the uninterrupted command, bit for bit."""
    from mpsas_jax.io import load_state

    args = ["run", "shock_tube", "--set", "resolution=25", "--t-end", "0.05", "--frames", "1"]
    full = tmp_path / "full"
    assert main(args + ["--out", str(full), "--checkpoint-every", "0.02"]) == 0
    assert (full / "checkpoint" / "checkpoint.npz").is_file()
    part = tmp_path / "part"
    scene = m.scenes.shock_tube(resolution=25)
    m.simulate(scene, 0.05, checkpoint_every=0.02, checkpoint_dir=part / "checkpoint", max_steps=20)
    assert main(args + ["--out", str(part), "--checkpoint-every", "0.02", "--resume"]) == 0
    a, b = load_state(full / "final.npz"), load_state(part / "final.npz")
    for f in ("position", "velocity", "density", "pressure", "energy"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    # resuming where there is no checkpoint is a usage error
    assert main(args + ["--out", str(tmp_path / "none"), "--resume"]) == 2


def test_float32_from_the_command_line(tmp_path):
    out = tmp_path / "f32"
    args = ["run", "shock_tube", "--set", "resolution=25", "--t-end", "0.01", "--frames", "1"]
    assert main(args + ["--out", str(out), "--float32"]) == 0
    data = np.load(out / "final.npz")
    assert data["position"].dtype == np.float32 and data["density"].dtype == np.float32
    assert json.loads((out / "summary.json").read_text())["stats"]["dtype"] == "float32"


def test_a_failed_run_exits_1_and_saves_its_last_good_state(tmp_path, monkeypatch, capsys):
    """A run that fails (here its pressure solve, capped at 2 CG iterations, does not converge)
    exits with status 1, says why in one line and leaves OUT/last_good.npz."""
    import importlib

    from mpsas_jax.io import load_state

    sim = importlib.import_module("mpsas_jax.simulate")  # the module (the package re-exports
    # a function of the same name)

    real = sim.simulate

    def capped(scene, *a, **kw):
        return real(scene.replace(config=scene.config.replace(cg_maxiter=2)), *a, **kw)

    monkeypatch.setattr(sim, "simulate", capped)
    out = tmp_path / "bad"
    rc = main(["run", "hydrostatic", "--set", "resolution=6", "--t-end", "0.01", "--out", str(out)])
    assert rc == 1
    err = capsys.readouterr().err
    assert "simulation failed" in err and "CG did not converge" in err
    good = load_state(out / "last_good.npz")
    assert float(good.time) == 0.0 and np.all(np.isfinite(good.position))


def test_blast_scenes_run_from_the_command_line(tmp_path):
    """``mpsas run sedov`` (coarse; ``noh`` shares the summary and pictures): the summary holds
    the shock radius against the exact one, the energy drift and the smallest density and
    pressure; the pictures are the radial profiles and a density scatter."""
    out = tmp_path / "sedov"
    args = ["run", "sedov", "--set", "resolution=16", "--t-end", "0.02", "--out", str(out)]
    assert main(args) == 0
    # --t-end goes through the builder, which refuses a shock that would leave the box
    assert main(["run", "sedov", "--t-end", "0.5", "--out", str(out)]) == 2
    err = json.loads((out / "summary.json").read_text())["errors"]
    exact = float(m.blast.SedovProblem().shock_radius(0.02))
    assert err["shock_radius_exact"] == pytest.approx(exact, rel=1e-12)
    assert err["shock_radius"] / exact - 1 == pytest.approx(err["shock_radius_relative_error"])
    assert abs(err["energy_drift"]) < 1e-12
    assert err["min_density"] > 0 and err["min_pressure"] > 0
    for name in ("profiles.png", "snapshots.png"):
        assert (out / name).stat().st_size > 1000


def test_scene_option_that_is_also_a_parameter_goes_to_the_builder():
    """``--set sound_speed=30`` on the tank reaches the builder (which preloads the tank at that
    speed and sets the parameter), not the parameter alone; a name only the params know still
    goes to the params."""
    from mpsas_jax import cli

    scene = m.scenes.hydrostatic(resolution=6)
    builder, params = cli._parse_sets(["sound_speed=30", "relaxation=0.02"], scene)
    assert builder == {"sound_speed": 30} and params == {"relaxation": 0.02}
    built = m.scenes.hydrostatic(resolution=6, preloaded=True, **builder)
    assert float(built.params.sound_speed) == 30.0
    assert float(np.asarray(built.state.pressure).max()) > 0.0


def test_projection_options_from_the_command_line(tmp_path):
    """``--set corrected_projection=true`` alone gives the corrected projection (the
    conservative default steps aside), ``--set conservative_projection=false`` MPS's gradient,
    and both set true is bad input (exit 2)."""
    for name, setting, corrected, conservative in (
        ("corrected", "corrected_projection=true", True, False),
        ("mps", "conservative_projection=false", False, False),
    ):
        out = tmp_path / name
        argv = ["run", "hydrostatic", "--set", "resolution=6", "--set", setting]
        assert main([*argv, "--t-end", "0.002", "--out", str(out)]) == 0
        options = json.loads((out / "summary.json").read_text())["options"]
        assert options["corrected_projection"] is corrected
        assert options["conservative_projection"] is conservative
    both = ["run", "hydrostatic", "--set", "corrected_projection=true", "--set"]
    assert main([*both, "conservative_projection=true", "--t-end", "0.001"]) == 2


def test_switch_from_the_command_line(tmp_path):
    """``--set switch=morris_monaghan`` and ``--set shifting=false`` reach the shock tube and
    its summary; an unknown switch is bad input (exit 2)."""
    out = tmp_path / "mm"
    argv = ["run", "shock_tube", "--set", "resolution=25", "--set", "switch=morris_monaghan"]
    argv += ["--set", "shifting=false"]
    assert main([*argv, "--t-end", "0.01", "--frames", "1", "--out", str(out)]) == 0
    options = json.loads((out / "summary.json").read_text())["options"]
    assert options["switch"] == "morris_monaghan" and options["shifting"] is False
    bad = ["run", "shock_tube", "--set", "switch=balsara", "--t-end", "0.01"]
    assert main([*bad, "--out", str(tmp_path / "bad")]) == 2
