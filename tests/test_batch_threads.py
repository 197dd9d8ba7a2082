"""How many parts a batch is split into for host threads (jaxdpi.dem.threads). The
batches run in parts (padded to equal shapes, joined after lists grew in one part only)
are compared with the whole batch in tests/test_packed_batch.py."""

from __future__ import annotations

import types

import numpy as np
import pytest

from jaxdpi.dem import Simulation, make_particles, threads


def test_batch_threads_is_checked_and_auto_follows_the_cores(monkeypatch):
    with pytest.raises(ValueError, match="batch_threads must be 'auto' or an integer >= 1, got 0"):
        Simulation(make_particles(np.zeros((1, 3)), [1e-6]), batch_threads=0)
    state = types.SimpleNamespace(particles=types.SimpleNamespace(x=np.zeros((100, 2, 3))))
    assert threads.parts_for(8, 3, state) == 3  # at most one part per member
    assert threads.parts_for(1, 100, state) == 1
    monkeypatch.setattr(threads, "usable_cores", lambda: 2)
    assert threads.parts_for("auto", 100, state) == 3  # one more than the cores
    assert threads.parts_for("auto", 10, state) == 2  # at least MIN_MEMBERS members per part
    assert threads.parts_for("auto", 7, state) == 1
    monkeypatch.setattr(threads, "usable_cores", lambda: 1)
    assert threads.parts_for("auto", 100, state) == 1
    monkeypatch.setenv("JAXDPI_BATCH_THREADS", "3")
    assert threads.parts_for("auto", 100, state) == 3
    monkeypatch.setenv("JAXDPI_BATCH_THREADS", "many")
    with pytest.raises(ValueError, match="JAXDPI_BATCH_THREADS must be 'auto' or an integer"):
        threads.parts_for("auto", 100, state)
