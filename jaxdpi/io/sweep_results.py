"""HDF5 results of parameter sweeps (:mod:`jaxdpi.sweep`), atomic and resumable.

Schema ``jaxdpi.sweep/2`` (one file, ``sweep.h5``). Every dataset has a ``units``
attribute ("1": dimensionless, a count or a flag) and an ``axes`` attribute naming its
dimensions, slowest first ("" for a scalar), written by :func:`jaxdpi.io.describe.dataset`::

    /                 attrs: schema, problem, jaxdpi_version, jax_version, device
                      ("<platform>/<kind>" of jax.devices()[0]), devices (JSON list of the
                      device kinds the batch was sharded over), created (UTC ISO),
                      config_toml (the whole resolved configuration), config_hash,
                      swept (JSON list of the axes that vary)
    /axes/<axis>      (<axis>,)  the values the axis takes over the sweep (sorted unique),
                      units as :data:`jaxdpi.sweep.AXES`; attrs help
    /points/          attrs attr_units: JSON {axis: units} of the point attributes
    /points/<name>/   one group per finished point, name p00000, p00001, ... in the
                      order of :func:`jaxdpi.sweep.expand_points`; attrs: every axis
                      value (SI, units in /points attr_units), label (list sweeps),
                      finished = 1
        <field>       one dataset per result (:data:`RESULT_FIELDS`, attrs units, axes,
                      meaning): scalars (axes ""), size_fraction (cluster_size,)

Every group of points is added in one atomic write (:func:`jaxdpi.io.atomic.atomic_h5`):
an interrupted sweep leaves the file as it was after the last finished group, and the
rerun skips the points it holds. A file of another configuration or schema is refused,
naming the keys that differ. A configuration that differs only by keys the schema gained
since the file was written (a new option, at its default) is refused too, unless the
caller accepts them (``jaxdpi sweep --accept-added-keys``): the file then records them
in its ``config_additions`` attribute (JSON list of {keys, accepted (UTC ISO),
finished_before}), so a reader knows which points ran with them.

Inside a group, the run resumes from the group's checkpoint (:meth:`SweepFile.checkpoint`,
``checkpoints/group_<k>.json`` beside the file, the runner's format,
:mod:`jaxdpi.io.checkpoint`); :meth:`SweepFile.write_points` removes it once the group's
points are in the file. ``jaxdpi.sweep/1`` files (units "" for dimensionless, no axes)
are still read by :func:`read_sweep`.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
from pathlib import Path

import h5py
import numpy as np

from jaxdpi.io import checkpoint as _checkpoint
from jaxdpi.io.atomic import atomic_h5, refuse_other_run
from jaxdpi.io.describe import dataset, provenance

SCHEMA = "jaxdpi.sweep/2"
READABLE = ("jaxdpi.sweep/1", SCHEMA)

# per-point result datasets: name -> (units, axes, meaning). A name not listed is
# refused, so no dataset reaches the file without its units.
RESULT_FIELDS = {
    "df": ("1", "", "dispersion fraction (primaries)"),
    "fpf": ("1", "", "fine particle fraction (primaries)"),
    "size_fraction": ("1", "cluster_size", "fraction of API released in clusters of k = 1..K API"),
    "settled": ("1", "", "stopping rule met (else max_time reached)"),
    "t_end": ("s", "", "simulated time at the end"),
    "steps": ("1", "", "DEM steps"),
    "n_sim": ("1", "", "simulated API per carrier"),
    "factor_used": ("1", "", "coarsening factor N used"),
    "n_api": ("1", "", "API primaries per carrier"),
    "dt": ("s", "", "DEM time step"),
    "cohesive_acceleration": ("m/s^2", "", "max carrier-API cohesive force per API mass"),
    "wall_time_s": (
        "s",
        "",
        "wall time of the point's group / points in it (compile included; a resumed group "
        "adds its impacts' time in earlier sessions)",
    ),
    "df_dose": ("1", "", "inhaler: DF of the whole dose, inside and out"),
    "fpf_dose": ("1", "", "inhaler: FPF of the whole dose"),
    "carrier_exited_fraction": ("1", "", "inhaler: fraction of carriers that left"),
    "api_exited_fraction": ("1", "", "inhaler: fraction of API primaries that left"),
}


def config_hash(config_toml: str) -> str:
    return hashlib.sha256(config_toml.encode()).hexdigest()


def _flat_toml(text: str) -> dict:
    import tomllib

    out = {}
    for section, keys in tomllib.loads(text).items():
        if isinstance(keys, dict):
            out.update({f"{section}.{k}": v for k, v in keys.items()})
        else:
            out[section] = keys
    return out


def config_changes(stored_toml: str, new_toml: str) -> tuple[list[str], list[str]]:
    """How a new resolved configuration differs from a stored one.

    Returns ``(added, changed)``: ``"section.key = value"`` for every key the new one sets
    and the stored one lacks (options added to the schema since), and ``"section.key:
    stored -> new"`` for every key whose value differs or that the new one lacks."""
    old, new = _flat_toml(stored_toml), _flat_toml(new_toml)
    added = [f"{k} = {new[k]!r}" for k in sorted(set(new) - set(old))]
    changed = [
        f"{k}: {old[k]!r} -> {new.get(k, '(absent)')!r}"
        for k in sorted(old)
        if k not in new or new[k] != old[k]
    ]
    return added, changed


def _axis_units(axis) -> str:
    return axis.unit or "1"  # AXES writes "" for counts (the CLI's convention)


def _result(group, name, value):
    if name not in RESULT_FIELDS:
        raise ValueError(
            f"sweep result {name!r} has no units: add it to "
            f"jaxdpi.io.sweep_results.RESULT_FIELDS (known: {', '.join(RESULT_FIELDS)})"
        )
    units, axes, meaning = RESULT_FIELDS[name]
    d = dataset(group, name, value, units, axes)
    d.attrs["meaning"] = meaning
    return d


class SweepFile:
    """The results file of one sweep configuration (TOML text) at ``path``."""

    def __init__(
        self, path, config_toml: str, problem: str, points=None, swept=(), accept_added_keys=False
    ):
        """Open (or create) ``path`` for the sweep whose resolved configuration is
        ``config_toml``.

        Raises:
            ValueError: the file holds another schema or another configuration (the
                message names the keys that differ), or one that differs only by added
                keys and ``accept_added_keys`` is False.
        """
        import jax

        from jaxdpi.sweep import AXES

        self.path = Path(path)
        self.hash = config_hash(config_toml)
        if self._accept_added(config_toml, accept_added_keys):
            return
        if refuse_other_run(self.path, SCHEMA, self.hash, "sweep configuration"):
            return

        def header(f):
            f.attrs["schema"] = SCHEMA
            f.attrs["problem"] = problem
            for key, value in provenance().items():
                f.attrs[key] = value
            f.attrs["devices"] = json.dumps(sorted({d.device_kind for d in jax.devices()}))
            f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            f.attrs["config_toml"] = config_toml
            f.attrs["config_hash"] = self.hash
            f.attrs["swept"] = json.dumps(list(swept))
            g = f.create_group("axes")
            for name, axis in AXES.items():
                if points and name in points[0]:
                    values = np.unique([p[name] for p in points])
                    d = dataset(g, name, values, _axis_units(axis), name)
                    d.attrs["help"] = axis.help
            pts = f.create_group("points")
            pts.attrs["attr_units"] = json.dumps({n: _axis_units(a) for n, a in AXES.items()})

        atomic_h5(self.path, header, copy=False)

    def _accept_added(self, config_toml: str, accept: bool) -> bool:
        """True if the file exists with this schema and a configuration that differs from
        ``config_toml`` only by added keys, accepted (and recorded); False if it is absent
        or identical (the ordinary checks follow). Raises ValueError otherwise."""
        if not self.path.exists():
            return False
        with h5py.File(self.path, "r") as f:
            if f.attrs.get("schema") != SCHEMA or f.attrs.get("config_hash") == self.hash:
                return False
            stored = str(f.attrs.get("config_toml", ""))
            history = json.loads(f.attrs.get("config_additions", "[]"))
        import tomllib

        try:
            added, changed = config_changes(stored, config_toml)
        except tomllib.TOMLDecodeError:  # not a resolved configuration: the plain refusal
            return False
        if changed:
            more = f"; and {len(changed) - 4} more" if len(changed) > 4 else ""
            shown = "; ".join(changed[:4]) + more
            raise ValueError(
                f"{self.path} holds results of a different sweep configuration ({shown}); "
                "choose another output folder (or delete the file) to start afresh"
            )
        if not accept:
            raise ValueError(
                f"{self.path} holds results of a different sweep configuration: it lacks "
                f"keys added since it was written ({'; '.join(added)}). If these defaults "
                "reproduce how its points ran, rerun with --accept-added-keys to continue "
                "(recorded in the file); otherwise choose another output folder"
            )
        if not any(entry["keys"] == added for entry in history):
            entry = {
                "keys": added,
                "accepted": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                "finished_before": len(self.finished()),
            }

            def record(f):
                f.attrs["config_additions"] = json.dumps(history + [entry])

            atomic_h5(self.path, record)
        return True

    def finished(self) -> set:
        """Names of the points already written."""
        with h5py.File(self.path, "r") as f:
            return {k for k, g in f["points"].items() if g.attrs.get("finished", 0) == 1}

    def checkpoint(self, group: int) -> Path:
        """The checkpoint header of group ``group`` (0-based) of this sweep."""
        return self.path.parent / "checkpoints" / f"group_{group + 1:03d}.json"

    def drop_checkpoint(self, group: int) -> None:
        """Remove group ``group``'s checkpoint (and the folder once empty); none is fine."""
        path = self.checkpoint(group)
        _checkpoint.remove(path)
        try:
            path.parent.rmdir()
        except OSError:  # absent, or other groups' checkpoints are still there
            pass

    def write_points(self, names, points, results, group: int | None = None) -> None:
        """Add finished points (one atomic write for all of them); then, if ``group`` is
        given, remove that group's checkpoint (its results are in the file now).

        Raises:
            ValueError for a result without units (nothing is written).
        """

        def write(f):
            pts = f["points"]
            for name, point, result in zip(names, points, results, strict=True):
                if name in pts:
                    del pts[name]
                g = pts.create_group(name)
                for k, v in point.items():
                    g.attrs[k] = v
                for k, v in result.items():
                    _result(g, k, v)
                g.attrs["finished"] = 1

        atomic_h5(self.path, write)
        if group is not None:
            self.drop_checkpoint(group)


def read_sweep(path) -> dict:
    """{'points': [axis dicts], 'results': [field dicts], 'names': [...], 'attrs': {...}}
    for the finished points of a sweep file, in point-name order."""
    out = {"points": [], "results": [], "names": []}
    with h5py.File(path, "r") as f:
        if f.attrs.get("schema") not in READABLE:
            raise ValueError(f"{path} is not a {SCHEMA} file")
        out["attrs"] = {k: f.attrs[k] for k in f.attrs}
        for name in sorted(f["points"]):
            g = f["points"][name]
            if g.attrs.get("finished", 0) != 1:
                continue
            out["names"].append(name)
            out["points"].append(
                {
                    k: (v.item() if hasattr(v, "item") else v)
                    for k, v in g.attrs.items()
                    if k != "finished"
                }
            )
            out["results"].append({k: g[k][()] for k in g})
    out["swept"] = json.loads(out["attrs"].get("swept", "[]"))
    return out
