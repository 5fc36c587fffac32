"""Checkpoint and restart: an interrupted and resumed run equals the uninterrupted one bit for
bit; checkpoints are written atomically; a mismatched resume is refused; runs are deterministic."""

import dataclasses

import numpy as np
import pytest

import mpsas_jax as m
from mpsas_jax import checkpoint as ck

FIELDS = [f.name for f in dataclasses.fields(m.State)]


def _scene():
    sc = m.scenes.shock_tube(resolution=25)
    return sc.replace(config=sc.config.replace(chunk_steps=4))


def _assert_identical(a, b):
    for f in FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert np.array_equal(x, y), f"{f} differs (max {np.max(np.abs(x - y))})"


def test_two_identical_runs_are_identical(dtype):
    sc = _scene()
    _assert_identical(
        m.simulate(sc, 0.08, dtype=dtype).state, m.simulate(sc, 0.08, dtype=dtype).state
    )


def test_interrupted_and_resumed_run_is_bit_identical(tmp_path, dtype):
    sc = _scene()
    t_end = 0.1
    full = m.simulate(sc, t_end, dtype=dtype)
    # "interrupt" after 12 steps (a checkpoint is written when the driver stops) ...
    part = m.simulate(
        sc, t_end, dtype=dtype, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=12
    )
    assert float(part.state.time) < t_end
    assert (tmp_path / ck.CHECKPOINT_NAME).is_file()
    assert not list(tmp_path.glob("*.tmp"))
    # ... and resume with the same arguments
    resumed = m.simulate(
        sc, t_end, dtype=dtype, checkpoint_every=0.02, checkpoint_dir=tmp_path, resume=True
    )
    _assert_identical(resumed.state, full.state)
    assert resumed.stats["steps"] == full.stats["steps"]


def test_resume_with_other_arguments_is_refused(tmp_path):
    sc = _scene()
    m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=4)
    with pytest.raises(ValueError, match="different run"):
        m.simulate(
            sc, 0.05, params=sc.params.replace(av_alpha=0.5), checkpoint_dir=tmp_path, resume=True
        )
    with pytest.raises(ValueError, match="different run"):
        m.simulate(sc, 0.06, checkpoint_dir=tmp_path, resume=True)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        m.simulate(sc, 0.05, checkpoint_dir=tmp_path / "empty", resume=True)
    with pytest.raises(ValueError, match="need checkpoint_dir"):
        m.simulate(sc, 0.05, checkpoint_every=0.01)
    with pytest.raises(ValueError, match="checkpoint_every must be > 0"):
        m.simulate(sc, 0.05, checkpoint_every=-1.0, checkpoint_dir=tmp_path)


def test_a_crash_while_writing_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    sc = _scene()
    m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=4)
    path = tmp_path / ck.CHECKPOINT_NAME
    before = path.read_bytes()

    def crash(fh, **arrays):
        fh.write(b"partial garbage")
        raise OSError("disk full")

    monkeypatch.setattr(ck.np, "savez", crash)
    with pytest.raises(OSError, match="disk full"):
        m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=8)
    monkeypatch.undo()
    assert path.read_bytes() == before  # the old checkpoint is intact and still resumable
    resumed = m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, resume=True)
    _assert_identical(resumed.state, m.simulate(sc, 0.05).state)


def test_failed_run_saves_its_last_good_state(tmp_path):
    sc = _scene()
    # a fluid particle at the edge of the box, moving out
    bad = sc
    st = bad.state
    pos = np.asarray(st.position).copy()
    vel = np.asarray(st.velocity).copy()
    fluid = np.flatnonzero(np.asarray(st.kind) == m.FLUID)
    k = int(fluid[0])
    pos[k, 0] = bad.domain.box[0] - 1e-6
    vel[k, 0] = 10.0
    bad = bad.replace(state=st.replace(position=pos, velocity=vel))
    with pytest.raises(m.SimulationError, match="left the domain") as err:
        m.simulate(bad, 0.05, checkpoint_dir=tmp_path)
    saved = np.load(tmp_path / "last_good.npz")
    np.testing.assert_array_equal(saved["position"], np.asarray(err.value.last_good_state.position))
