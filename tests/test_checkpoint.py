"""Checkpointed runs resume where they stopped and give the uninterrupted result."""

import numpy as np
import pytest

from jaxdpi.io.checkpoint import load_state, save_state

from dem_cases import sphere_on_wall


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_from_checkpoint(tmp_path, monkeypatch):
    sim, st = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    full = sim.run(st, 600, chunk_steps=100)
    ckpt = tmp_path / "run.ckpt"
    calls = {"n": 0}
    real_save = save_state

    def save_then_crash(path, state, meta=None):
        real_save(path, state, meta)
        calls["n"] += 1
        if calls["n"] == 3:
            raise Interrupt  # the machine dies after the third chunk was saved

    import jaxdpi.dem.simulation as simulation

    monkeypatch.setattr(simulation, "save_state", save_then_crash)
    with pytest.raises(Interrupt):
        sim.run(st, 600, chunk_steps=100, checkpoint=ckpt)
    saved, meta = load_state(ckpt)
    assert int(saved.step) == 300 and meta == {"start_step": 0, "target_step": 600}
    monkeypatch.setattr(simulation, "save_state", real_save)
    resumed = sim.run(st, 600, chunk_steps=100, checkpoint=ckpt)
    np.testing.assert_array_equal(np.asarray(resumed.particles.x), np.asarray(full.particles.x))
    np.testing.assert_array_equal(np.asarray(resumed.particles.v), np.asarray(full.particles.v))
    with pytest.raises(ValueError, match="belongs to a run from step 0 to 600"):
        sim.run(st, 700, checkpoint=ckpt)


def test_checkpoint_write_is_atomic(tmp_path):
    sim, st = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    path = tmp_path / "a.ckpt"
    save_state(path, st, {"k": 1})
    assert [p.name for p in tmp_path.iterdir()] == ["a.ckpt"]  # no temporary left behind
    loaded, meta = load_state(path)
    assert meta == {"k": 1}
    np.testing.assert_array_equal(np.asarray(loaded.particles.x), np.asarray(st.particles.x))
    (tmp_path / "junk").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable jaxdpi checkpoint"):
        load_state(tmp_path / "junk")
