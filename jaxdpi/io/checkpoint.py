"""Atomic checkpoints of simulation states, so long runs can be resumed.

A state (any pytree of arrays with static fields, e.g. :class:`jaxdpi.dem.DEMState`,
including neighbour lists whose capacities grew during the run) is written with its
structure, to a temporary file in the same folder, then renamed over the target: a
crash mid-write leaves the previous checkpoint intact. Files are Python pickles of
host (numpy) arrays: load only checkpoints you wrote yourself.
"""

from __future__ import annotations

import os
import pickle
import tempfile

import jax
import jax.numpy as jnp
import numpy as np

FORMAT = "jaxdpi-checkpoint-1"


def save_state(path, state, meta: dict | None = None) -> None:
    """Write ``state`` (and a small ``meta`` dict) to ``path`` atomically."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    host = jax.tree_util.tree_map(np.asarray, state)
    fd, tmp = tempfile.mkstemp(prefix=".ckpt-", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            pickle.dump(
                {"format": FORMAT, "meta": meta or {}, "state": host},
                fh,
                protocol=pickle.HIGHEST_PROTOCOL,
            )
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_state(path):
    """Read a checkpoint: returns (state with JAX arrays, meta dict)."""
    with open(os.fspath(path), "rb") as fh:
        try:
            blob = pickle.load(fh)
        except (pickle.UnpicklingError, EOFError, AttributeError, ValueError) as exc:
            raise ValueError(f"{path} is not a readable jaxdpi checkpoint: {exc}") from exc
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ValueError(f"{path} is not a jaxdpi checkpoint (format {FORMAT})")
    state = jax.tree_util.tree_map(jnp.asarray, blob["state"])
    return state, blob["meta"]
