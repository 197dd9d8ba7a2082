"""A batch split into parts that advance at once on host threads (CPU).

On the CPU one compiled program runs on one core (only the native kernels' first pass
is shared over XLA's thread pool), so a batch of small systems, packed or vmapped,
keeps one core busy however many there are. Its members are independent, so the batch
can be cut into T contiguous parts, each advanced by its own host thread through the
same chunk loop as the whole batch (:func:`jaxdpi.dem.chunks.chunk_loop`), and put back
together: JAX releases the GIL while a program runs, so the parts run on T cores.

What changes: each part rebuilds its lists when one of *its* members needs it (a
whole batch rebuilds when any member does), so list orders, hence force summation
orders, differ and trajectories agree to round-off, not bit for bit (as the packed and
vmapped layouts do). A part shorter than the others is padded with copies of its first
member, so that every part has one shape (one compiled program); the copies are
dropped. Parts whose lists grew to different sizes are resized to the largest and
rebuilt at their current positions before they are joined (contact histories are kept
by the rebuild).

``Simulation(batch_threads=...)``: an int (at most one part per member), or ``"auto"``
(default): on the CPU, one part more than the cores this process may use
(``os.sched_getaffinity``; one part on one core), at least :data:`MIN_MEMBERS` members
each; one part on other platforms (a GPU runs the whole
batch as one program) and for a batch sharded over several devices.
``$JAXDPI_BATCH_THREADS`` overrides ``"auto"``.

Reproducibility: with ``"auto"`` the number of parts follows the machine's cores, and
so, at round-off (amplified by the contact dynamics), do a batch's trajectories — an
agglomerate formation, hence an inhaler pile, too. The same machine gives the same
result every time; for the same result on machines with other core counts, fix
``batch_threads`` (or ``$JAXDPI_BATCH_THREADS``).
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

MIN_MEMBERS = 4  # members per part, at least: below this one part's overhead dominates


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_threads(value, name: str = "batch_threads"):
    """``value`` if it is ``"auto"`` or an int >= 1, else ValueError naming ``name``."""
    if value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be 'auto' or an integer >= 1, got {value!r}")
    return int(value)


def parts_for(requested, n_members: int, states) -> int:
    """How many parts a batch of ``n_members`` runs in (see the module docstring)."""
    if requested == "auto":
        env = os.environ.get("JAXDPI_BATCH_THREADS", "auto") or "auto"
        try:
            requested = check_threads(env if env == "auto" else int(env))
        except ValueError:
            raise ValueError(
                f"$JAXDPI_BATCH_THREADS must be 'auto' or an integer >= 1, got {env!r}"
            ) from None
    x = states.particles.x
    sharding = getattr(x, "sharding", None)
    devices = sharding.device_set if sharding is not None else set()
    if len(devices) > 1:
        return 1  # sharded: the devices already split the batch
    if requested != "auto":
        return max(1, min(int(requested), n_members))
    platform = next(iter(devices)).platform if devices else jax.default_backend()
    if platform != "cpu":
        return 1
    cores = usable_cores()
    # one part more than cores: while a part's thread is on the host (the rebuild
    # decision between compiled calls, a list build's sync) another part keeps the core
    # busy. Measured on 2 cores, 50 impacts: 2 parts 82k, 3 parts 100k member-steps/s
    # (benchmarks/PROFILE_NOTES.md, eighteenth session)
    wanted = cores + 1 if cores > 1 else 1
    return max(1, min(wanted, n_members // MIN_MEMBERS))


def _take(tree, b: int, idx):
    """Members ``idx`` of every batched leaf (leading axis ``b``) of ``tree``."""

    def take(a):
        if hasattr(a, "ndim") and a.ndim > 0 and a.shape[0] == b:
            return a[idx]
        return a

    return jax.tree_util.tree_map(take, tree)


def split(states, params_batch, n_parts: int):
    """``[(states, params, n_real)]``: ``n_parts`` contiguous parts of equal size (the
    last padded with copies of its first member; ``n_real`` members are real)."""
    b = int(np.asarray(states.step).shape[0])
    size = -(-b // n_parts)
    out = []
    for start in range(0, b, size):
        real = np.arange(start, min(start + size, b))
        idx = np.concatenate([real, np.full(size - real.size, real[0])])
        idx = jnp.asarray(idx)
        out.append((_take(states, b, idx), _take(params_batch, b, idx), int(real.size)))
    return out


def join(parts, sim):
    """One stacked batch from advanced parts ``[(states, n_real)]`` (padding dropped);
    lists of different sizes are resized to the largest and rebuilt first."""
    from jaxdpi.dem.neighbors.shapes import list_sizes, with_list_sizes

    sizes = [list_sizes(s) for s, _ in parts]
    if any(s != sizes[0] for s in sizes[1:]):
        largest = {
            "pair_lists": [
                [max(s["pair_lists"][k][c] for s in sizes) for c in (0, 1)]
                for k in range(len(sizes[0]["pair_lists"]))
            ],
            "wall_lists": [
                max(s["wall_lists"][k] for s in sizes) for k in range(len(sizes[0]["wall_lists"]))
            ],
        }
        parts = [
            (sim.rebuild(with_list_sizes(s, largest, batched=True), batched=True), n)
            for s, n in parts
        ]
    trimmed = []
    for s, n in parts:
        b = int(np.asarray(s.step).shape[0])
        trimmed.append(_take(s, b, slice(0, n)))
    return jax.tree_util.tree_map(
        lambda *a: jnp.concatenate(a) if hasattr(a[0], "ndim") and a[0].ndim > 0 else a[0],
        *trimmed,
    )
