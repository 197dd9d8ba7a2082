"""A run's checkpoint as :func:`jaxdpi.runner.drive` uses it: save hook, checks, resume."""

from __future__ import annotations

import os
from collections.abc import Callable

from jaxdpi.io import checkpoint as ckpt
from jaxdpi.runner.loop import RunStats


class Checkpoint:
    """The checkpoint of one run: ``path`` (its JSON header), run ``kind`` and ``settings``.

    Args:
        path: the header file (e.g. ``OUT/checkpoint.json``).
        kind: the run kind written into the header and checked on resume.
        settings: the settings a resume must repeat (JSON-able; hashed into the header).
        skeleton: optional ``skeleton(state) -> dict`` of static sizes the template for
            :meth:`load` needs (e.g. neighbour-list capacities that grow during a run).
        extra: optional ``extra() -> dict`` of more progress to record at every save
            (outputs written so far, ...).

    Used as ``drive(..., checkpoint=ck)``: calling ``ck(chunks_done, state, stats)``
    writes the checkpoint with ``progress = {"chunks_done", "stats", **extra()}``.
    """

    def __init__(
        self,
        path,
        *,
        kind: str,
        settings: dict,
        skeleton: Callable[[object], dict] | None = None,
        extra: Callable[[], dict] | None = None,
    ):
        self.path = os.fspath(path)
        self.kind = kind
        self.settings = settings
        self.skeleton = skeleton
        self.extra = extra

    def exists(self) -> bool:
        return os.path.exists(self.path)

    def remove(self) -> None:
        """Remove the checkpoint (header, then leaves), e.g. once the run's result is
        stored; a missing checkpoint is no error."""
        ckpt.remove(self.path)

    def header(self) -> dict:
        """The checked header (raises :class:`jaxdpi.io.checkpoint.SettingsDiffer` if the
        saved run had other settings, ``CheckpointError`` for anything unreadable)."""
        return ckpt.read_header(self.path, kind=self.kind, settings=self.settings)

    def load(self, like):
        """``(state, chunks_done, stats, progress)`` from the checkpoint; ``like`` is the
        template (or ``like(header) -> template``), see :func:`jaxdpi.io.checkpoint.load`."""
        state, header = ckpt.load(self.path, like, kind=self.kind, settings=self.settings)
        progress = header["progress"]
        return (
            state,
            int(progress["chunks_done"]),
            RunStats.from_dict(progress.get("stats")),
            progress,
        )

    def __call__(self, chunks_done: int, state, stats: RunStats | None = None) -> None:
        progress = {"chunks_done": int(chunks_done)}
        if stats is not None:
            progress["stats"] = stats.to_dict()
        if self.extra is not None:
            progress.update(self.extra())
        ckpt.save(
            self.path,
            state,
            kind=self.kind,
            settings=self.settings,
            progress=progress,
            skeleton=None if self.skeleton is None else self.skeleton(state),
        )


def earlier_wall_s(path, kind: str) -> float | None:
    """Wall seconds a run spent in earlier sessions, up to its last checkpoint (the
    ``wall_s`` its saver recorded in the header's progress; 0 if it recorded none).

    None if there is no checkpoint at ``path`` or it is not a readable ``kind`` header:
    a damaged one is left for the run itself to refuse, with its own message."""
    if not os.path.exists(path):
        return None
    try:
        header = ckpt.read_header(path, kind=kind)
    except ckpt.CheckpointError:
        return None
    return float(header.get("progress", {}).get("wall_s", 0.0))
