"""One host loop for every kind of run: compiled chunks, then checks, outputs, checkpoint.

:func:`drive` advances a state chunk by chunk with a function the caller compiled
(``advance_chunk(state) -> state``: a ``lax`` loop of many steps, plus whatever host-side
bookkeeping the kind of run needs, such as DEM list rebuilds). Between two chunks, never
inside ``jit``, it runs, in this order:

1. ``check(state)``: raises (``FloatingPointError`` or any error with a message) on NaN,
   overflow or instability. A failed check stops the run before its state is written.
2. ``on_chunk(k, state)``: outputs of chunk ``k`` (0-based): snapshots, logs.
3. ``checkpoint(k + 1, state, stats)``: the checkpoint, written after the outputs, so a
   checkpoint only ever names outputs that are on disk.
4. the progress bar, whose rate and ETA leave out the first chunk of the session (it
   includes the compilation).

Ctrl-C (``KeyboardInterrupt``) during a chunk, a check, an output or between chunks ends
the loop with :class:`Interrupted` (a ``KeyboardInterrupt`` that knows the last chunk
checkpointed); a checkpoint being written when Ctrl-C arrives is finished first. The CLI
turns it into one line and exit status 130; the next run with ``--resume`` continues
from the checkpoint.

How a new kind of run plugs in (the coupled inhaler, a sweep, ...):

* write ``advance_chunk`` (jit-compiled once; a fixed number of steps per chunk, so the
  last chunk does not recompile) and, if needed, a ``check``;
* build the initial state, or on ``--resume`` a template of it (same structure and
  static sizes) and read the state with :class:`jaxdpi.runner.Checkpoint`;
* call ``drive(advance_chunk, state, n_chunks=..., start_chunk=chunks_done, check=...,
  on_chunk=..., checkpoint=ckpt.saver(...), label="inhaler")``;
* in the CLI module, let :class:`Interrupted` propagate: ``jaxdpi.cli.main`` prints it
  and exits 130. :func:`jaxdpi.runner.run_dem` (DEM) and ``jaxdpi.cli.gas`` (gas) are
  the two worked examples; :func:`jaxdpi.scenarios.impact.run_impact_members` drives a
  microscale impact batch with one chunk per stopping-rule check and host-side
  bookkeeping in its state (``until`` ends it once every member has settled).
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import jax

from jaxdpi.runner.progress import Progress


class Interrupted(KeyboardInterrupt):
    """Ctrl-C ended a run; ``chunks_done`` chunks ran, ``checkpointed`` were saved."""

    def __init__(self, label: str, chunks_done: int, n_chunks: int, checkpointed: int | None):
        self.label, self.chunks_done, self.n_chunks = label, chunks_done, n_chunks
        self.checkpointed = checkpointed
        saved = (
            "no checkpoint"
            if checkpointed is None
            else f"last checkpoint after chunk {checkpointed}/{n_chunks}"
        )
        self.detail = f"interrupted after {chunks_done}/{n_chunks} chunks, {saved}"
        super().__init__(f"{label or 'run'}: {self.detail}")


@dataclasses.dataclass
class RunStats:
    """Wall-clock record of a run, carried across resumes in the checkpoint.

    ``timed_chunks``/``timed_s``: the chunks whose time excludes compilation (every chunk
    but the first of each session) and their seconds. ``first_s``: the first chunk of
    the latest session (compilation included).
    """

    timed_chunks: int = 0
    timed_s: float = 0.0
    first_s: float = float("nan")
    chunks_run: int = 0  # in this session
    last_s: float = float("nan")  # the latest chunk

    def seconds_per_chunk(self) -> tuple[float, bool]:
        """(seconds per chunk, whether compilation is excluded)."""
        if self.timed_chunks:
            return self.timed_s / self.timed_chunks, True
        return self.first_s, False

    def to_dict(self) -> dict:
        return {"timed_chunks": self.timed_chunks, "timed_s": self.timed_s}

    @classmethod
    def from_dict(cls, d: dict | None) -> RunStats:
        d = d or {}
        return cls(int(d.get("timed_chunks", 0)), float(d.get("timed_s", 0.0)))


@contextlib.contextmanager
def _interrupt_deferred():
    """Hold SIGINT back while the block runs (a checkpoint being written is finished)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda *a: caught.append(a))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _interrupt_remembered(pending: list):
    """SIGINT raises ``KeyboardInterrupt`` as usual *and* is remembered in ``pending``.

    Python runs a signal handler wherever the interpreter is, and an exception raised
    inside a garbage-collector callback (JAX registers one) is printed and dropped:
    measured, a Ctrl-C that landed there was lost and the run went on to the end. The
    loop therefore also checks ``pending`` between chunks and raises then.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(*_):
        pending.append(True)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def drive(
    advance_chunk: Callable[[Any], Any],
    state,
    *,
    n_chunks: int,
    start_chunk: int = 0,
    check: Callable[[Any], None] | None = None,
    on_chunk: Callable[[int, Any], None] | None = None,
    checkpoint: Callable[[int, Any, RunStats], None] | None = None,
    progress: Progress | None = None,
    measure: Callable[[int, Any], float] | None = None,
    label: str = "",
    quiet: bool = False,
    stats: RunStats | None = None,
    until: Callable[[Any], bool] | None = None,
):
    """Advance ``state`` from chunk ``start_chunk`` to ``n_chunks``; returns the state.

    Args:
        advance_chunk: ``state -> state``, one chunk (compiled; may do host work).
        state: the state after ``start_chunk`` chunks (initial, or read from a checkpoint).
        n_chunks: chunks in the whole run. start_chunk: chunks already done.
        check: ``check(state)`` after every chunk; raises to stop the run.
        on_chunk: ``on_chunk(k, state)`` after chunk ``k`` (0-based) passed its check.
        checkpoint: ``checkpoint(chunks_done, state, stats)`` after the outputs.
        progress: a :class:`Progress` to update (default: a bar over chunks, none if
            ``quiet``). measure: ``measure(chunks_done, state)`` -> the bar's position
            (default: chunks done).
        label: names the run in the bar and in messages. quiet: no bar.
        stats: a :class:`RunStats` to fill in (pass the resumed one to carry timings).
        until: optional ``until(state) -> bool``: the run ends early (after the chunk's
            outputs and checkpoint) when it returns True, e.g. once the particles have
            left the device; it is also asked before the first chunk (a resumed run
            that had already finished does nothing).

    Raises:
        Interrupted: on Ctrl-C (the last checkpoint is intact).
        whatever ``check``, ``on_chunk`` or ``advance_chunk`` raise.
    """
    n_chunks, start_chunk = int(n_chunks), int(start_chunk)
    if not 0 <= start_chunk <= n_chunks:
        raise ValueError(f"start_chunk must be in [0, n_chunks={n_chunks}], got {start_chunk}")
    stats = RunStats() if stats is None else stats
    if measure is None:

        def measure(chunks, _state):
            return chunks

    if progress is None:
        progress = Progress(n_chunks, label, enabled=not quiet, unit="chunks", initial=start_chunk)
    done = start_chunk
    saved = start_chunk if checkpoint is not None and start_chunk > 0 else None
    pending = []  # Ctrl-C seen, even if its KeyboardInterrupt was swallowed somewhere
    with progress as bar, _interrupt_remembered(pending):
        try:
            for k in range(start_chunk, n_chunks):
                if until is not None and until(state):
                    break
                t0 = time.perf_counter()
                state = advance_chunk(state)
                jax.block_until_ready(state)
                elapsed = time.perf_counter() - t0
                stats.last_s = elapsed
                if stats.chunks_run == 0:
                    stats.first_s = elapsed
                else:
                    stats.timed_chunks += 1
                    stats.timed_s += elapsed
                stats.chunks_run += 1
                if pending:
                    raise KeyboardInterrupt
                if check is not None:
                    check(state)
                if on_chunk is not None:
                    on_chunk(k, state)
                if checkpoint is not None:
                    with _interrupt_deferred():
                        checkpoint(k + 1, state, stats)
                        saved = k + 1
                done = k + 1
                bar.update(measure(done, state))
                if pending:
                    raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            if isinstance(exc, Interrupted):
                raise
            bar.close(complete=False)
            raise Interrupted(label, done, n_chunks, saved) from None
    return state
