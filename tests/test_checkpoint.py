"""Checkpoint and restart: an interrupted and resumed run equals the uninterrupted one bit for
bit; checkpoints are written atomically; a mismatched resume is refused; runs are deterministic."""

import dataclasses
import sys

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
    pos[k, 0] = bad.domain.upper[0] - 1e-6
    vel[k, 0] = 10.0
    bad = bad.replace(state=st.replace(position=pos, velocity=vel))
    with pytest.raises(m.SimulationError, match="left the domain") as err:
        m.simulate(bad, 0.05, checkpoint_dir=tmp_path)
    saved = np.load(tmp_path / "last_good.npz")
    np.testing.assert_array_equal(saved["position"], np.asarray(err.value.last_good_state.position))


@dataclasses.dataclass(frozen=True)
class _Poison(m.effects.Effect):
    """A fault for the test below: from ``t_bad`` on, particle ``k``'s acceleration is NaN."""

    k: int = 0
    t_bad: float = 0.0

    def acceleration(self, ctx):
        import jax.numpy as jnp

        v = ctx.state.velocity
        hit = (jnp.arange(v.shape[0]) == self.k)[:, None] & (ctx.state.time >= self.t_bad)
        return jnp.where(hit, jnp.nan, jnp.zeros_like(v))


def test_a_nan_mid_run_stops_with_step_time_quantity_and_particle(tmp_path):
    """A NaN injected into one particle's acceleration from ``t = 0.03`` on is caught at the end
    of its chunk: the error names the quantity, the step where it appeared and its time, and
    the particle whose acceleration it came from (by the end of the step the pressure solve
    has spread it to every particle); the last good state is finite, from before the fault,
    equal to the clean run's, and saved when output was asked for."""
    sc = _scene()
    k = int(np.flatnonzero(np.asarray(sc.state.kind) == m.FLUID)[5])
    bad = sc.replace(config=sc.config.replace(effects=sc.config.effects + (_Poison(k, 0.03),)))
    with pytest.raises(m.SimulationError) as err:
        m.simulate(bad, 0.08, checkpoint_dir=tmp_path)
    msg = str(err.value)
    good = err.value.last_good_state
    # the poisoned step is the first that starts at t >= 0.03, counted from 0 (a clean run
    # with a frame after every step gives the step start times)
    one = sc.replace(config=sc.config.replace(chunk_steps=1))
    ends = [f.time for f in m.simulate(one, 0.08, save_every=1e-6).frames[1:]]
    starts = np.array([0.0] + ends[:-1])
    step_bad = int(np.sum(starts < 0.03))
    assert f"in the effects' acceleration of particle {k} " in msg, msg
    assert f"in step {step_bad} at t = " in msg, msg
    assert "non-finite position" in msg and "last good state" in msg
    assert float(good.time) <= starts[step_bad] * (1 + 1e-12)
    for f in ("position", "velocity", "density", "pressure", "energy"):
        assert np.all(np.isfinite(np.asarray(getattr(good, f)))), f
    # up to the fault the poisoned run is the clean one (the same chunks, to the same t_end)
    frames = m.simulate(sc, 0.08, save_every=1e-6).frames
    same = [f for f in frames if f.time == float(good.time)]
    assert len(same) == 1
    for f in ("position", "velocity", "density", "pressure", "energy"):
        np.testing.assert_array_equal(np.asarray(getattr(good, f)), getattr(same[0], f))
    saved = np.load(tmp_path / "last_good.npz")
    np.testing.assert_array_equal(saved["velocity"], np.asarray(good.velocity))


def test_a_save_interval_below_the_step_records_every_step():
    """``save_every`` far below the time step gives a frame after every step (plus the first),
    each step ending its chunk; the next save time is found in closed form (a loop over the
    skipped multiples takes 1e8 passes per step here and never finishes)."""
    sc = _scene()
    r = m.simulate(sc, 0.02, save_every=1e-12)
    assert len(r.frames) == r.stats["chunks"] + 1 == r.stats["steps"] + 1
    times = [f.time for f in r.frames]
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.02)
    assert np.all(np.diff(times) > 0)


def test_resume_with_another_scene_dtype_or_chunk_length_is_refused(tmp_path):
    sc = _scene()
    m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=4)
    other = m.scenes.shock_tube(resolution=26)
    other = other.replace(config=other.config.replace(chunk_steps=4))
    for kwargs in (
        dict(scene=other),
        dict(dtype="float32"),
        dict(chunk_steps=5),
    ):
        scene = kwargs.pop("scene", sc)
        with pytest.raises(ValueError, match="different run"):
            m.simulate(scene, 0.05, checkpoint_dir=tmp_path, resume=True, **kwargs)


def test_files_of_another_format_are_refused(tmp_path):
    """Files without ``format_version`` were written with positions in the neighbour search's
    shifted box: reading them as scene coordinates would put every particle in the wrong
    place, so they are refused with the reason."""
    import json

    from mpsas_jax.io import load_state, save_state

    sc = _scene()
    m.simulate(sc, 0.05, checkpoint_every=0.02, checkpoint_dir=tmp_path, max_steps=4)
    path = tmp_path / ck.CHECKPOINT_NAME
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(bytes(arrays["meta"]).decode())
    del meta["format_version"]
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match="no format_version.*older mpsas_jax"):
        m.simulate(sc, 0.05, checkpoint_dir=tmp_path, resume=True)
    state_file = save_state(tmp_path / "final.npz", sc.state)
    assert np.array_equal(load_state(state_file).position, np.asarray(sc.state.position))
    with np.load(state_file) as z:
        old = {k: z[k] for k in z.files if k != "format_version"}
    np.savez(tmp_path / "old.npz", **old)
    with pytest.raises(ValueError, match="no format_version"):
        load_state(tmp_path / "old.npz")


def _interrupt_and_resume(sc, t_end, tmp_path, every):
    """Interrupted one chunk before the end (so the checkpoint carries what the run grew on
    the way: a reallocated list), resumed, and compared with the uninterrupted run."""
    full = m.simulate(sc, t_end)
    chunk = sc.config.chunk_steps
    interrupt_at = (full.stats["steps"] // chunk - 1) * chunk
    part = m.simulate(
        sc, t_end, checkpoint_every=every, checkpoint_dir=tmp_path, max_steps=interrupt_at
    )
    assert float(part.state.time) < t_end
    resumed = m.simulate(sc, t_end, checkpoint_every=every, checkpoint_dir=tmp_path, resume=True)
    _assert_identical(resumed.state, full.state)
    return full, part, resumed


def test_resume_after_a_neighbour_reallocation_is_bit_identical(tmp_path):
    """Colliding flows overflow a list with no spare capacity; the checkpoint written after
    the reallocation restores the grown list (its recipe), and the resumed run equals the
    uninterrupted one bit for bit."""
    sc = m.scenes.shock_tube(left=(1.0, 1.0, 1.0), right=(1.0, -1.0, 1.0), resolution=25)
    sc = sc.replace(config=sc.config.replace(capacity_multiplier=1.0, chunk_steps=5))
    full, part, resumed = _interrupt_and_resume(sc, 0.06, tmp_path, 0.01)
    assert part.stats["reallocations"] >= 1 and full.stats["reallocations"] >= 1
    assert resumed.stats["neighbor_capacity"] == full.stats["neighbor_capacity"]


@pytest.mark.parametrize(
    "options",
    [dict(m.scenes.PLAIN_LIQUID), {}],
    ids=["plain", "default"],
)
def test_resume_of_a_liquid_run_is_bit_identical(tmp_path, options):
    sc = m.scenes.dam_break(resolution=6, **options)
    sc = sc.replace(config=sc.config.replace(chunk_steps=5))
    _interrupt_and_resume(sc, 0.05, tmp_path, 0.01)


def test_resume_with_frames_gives_the_frames_of_the_whole_run(tmp_path, monkeypatch):
    """A frame every 2-3 steps (chunks of 4) and a checkpoint at the first chunk end after each
    of them (a frame ends a chunk, so the two coincide); the run is killed just after
    its first checkpoint. The resumed run takes its first step (it would end a chunk before
    any step if the checkpoint held the frame just taken as the next one), ends bit for bit
    as the uninterrupted run, and its frames are the uninterrupted run's from then on."""
    sim = sys.modules["mpsas_jax.simulate"]  # the module (the package exports the function)
    sc = _scene()
    t_end = 0.1
    full = m.simulate(sc, t_end)
    every = 2.5 * full.stats["dt_max"]  # a frame every 2-3 steps, inside the 4-step chunks
    full = m.simulate(sc, t_end, save_every=every)
    assert len(full.frames) >= 5
    kwargs = dict(save_every=every, checkpoint_every=every, checkpoint_dir=tmp_path)
    write = sim._Checkpoints.write

    def write_then_die(self, *args):
        write(self, *args)
        raise KeyboardInterrupt

    monkeypatch.setattr(sim._Checkpoints, "write", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        m.simulate(sc, t_end, **kwargs)
    monkeypatch.setattr(sim._Checkpoints, "write", write)
    resumed = m.simulate(sc, t_end, resume=True, **kwargs)
    _assert_identical(resumed.state, full.state)
    t_resumed = resumed.frames[0].time
    assert 0 < t_resumed < t_end
    later = [f for f in full.frames if f.time > t_resumed]
    assert [f.time for f in resumed.frames[1:]] == [f.time for f in later]
    for a, b in zip(resumed.frames[1:], later):
        np.testing.assert_array_equal(a.position, b.position)
