"""Configuration at the input boundary: schema, units, TOML, ``--set``.

A problem declares a *schema*: dotted key -> :class:`Key` (default, the key's
documented unit, its dimension, a one-line doc, allowed choices).  A config
is a nested ``dict`` as read from TOML.  Values may carry units as strings
(``"304 m/s"``); a plain number is in the key's documented unit.
:func:`resolve` validates a config against its schema and returns a flat
``dict`` of values in **internal units** (cm, g, µs, Mbar), raising
:class:`ConfigError` with a one-line message on anything wrong (unknown key,
wrong dimension, bad choice, negative where positive is required).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import os
import tomllib
from typing import Any

from . import units as U

__all__ = ["Key", "ConfigError", "defaults", "resolve", "resolve_key", "set_value", "parse_set", "to_toml", "flatten",
           "load_toml"]


class ConfigError(ValueError):
    """Invalid configuration (one-line message)."""


@dataclasses.dataclass(frozen=True)
class Key:
    default: Any
    unit: str = ""  # documented unit of a plain number ("" = dimensionless / not a quantity)
    dimension: str | None = None  # units.DIMENSIONS name; None for str/bool/int keys
    doc: str = ""
    choices: tuple | None = None
    positive: bool = False  # must be > 0
    nonnegative: bool = False
    kind: type = float


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, path + "."))
        else:
            out[path] = v
    return out


def _nest(flat: dict) -> dict:
    out: dict = {}
    for path, v in flat.items():
        node = out
        parts = path.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return out


def defaults(schema: dict) -> dict:
    """The default config (nested dict, values in documented units)."""
    return _nest({k: copy.deepcopy(key.default) for k, key in schema.items()})


def _unknown(path, schema):
    close = difflib.get_close_matches(path, list(schema), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else "; `jaxsph show PROBLEM` lists the keys"
    return ConfigError(f"unknown config key {path!r}{hint}")


def parse_set(item: str):
    """``"a.b=VALUE"`` -> ``("a.b", value)``; VALUE is a TOML literal or a bare string."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
    path, raw = item.split("=", 1)
    path, raw = path.strip(), raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _float_or(text: str, default: float = 0.0) -> float:
    try:
        return float(text)
    except ValueError:
        return default


def set_value(cfg: dict, schema: dict, path: str, value) -> dict:
    """Return a copy of ``cfg`` with ``path`` set (checked against the schema)."""
    if path not in schema and not path.startswith("gauges."):
        raise _unknown(path, schema)
    flat = flatten(cfg)
    flat[path] = value
    return _nest(flat)


def resolve_key(path, key: Key, value):
    """One value of ``key`` (at ``path``) in internal units, checked as :func:`resolve` checks it."""
    if key.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} = {value!r}: expected true or false")
        return value
    if key.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} = {value!r}: expected a string")
        if key.choices and value not in key.choices:
            raise ConfigError(f"{path} = {value!r}: expected one of {', '.join(map(str, key.choices))}")
        return value
    if key.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path} = {value!r}: expected an integer")
        out = value
    else:
        try:
            if isinstance(value, str) and _is_number(value):
                # a bare number in a string means the key's documented unit,
                # as a plain number does (not the internal unit)
                value = float(value)
            if isinstance(value, str) and value.split()[:1] and not math.isfinite(_float_or(value.split()[0])):
                raise ConfigError(f"{path} = {value!r}: not a finite number")
            if isinstance(value, str):
                out = U.parse_quantity(value, key.dimension or "dimensionless", key=path)
            else:
                plain = U.parse_quantity(value, "dimensionless", key=path)
                out = plain * (U.parse_unit(key.unit)[0] if key.unit else 1.0)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    if not math.isfinite(out):  # nan and inf, plain or inside a unit string ("nan m/s")
        raise ConfigError(f"{path} = {value!r}: not a finite number")
    if key.choices and out not in key.choices:
        raise ConfigError(f"{path} = {value!r}: expected one of {', '.join(map(str, key.choices))}")
    if key.positive and not out > 0:
        raise ConfigError(f"{path} = {value!r}: must be positive")
    if key.nonnegative and not out >= 0:
        raise ConfigError(f"{path} = {value!r}: must not be negative")
    return out


def resolve(cfg: dict, schema: dict) -> dict:
    """Validate ``cfg`` and return ``{path: value in internal units}``.

    Missing keys take their defaults; tables under ``gauges.`` are passed
    through (the problem validates them)."""
    flat = flatten(cfg)
    out = {}
    for path, v in flat.items():
        if path.startswith("gauges."):
            out[path] = v
            continue
        if path not in schema:
            raise _unknown(path, schema)
    for path, key in schema.items():
        out[path] = resolve_key(path, key, flat.get(path, key.default))
    return out


def load_toml(path: str) -> dict:
    """Read a config file; one-line :class:`ConfigError` for a missing,
    unreadable, binary, invalid or empty file (an empty file is refused
    rather than silently running every default)."""
    if not os.path.exists(path):
        raise ConfigError(f"config file {path!r} not found")
    if os.path.isdir(path):
        raise ConfigError(f"config file {path!r} is a directory")
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ConfigError(f"config file {path!r}: cannot read it ({e.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"config file {path!r} is not a text (UTF-8 TOML) file") from None
    if "\x00" in text:
        raise ConfigError(f"config file {path!r} is not a text (UTF-8 TOML) file")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from None
    if not raw:
        raise ConfigError(f"config file {path!r} is empty; write problem = \"NAME\" and the keys to change "
                          "(`jaxsph show PROBLEM` prints them all)")
    return raw


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def to_toml(cfg: dict, schema: dict, notes: dict | None = None) -> str:
    """TOML text of a config with every key's unit and doc as a comment
    (and ``notes[path]`` after it, where given)."""
    notes = notes or {}
    flat = flatten(cfg)
    sections: dict = {}
    for path, v in flat.items():
        sec, _, name = path.rpartition(".")
        sections.setdefault(sec, []).append((name, path, v))
    lines = []
    for sec in sections:
        if sec:
            lines.append(f"\n[{sec}]")
        for name, path, v in sections[sec]:
            key = schema.get(path)
            comment = ""
            if key is not None:
                unit = f"[{key.unit}] " if key.unit else ""
                ch = f" (one of: {', '.join(map(str, key.choices))})" if key.choices and key.kind is str else ""
                comment = f"  # {unit}{key.doc}{ch}"
            if path in notes:
                comment = (comment or "  #") + f" ({notes[path]})"
            lines.append(f"{name} = {_toml_value(v)}{comment}")
    return "\n".join(lines).lstrip("\n") + "\n"
