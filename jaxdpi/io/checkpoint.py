"""Checkpoints that execute nothing when read: a JSON header and a file of array leaves.

A checkpoint is two files in one folder::

    checkpoint.json            the header (the commit point; small, human-readable)
    checkpoint.<digest>.eqx    the leaves, written by ``equinox.tree_serialise_leaves``
                               (``numpy.save`` records, ``allow_pickle=False`` on reading)

The header (format version 2)::

    {"format": "jaxdpi-checkpoint", "format_version": 2,
     "jaxdpi_version": "0.1.0", "jax_version": "0.10.1",
     "kind": "gas",                       # which run wrote it (gas, dem, inhaler, ...)
     "config_hash": "sha256:...",         # of the canonical JSON of ``settings``
     "settings": {...},                   # the run settings a resume must repeat
     "progress": {...},                   # chunks done, timings, outputs written, ...
     "skeleton": {...},                   # static sizes the template needs (e.g. list capacities)
     "leaves": {"file": "checkpoint.<digest>.eqx", "sha256": "...", "bytes": 1234,
                "signature": [[shape, dtype], ...]},
     "written": "2026-12-14T10:00:00+00:00"}

Reading never unpickles: :func:`read_header` parses and checks the JSON (format, version,
kind, settings) *before* the leaves are touched; :func:`load` then checks the leaves'
SHA-256 and their shapes and dtypes against a ``like`` template that the caller rebuilds
from its own configuration (the pytree structure, static fields included, never comes
from the file), and only then deserialises. Pickle checkpoints of jaxdpi 0.1 are refused
with a message.

Writing is atomic: the leaves go to a new, content-named file (temporary name, fsync,
rename), then the header is replaced by ``os.replace`` (the commit), then leaves files
that no header names any more are removed. A crash or Ctrl-C at any point leaves the
previous checkpoint readable.
"""

from __future__ import annotations

import datetime
import hashlib
import io
import json
import os
import re
import tempfile

import equinox as eqx
import jax
import numpy as np

FORMAT = "jaxdpi-checkpoint"
FORMAT_VERSION = 2
_MAX_HEADER_BYTES = 4 << 20  # a header is a few kB; refuse to parse anything huge
_LEAVES_NAME = re.compile(r"^[A-Za-z0-9_.-]+\.[0-9a-f]{16}\.eqx$")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (unreadable, other format, other run)."""


def config_hash(settings: dict) -> str:
    """``"sha256:<hex>"`` of the canonical JSON of ``settings`` (sorted keys)."""
    text = json.dumps(_jsonable(settings), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def signature(tree) -> list:
    """``[[shape, dtype], ...]`` of the array leaves of ``tree`` (JSON-ready)."""
    out = []
    for x in jax.tree_util.tree_leaves(tree):
        a = x if hasattr(x, "dtype") else np.asarray(x)
        out.append([list(a.shape), str(a.dtype)])
    return out


def _jsonable(x):
    """``x`` with tuples as lists and numpy scalars as Python numbers (for JSON)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def _versions() -> dict:
    import jaxdpi

    return {"jaxdpi_version": jaxdpi.__version__, "jax_version": jax.__version__}


def _leaves_name(path: str, digest: str) -> str:
    stem = os.path.splitext(os.path.basename(path))[0]
    return f"{stem}.{digest[:16]}.eqx"


def _write_atomic(path: str, data: bytes) -> None:
    folder = os.path.dirname(path)
    fd, tmp = tempfile.mkstemp(prefix=".ckpt-", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(
    path,
    state,
    *,
    kind: str,
    settings: dict,
    progress: dict | None = None,
    skeleton: dict | None = None,
) -> dict:
    """Write ``state`` (a pytree of arrays) as a checkpoint whose header is ``path``.

    Args:
        path: the header file, e.g. ``run/checkpoint.json``; the leaves go next to it.
        state: any pytree of arrays (an ``eqx.Module`` state with static fields).
        kind: the run kind (``"gas"``, ``"dem"``, ...), checked on reading.
        settings: the run settings (JSON-able) a resume must repeat; hashed into
            ``config_hash``.
        progress: JSON-able record of where the run is (chunks done, outputs written).
        skeleton: JSON-able static sizes the reader needs to rebuild the template
            (e.g. neighbour-list capacities that grew during the run).

    Returns:
        The header that was written.
    """
    path = os.path.abspath(os.fspath(path))
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    buf = io.BytesIO()
    eqx.tree_serialise_leaves(buf, state)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest()
    name = _leaves_name(path, digest)
    header = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        **_versions(),
        "kind": kind,
        "config_hash": config_hash(settings),
        "settings": _jsonable(settings),
        "progress": _jsonable(progress or {}),
        "skeleton": _jsonable(skeleton or {}),
        "leaves": {
            "file": name,
            "sha256": digest,
            "bytes": len(data),
            "signature": signature(state),
        },
        "written": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    text = json.dumps(header, indent=1, allow_nan=True).encode()
    _write_atomic(os.path.join(folder, name), data)
    _write_atomic(path, text)  # the commit
    stem = os.path.splitext(os.path.basename(path))[0]
    for other in os.listdir(folder):
        if other != name and other.startswith(stem + ".") and _LEAVES_NAME.match(other):
            try:
                os.unlink(os.path.join(folder, other))
            except FileNotFoundError:
                pass
    return header


def remove(path) -> None:
    """Remove the checkpoint whose header is ``path``: the header first (so no header
    ever names missing leaves), then its leaves files. Nothing there is not an error."""
    path = os.path.abspath(os.fspath(path))
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    folder = os.path.dirname(path)
    stem = os.path.splitext(os.path.basename(path))[0]
    for other in os.listdir(folder) if os.path.isdir(folder) else ():
        if other.startswith(stem + ".") and _LEAVES_NAME.match(other):
            try:
                os.unlink(os.path.join(folder, other))
            except FileNotFoundError:
                pass


def _refuse_pickle(path: str, head: bytes) -> None:
    if head[:1] == b"\x80" or path.endswith(".pkl"):
        raise CheckpointError(
            f"{path} is a pickle checkpoint of jaxdpi 0.1; pickles can run code when read, so "
            "they are no longer loaded: start the run again in a new folder"
        )


def read_header(path, *, kind: str | None = None, settings: dict | None = None) -> dict:
    """Parse and check a checkpoint header; the leaves are not read.

    Args:
        path: the header file.
        kind: if given, the header must be of this run kind.
        settings: if given, the header's ``config_hash`` must be this settings' hash;
            otherwise a :class:`SettingsDiffer` names the keys that differ.

    Raises:
        CheckpointError: not a jaxdpi checkpoint of this format (pickles included),
            another kind of run, or (``SettingsDiffer``) other settings.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            text = fh.read(_MAX_HEADER_BYTES + 1)
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc.strerror}") from None
    _refuse_pickle(path, text)
    if len(text) > _MAX_HEADER_BYTES:
        raise CheckpointError(f"{path} is not a jaxdpi checkpoint header (too large)")
    try:
        header = json.loads(text.decode())
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise CheckpointError(f"{path} is not a jaxdpi checkpoint header (not JSON)") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a jaxdpi checkpoint header")
    if header.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format version {header.get('format_version')!r}; this "
            f"jaxdpi ({_versions()['jaxdpi_version']}) reads version {FORMAT_VERSION}"
        )
    leaves = header.get("leaves")
    if not isinstance(leaves, dict) or not _LEAVES_NAME.match(str(leaves.get("file", ""))):
        raise CheckpointError(f"{path}: the header names no valid leaves file")
    if kind is not None and header.get("kind") != kind:
        raise CheckpointError(
            f"{path} was written by a {header.get('kind')!r} run, not a {kind!r} run"
        )
    if settings is not None and header.get("config_hash") != config_hash(settings):
        raise SettingsDiffer(path, header.get("settings", {}), _jsonable(settings))
    return header


class SettingsDiffer(CheckpointError):
    """The checkpoint belongs to a run with other settings; ``.differ`` lists them as
    ``{key: (wanted, saved)}``."""

    def __init__(self, path, saved: dict, wanted: dict):
        keys = sorted(set(saved) | set(wanted))
        self.differ = {
            k: (wanted.get(k), saved.get(k)) for k in keys if saved.get(k) != wanted.get(k)
        }
        text = ", ".join(f"{k} = {w!r} (run: {s!r})" for k, (w, s) in self.differ.items())
        super().__init__(f"{path} belongs to a run with other settings: {text}")


def load(path, like, *, kind: str | None = None, settings: dict | None = None):
    """Read a checkpoint into the structure of ``like``.

    Args:
        path: the header file.
        like: the template pytree (same structure and static fields as the saved
            state, any leaf values; ``jax.ShapeDtypeStruct`` leaves are fine), or a
            function ``like(header) -> template`` for templates whose static sizes are
            recorded in ``header["skeleton"]``.
        kind, settings: checked as in :func:`read_header` before anything else is read.

    Returns:
        ``(state, header)``.

    Raises:
        CheckpointError: header checks fail, the leaves file is missing or altered, or
            the template's shapes and dtypes differ from the saved ones.
    """
    path = os.fspath(path)
    header = read_header(path, kind=kind, settings=settings)
    template = like(header) if callable(like) else like
    leaves = header["leaves"]
    if signature(template) != leaves.get("signature"):
        raise CheckpointError(
            f"{path} does not fit this run: its arrays' shapes/dtypes differ from the "
            "template built from the configuration"
        )
    file = os.path.join(os.path.dirname(os.path.abspath(path)), leaves["file"])
    try:
        with open(file, "rb") as fh:
            data = fh.read(int(leaves.get("bytes", 0)) + 1)
    except OSError as exc:
        raise CheckpointError(f"cannot read the leaves of {path}: {exc.strerror}") from None
    if hashlib.sha256(data).hexdigest() != leaves.get("sha256"):
        raise CheckpointError(f"{file} does not match its header {path} (altered or truncated)")
    state = eqx.tree_deserialise_leaves(io.BytesIO(data), template)
    if signature(state) != leaves["signature"]:  # the file agrees with its own header
        raise CheckpointError(f"{file}: leaves do not match the shapes in {path}")
    return state, header
