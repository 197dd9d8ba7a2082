"""The common runner: order of hooks, checks, Ctrl-C, progress in logs and on terminals."""

import io

import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.runner import Checkpoint, Interrupted, Progress, RunStats, drive


def _add_one(state):
    return {"x": state["x"] + 1.0, "n": state["n"] + 1}


def _state():
    return {"x": jnp.zeros(3), "n": jnp.zeros((), jnp.int64)}


def test_hooks_run_in_order_and_checkpoint_resumes(tmp_path):
    events = []
    ck = Checkpoint(tmp_path / "c.json", kind="toy", settings={"a": 1})

    def check(s):
        events.append(("check", int(s["n"])))

    def on_chunk(k, s):
        events.append(("out", k))

    def save(done, s, stats):
        events.append(("save", done))
        ck(done, s, stats)

    stats = RunStats()
    out = drive(
        _add_one,
        _state(),
        n_chunks=3,
        check=check,
        on_chunk=on_chunk,
        checkpoint=save,
        quiet=True,
        stats=stats,
    )
    assert int(out["n"]) == 3
    assert events[:3] == [("check", 1), ("out", 0), ("save", 1)]
    assert stats.chunks_run == 3 and stats.timed_chunks == 2  # the first chunk is not timed
    state, done, resumed_stats, _ = ck.load(_state())
    assert done == 3 and resumed_stats.timed_chunks == 2
    np.testing.assert_array_equal(np.asarray(state["x"]), np.full(3, 3.0))


def test_failed_check_stops_before_outputs_and_checkpoint():
    saved = []

    def check(s):
        if int(s["n"]) == 2:
            raise FloatingPointError("non-finite x at chunk 2")

    with pytest.raises(FloatingPointError, match="chunk 2"):
        drive(
            _add_one,
            _state(),
            n_chunks=5,
            check=check,
            checkpoint=lambda d, s, st: saved.append(d),
            quiet=True,
        )
    assert saved == [1]


def test_ctrl_c_during_a_chunk_reports_the_last_checkpoint():
    saved = []

    def advance(s):
        if int(s["n"]) == 2:
            raise KeyboardInterrupt
        return _add_one(s)

    with pytest.raises(Interrupted) as exc:
        drive(
            advance,
            _state(),
            n_chunks=4,
            checkpoint=lambda d, s, st: saved.append(d),
            label="toy",
            quiet=True,
        )
    assert str(exc.value) == "toy: interrupted after 2/4 chunks, last checkpoint after chunk 2/4"
    assert exc.value.checkpointed == 2 and saved == [1, 2]


def test_progress_in_a_log_has_no_carriage_returns_and_ends_at_100():
    log = io.StringIO()
    with Progress(100, "run", stream=log, tty=False) as bar:
        for done in range(5, 65, 5):
            bar.update(done)
    text = log.getvalue()  # a run that stopped early (at 60 of 100)
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) <= 8 and lines[-1].startswith("run: 100% 100/100 steps")


def test_progress_on_a_terminal_draws_a_tqdm_bar():
    term = io.StringIO()
    with Progress(10, "run", stream=term, tty=True) as bar:
        bar.update(3)
    assert "\r" in term.getvalue() and "100%" in term.getvalue()
    quiet = io.StringIO()
    with Progress(10, "run", stream=quiet, enabled=False) as bar:
        bar.update(3)
    assert quiet.getvalue() == ""


def test_core_packages_import_no_io_runner_or_cli():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "jaxdpi"
    banned = ("jaxdpi.io", "jaxdpi.runner", "jaxdpi.progress", "jaxdpi.cli")
    cases = [root / "cfd" / "validation.py", root / "cfd" / "turbulence.py"]  # pure cases too
    files = [*(root / "dem").glob("*.py"), *(root / "cfd").glob("_*.py"), *cases]
    files.append(root / "metrics.py")
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            bad = [n for n in names if n.startswith(banned)]
            assert not bad, f"{path.relative_to(root)} imports {bad}"


def test_real_ctrl_c_while_a_checkpoint_is_written_lets_it_finish():
    import os
    import signal

    saved = []

    def save(done, s, stats):
        if done == 2:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the write
        saved.append(done)  # the write goes on to its end

    with pytest.raises(Interrupted) as exc:
        drive(_add_one, _state(), n_chunks=5, checkpoint=save, quiet=True)
    assert saved == [1, 2] and exc.value.checkpointed == 2


def test_real_ctrl_c_whose_exception_is_swallowed_still_stops_the_run():
    """Found by hand on ``jaxdpi inhaler``: a SIGINT that lands in a garbage-collector
    callback (JAX registers one) raises KeyboardInterrupt there, where Python prints and
    drops it, and the run went on to its end. The loop remembers the signal and stops
    after the chunk it arrived in."""
    import os
    import signal

    saved = []

    def advance(s):
        if int(s["n"]) == 1:
            try:  # what a gc callback does with the exception
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):  # let the handler run here
                    pass
            except KeyboardInterrupt:
                pass
        return _add_one(s)

    with pytest.raises(Interrupted) as exc:
        drive(
            advance, _state(), n_chunks=5, checkpoint=lambda d, s, st: saved.append(d), quiet=True
        )
    assert saved == [1] and exc.value.checkpointed == 1 and exc.value.chunks_done == 1
