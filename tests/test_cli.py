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
    assert set(data.files) == {"position", "velocity", "density", "pressure", "energy", "kind"}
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
    from mpsas_jax.simulate import interactive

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
