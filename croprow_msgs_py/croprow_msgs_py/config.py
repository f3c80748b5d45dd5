"""One mechanism from a parameter dataclass to ROS parameters, CLI flags and scenario keys (no ROS).

A parameter dataclass declares each field with :func:`setting` (default, one-line doc, optional
numeric range, whether a running node may change it). Everything else is derived from it:
``croprow_msgs_py.params`` declares the fields as ROS parameters and applies live updates,
:func:`add_flags`/:func:`from_flags` make ``--prefix-name`` flags, and :func:`build` turns a
mapping (a scenario section, parameter values) into a validated instance. The dataclass's own
``__post_init__`` stays the one place that says which values are valid.
"""
from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError


def read_mapping(path: str | Path, folder: Path, what: str, keys: str,
                 error: type[ConfigError] = ConfigError) -> tuple[Path, dict]:
    """A YAML file's top-level mapping: ``path``, or where it does not exist, ``folder/PATH.yaml`` (a shipped
    file by bare name). ``what`` names the file in errors ("scenario file"); ``keys`` the expected sections."""
    import yaml

    p = Path(path)
    if not p.exists() and (folder / f"{p}.yaml").exists():
        p = folder / f"{p}.yaml"
    if not p.is_file():
        raise error(f"{what} not found: {path}")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise error(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise error(f"{p}: expected a mapping ({keys})")
    return p, data


def setting(default: Any, doc: str, low: float | None = None, high: float | None = None, live: bool = True):
    """A dataclass field with its description; ``live=False``: fixed once a node has started."""
    return dataclasses.field(default=default, metadata={"doc": doc, "low": low, "high": high, "live": live})


@dataclass(frozen=True)
class Setting:
    """What a node, a CLI and a scenario file need to know about one field."""

    name: str
    default: Any
    doc: str
    low: float | None = None
    high: float | None = None
    live: bool = True


def describe(cls) -> list[Setting]:
    """The settings of a parameter dataclass, in declaration order."""
    out = []
    for f in dataclasses.fields(cls):
        m = f.metadata
        out.append(Setting(f.name, f.default, m.get("doc", ""), m.get("low"), m.get("high"), m.get("live", True)))
    return out


def renamed(cls) -> dict[str, str]:
    """A parameter dataclass's earlier field names → their names now (its ``RENAMED`` class variable): a
    value given by an old name is refused with the new one, never dropped in silence."""
    return dict(getattr(cls, "RENAMED", {}))


def refuse_renamed(cls, names, where: str = "", key_prefix: str = "") -> None:
    """ConfigError naming each of ``names`` that is an earlier name of a field of ``cls`` and its name now."""
    moved = renamed(cls)
    old = [n for n in names if n in moved]
    if old:
        prefix = f"{where}: " if where else ""
        raise ConfigError(prefix + "; ".join(f"{key_prefix}{n} is now {key_prefix}{moved[n]} (units in the name)"
                                             for n in old))


def coerce(default: Any, value: Any, name: str) -> Any:
    """``value`` as the type of ``default`` (bool, int, float, str, tuple of floats or of strings); ConfigError
    else."""
    try:
        if isinstance(default, bool):
            if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no", "on", "off"):
                return value.lower() in ("true", "1", "yes", "on")
            if not isinstance(value, bool):
                raise TypeError("expected true/false")
            return value
        if isinstance(default, int):
            if isinstance(value, bool):
                raise TypeError("expected an integer")
            number = float(value) if isinstance(value, str) else value
            if int(number) != number:
                raise TypeError("expected an integer")
            return int(number)
        if isinstance(default, float):
            if isinstance(value, bool):
                raise TypeError("expected a number")
            return float(value)
        if isinstance(default, tuple) and default and all(isinstance(v, str) for v in default):
            # a string array (node names): any length, strings only
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                raise TypeError("expected a list of strings")
            return tuple(value)
        if isinstance(default, tuple):
            if isinstance(value, str) or len(value) != len(default):
                raise TypeError(f"expected {len(default)} numbers")
            return tuple(float(v) for v in value)
        if isinstance(default, str):
            if not isinstance(value, str):
                raise TypeError("expected a string")
            return value
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{name}: {exc} (got {value!r})") from None
    return value


def build(cls, values: dict[str, Any], where: str = "", base=None, key_prefix: str = ""):
    """An instance of ``cls`` from ``values`` over ``base`` (default: the defaults); unknown keys,
    wrong types and values the dataclass rejects raise ConfigError naming ``where`` and the key
    (as ``key_prefix`` + name, e.g. ``field.row_spacing``)."""
    prefix = f"{where}: " if where else ""
    known = {s.name: s for s in describe(cls)}
    unknown = sorted(set(values) - set(known))
    refuse_renamed(cls, unknown, where, key_prefix)
    if unknown:
        raise ConfigError(f"{prefix}unknown key(s) {', '.join(key_prefix + k for k in unknown)} "
                          f"(known: {', '.join(known)})")
    typed = {k: coerce(known[k].default, v, f"{prefix}{key_prefix}{k}") for k, v in values.items()}
    try:
        return dataclasses.replace(base, **typed) if base is not None else cls(**typed)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix}{exc}") from None


def _flag(prefix: str, name: str) -> str:
    return f"--{prefix}-{name}".replace("_", "-")


def add_flags(parser: argparse.ArgumentParser, cls, prefix: str, title: str) -> None:
    """One ``--PREFIX-NAME`` flag per field (parsed as text; validated by :func:`from_flags`)."""
    group = parser.add_argument_group(title)
    for s in describe(cls):
        shown = f"{s.default:.4g}" if isinstance(s.default, float) else str(s.default)
        group.add_argument(_flag(prefix, s.name), dest=f"{prefix}_{s.name}", default=None,
                           metavar="BOOL" if isinstance(s.default, bool) else "VALUE",
                           help=f"{s.doc} (default {shown})")


def from_flags(args: argparse.Namespace, cls, prefix: str):
    """The dataclass with the flags the user gave applied over the defaults (ConfigError when invalid)."""
    given = {s.name: getattr(args, f"{prefix}_{s.name}") for s in describe(cls)
             if getattr(args, f"{prefix}_{s.name}", None) is not None}
    return build(cls, given, where=f"--{prefix}-* flags")
