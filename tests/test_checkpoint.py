"""Checkpoints: JSON header checked before the leaves, no pickles, atomic, bit-identical resume."""

import json
import pickle

import numpy as np
import pytest

from jaxdpi.io import checkpoint as ck
from jaxdpi.runner import Interrupted, run_dem

from dem_cases import sphere_on_wall


def _interrupt_after_saves(monkeypatch, sim, n):
    """Ctrl-C in the compiled chunk that follows the n-th checkpoint save."""
    real_save, real_advance = ck.save, sim._advance
    calls = {"n": 0}

    def counting_save(*a, **k):
        calls["n"] += 1
        return real_save(*a, **k)

    def advance(*a, **k):
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real_advance(*a, **k)

    monkeypatch.setattr(ck, "save", counting_save)
    monkeypatch.setattr(sim, "_advance", advance)


def test_interrupted_dem_run_resumes_bit_identically(tmp_path, monkeypatch):
    sim, st = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    full = sim.run(st, 600, chunk_steps=100)
    path = tmp_path / "run.json"
    _interrupt_after_saves(monkeypatch, sim, 3)
    with pytest.raises(
        Interrupted, match=r"interrupted after 3/6 chunks, last checkpoint after chunk 3/6"
    ):
        run_dem(sim, st, 600, chunk_steps=100, checkpoint=path, quiet=True)
    monkeypatch.undo()
    header = ck.read_header(path, kind="dem")
    assert header["progress"]["chunks_done"] == 3
    assert header["settings"]["start_step"] == 0 and header["settings"]["target_step"] == 600
    resumed = run_dem(sim, st, 600, chunk_steps=100, checkpoint=path, quiet=True)
    assert int(resumed.step) == 600
    for name in ("x", "v", "omega"):
        np.testing.assert_array_equal(
            np.asarray(getattr(resumed.particles, name)), np.asarray(getattr(full.particles, name))
        )
    with pytest.raises(ValueError, match="belongs to another run .*target_step = 600"):
        run_dem(sim, st, 700, chunk_steps=100, checkpoint=path, quiet=True)


def test_header_names_versions_settings_and_leaves(tmp_path):
    sim, st = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    path = tmp_path / "a.json"
    ck.save(path, st, kind="dem", settings={"k": 1}, progress={"chunks_done": 2})
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 2 and files[1] == "a.json"  # no temporary left behind
    header = json.loads(path.read_text())
    assert header["format"] == "jaxdpi-checkpoint" and header["format_version"] == 2
    assert header["config_hash"] == ck.config_hash({"k": 1})
    assert {"jaxdpi_version", "jax_version", "written"} <= set(header)
    assert header["leaves"]["file"] == files[0]
    loaded, h = ck.load(path, st, kind="dem", settings={"k": 1})
    assert h["progress"] == {"chunks_done": 2}
    np.testing.assert_array_equal(np.asarray(loaded.particles.x), np.asarray(st.particles.x))
    # a second save replaces the leaves file and removes the old one
    moved = st.particles.x + 1e-9
    import equinox as eqx

    ck.save(path, eqx.tree_at(lambda s: s.particles.x, st, moved), kind="dem", settings={"k": 1})
    assert len(list(tmp_path.iterdir())) == 2
    with pytest.raises(ck.SettingsDiffer, match=r"k = 2 \(run: 1\)"):
        ck.load(path, st, kind="dem", settings={"k": 2})
    with pytest.raises(ck.CheckpointError, match="written by a 'dem' run, not a 'gas' run"):
        ck.read_header(path, kind="gas")


def test_bad_checkpoints_are_refused_before_anything_runs(tmp_path):
    sim, st = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    ran = tmp_path / "ran"

    class Payload:  # unpickling this would create a file
        def __reduce__(self):
            return (open, (str(ran), "w"))

    old = tmp_path / "checkpoint.pkl"
    old.write_bytes(pickle.dumps({"format": "jaxdpi-checkpoint-1", "state": Payload()}))
    for path in (old, tmp_path / "renamed.json"):
        if path != old:
            path.write_bytes(old.read_bytes())
        with pytest.raises(ck.CheckpointError, match="pickle checkpoint of jaxdpi 0.1"):
            ck.load(path, st)
    assert not ran.exists()
    (tmp_path / "junk.json").write_text("not json")
    with pytest.raises(ck.CheckpointError, match="not a jaxdpi checkpoint header"):
        ck.read_header(tmp_path / "junk.json")
    good = tmp_path / "good.json"
    header = ck.save(good, st, kind="dem", settings={})
    leaves = tmp_path / header["leaves"]["file"]
    data = bytearray(leaves.read_bytes())
    data[-1] ^= 1
    leaves.write_bytes(bytes(data))
    with pytest.raises(ck.CheckpointError, match="does not match its header"):
        ck.load(good, st)
    other, _ = sphere_on_wall(0.3, gap=20e-9, dt=1e-9)
    two = run_dem(other, st, 0, quiet=True)  # same structure: fits
    ck.save(good, two, kind="dem", settings={})
    with pytest.raises(ck.CheckpointError, match="does not fit this run"):
        ck.load(good, st.particles)
