"""Every notebook in notebooks/ runs end to end (at a small size) without raising."""

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


#: notebooks run only with ``pytest -m long`` (45-55 s each; what they call is tested
#: apart: ``test_sweep.py``, ``test_differentiable.py``, ``test_effects.py``,
#: ``test_shock_tube.py``), keeping the
#: default run under 12 minutes
LONG_NOTEBOOKS = {"tuning_and_sweeps", "effects", "shock_tubes"}


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.long) if p.stem in LONG_NOTEBOOKS else p for p in NOTEBOOKS],
    ids=[p.stem for p in NOTEBOOKS],
)
def test_notebook_runs(path, monkeypatch):
    monkeypatch.setenv("MPSAS_NB_SIZE", "small")
    monkeypatch.setenv("MPSAS_PROGRESS", "0")  # no bars in the executed test notebooks
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()  # raises CellExecutionError on the first failing cell


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no .ipynb"
    assert all(os.path.getsize(p) < 2_000_000 for p in NOTEBOOKS), "keep committed outputs small"
