"""TOML configurations checked against a schema before anything is written.

A schema maps section -> key -> :class:`Key` (default, type, unit, allowed range, help).
:func:`resolve` merges a user's tables onto the defaults after :func:`check` has
refused, each with one message,

* an unknown section or key (naming it, listing the valid ones and suggesting the
  closest: ``[sweep] sped`` -> "did you mean 'speeds'?"),
* a value of the wrong type (naming the key, the expected type and the unit),
* a number outside the key's range, or a string that is not one of its choices.

Deeper checks (a coarsening factor that must divide ``n_api``) stay with the objects
that own them. :func:`to_toml` writes a full configuration with a comment per key (unit,
range, meaning), which is what ``jaxdpi <command> --print-config`` prints.

Types are Python annotations: ``float`` (ints accepted), ``int``, ``bool``, ``str``,
``list[float]``, ``tuple[float, float]`` (a list of that length), unions such as
``int | list[int]``, and ``float | None`` for a key whose default is "not set".
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration that does not fit its schema (the message names the key)."""


@dataclasses.dataclass(frozen=True)
class Key:
    """One configuration key.

    Args:
        default: the value when the key is absent (``None``: not set, the code decides).
        type: the expected type (see the module docstring).
        unit: SI unit shown in messages and comments ("" for none).
        help: one line saying what it is.
        gt, ge, lt, le: numeric bounds (each number, or each element of a list).
        choices: allowed strings (each string, or each element of a list).
    """

    default: Any
    type: Any
    unit: str = ""
    help: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple | None = None

    def range_text(self) -> str:
        parts = []
        if self.gt is not None:
            parts.append(f"> {self.gt:g}")
        if self.ge is not None:
            parts.append(f">= {self.ge:g}")
        if self.lt is not None:
            parts.append(f"< {self.lt:g}")
        if self.le is not None:
            parts.append(f"<= {self.le:g}")
        if self.choices:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        return " and ".join(parts)


Schema = dict[str, dict[str, Key]]


def _describe(t) -> str:
    if t is float:
        return "a number"
    if t is int:
        return "an integer"
    if t is bool:
        return "true or false"
    if t is str:
        return "a string"
    if t is type(None):
        return "unset"
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is list:
        inner = _describe(args[0])
        return "a list of " + inner.replace("a ", "", 1).replace("an ", "", 1) + "s"
    if origin is tuple:
        inner = _describe(args[0])
        return f"a list of {len(args)} " + inner.replace("a ", "", 1).replace("an ", "", 1) + "s"
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_describe(a) for a in args if a is not type(None))
    return str(t)


def _matches(value, t) -> bool:
    if t is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if t is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if t in (bool, str):
        return isinstance(value, t)
    if t is type(None):
        return value is None
    origin, args = typing.get_origin(t), typing.get_args(t)
    if origin is list:
        return isinstance(value, list) and all(_matches(v, args[0]) for v in value)
    if origin is tuple:
        return (
            isinstance(value, (list, tuple))
            and len(value) == len(args)
            and all(_matches(v, a) for v, a in zip(value, args))
        )
    if origin in (types.UnionType, typing.Union):
        return any(_matches(value, a) for a in args)
    raise TypeError(f"unsupported schema type {t!r}")


def _suggest(name: str, valid) -> str:
    close = difflib.get_close_matches(name, list(valid), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _scalars(value):
    return value if isinstance(value, (list, tuple)) else [value]


def _check_value(where: str, key: Key, value) -> None:
    unit = f" [{key.unit}]" if key.unit else ""
    if not _matches(value, key.type):
        raise ConfigError(
            f"{where}: expected {_describe(key.type)}{unit}, got {value!r} ({type(value).__name__})"
        )
    for v in _scalars(value):
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            bad = (
                not math.isfinite(v)
                or (key.gt is not None and not v > key.gt)
                or (key.ge is not None and not v >= key.ge)
                or (key.lt is not None and not v < key.lt)
                or (key.le is not None and not v <= key.le)
            )
            if bad:
                raise ConfigError(f"{where}: must be {key.range_text()}{unit}, got {value!r}")
        if key.choices and isinstance(v, str) and v not in key.choices:
            raise ConfigError(
                f"{where}: {v!r} is not one of {', '.join(repr(c) for c in key.choices)}"
                + _suggest(v, key.choices)
            )


def check(user: dict, schema: Schema, source: str = "configuration") -> None:
    """Raise :class:`ConfigError` for the first unknown section/key or bad value."""
    if not isinstance(user, dict):
        raise ConfigError(f"{source}: expected tables of keys")
    for section, table in user.items():
        if section not in schema:
            raise ConfigError(
                f"{source}: unknown section [{section}]; valid sections: "
                f"{', '.join(schema)}{_suggest(section, schema)}"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{section}] must be a table of keys")
        keys = schema[section]
        for name, value in table.items():
            if name not in keys:
                raise ConfigError(
                    f"{source}: unknown key {name!r} in [{section}]; valid keys: "
                    f"{', '.join(keys)}{_suggest(name, keys)}"
                )
            _check_value(f"{source}: [{section}] {name}", keys[name], value)


def defaults(schema: Schema) -> dict:
    """The schema's defaults (keys whose default is ``None`` are left out)."""
    return {
        s: {k: key.default for k, key in keys.items() if key.default is not None}
        for s, keys in schema.items()
    }


def resolve(user: dict, schema: Schema, base: dict | None = None, source="configuration"):
    """The full configuration: schema defaults, then ``base``, then the checked ``user``."""
    check(user, schema, source)
    if base is not None:
        check(base, schema, "built-in defaults")
    out = defaults(schema)
    for layer in (base or {}, user):
        for section, table in layer.items():
            out[section].update(copy.deepcopy(table))
    return out


def read_toml(path) -> dict:
    """The tables of a TOML file (ConfigError if missing or not TOML)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {str(path)!r} is a folder") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from None


def load(path, schema: Schema, base: dict | None = None) -> dict:
    """Read, check and resolve a TOML file (``path=None``: the defaults)."""
    user = {} if path is None else read_toml(path)
    return resolve(user, schema, base, source=str(path) if path is not None else "defaults")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def to_toml(cfg: dict, schema: Schema, comments: bool = True, title: str = "") -> str:
    """TOML text of ``cfg`` in schema order; with ``comments``, each key's unit, range
    and meaning, and unset keys as commented-out lines."""
    lines = [f"# {line}" for line in title.splitlines()] if title else []
    for section, keys in schema.items():
        if lines:
            lines.append("")
        lines.append(f"[{section}]")
        table = cfg.get(section, {})
        for name, key in keys.items():
            if comments:
                info = [key.help] if key.help else []
                if key.unit:
                    info.append(f"unit {key.unit}")
                if key.range_text():
                    info.append(key.range_text())
                if info:
                    lines.append("# " + "; ".join(info))
            if name in table and table[name] is not None:
                lines.append(f"{name} = {_toml_value(table[name])}")
            elif comments:
                lines.append(f"# {name} = ...  (not set; {_describe(key.type)})")
    return "\n".join(lines) + "\n"
