"""Configuration plumbing shared by every layer: the error type, YAML files and overrides.

This module sits at the bottom of the import graph (standard library only at import
time; PyYAML is imported when a file or an override is parsed), so the numba core
(:mod:`flockenv.sim`), the env and the scripts above it all report bad input the same
way:

* :class:`ConfigError` -- an invalid parameter; the message names the field and the fix.
* :func:`dataclass_from_dict` -- a frozen config dataclass from a mapping; unknown keys
  raise, and YAML's spellings of numbers are accepted (PyYAML 1.1 reads ``1e-3`` as a
  string).
* :func:`load_yaml_mapping`, :func:`parse_overrides`, :func:`apply_overrides` -- YAML
  files and the command lines' ``key=value`` overrides (dotted keys reach sections).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """An invalid simulation or environment parameter (the message names the field)."""


def field_names(cls: type) -> set[str]:
    """Names of the fields of a config dataclass."""
    return {f.name for f in dataclasses.fields(cls)}


def dataclass_from_dict(cls: type, data: Mapping[str, Any]) -> Any:
    """Instantiate a frozen config dataclass from a mapping, rejecting unknown keys.

    Floats written as YAML strings (``1e-3``) and ints given for float fields are
    converted; everything else is passed as is and checked by the class.

    Raises:
        ConfigError: an unknown key (the message lists the valid ones), or a float
            field given a string that is not a number.
    """
    known = field_names(cls)
    extra = sorted(k for k in data if k not in known)
    if extra:
        raise ConfigError(f"unknown config key(s) {extra}; valid keys: {sorted(known)}")
    kwargs = {
        f.name: _coerce(f.name, data[f.name], f.default)
        for f in dataclasses.fields(cls)
        if f.name in data
    }
    return cls(**kwargs)


def _coerce(name: str, value: Any, default: Any) -> Any:
    """Accept YAML's spellings (``1e-3`` read as a string, ints for floats)."""
    if isinstance(default, float) and isinstance(value, str):
        try:
            return float(value)
        except ValueError as exc:
            raise ConfigError(f"{name}={value!r}: must be a number") from exc
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must contain a mapping.

    Args:
        path: file path.

    Returns:
        The mapping (empty for an empty file).

    Raises:
        ConfigError: the file does not hold a mapping.
    """
    import yaml

    with open(path) as fh:
        data = yaml.safe_load(fh)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{path}: expected a YAML mapping of key: value, got {type(data).__name__}"
        )
    return dict(data)


def parse_overrides(overrides: Sequence[str] | Mapping[str, Any]) -> dict[str, Any]:
    """Parse ``key=value`` strings (values as YAML scalars) into a dict.

    Args:
        overrides: strings like ``"T=0.02"`` or ``"box=[32,8,8]"``, or a mapping.

    Returns:
        A dict of parsed values.

    Raises:
        ConfigError: an item without ``=``.
    """
    import yaml

    if isinstance(overrides, Mapping):
        return dict(overrides)
    out: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(raw)
    return out


def apply_overrides(
    data: dict[str, Any], overrides: Sequence[str] | Mapping[str, Any]
) -> dict[str, Any]:
    """Apply ``key=value`` overrides to a config mapping in place; dotted keys reach sections.

    ``"env.T=0.02"`` sets ``data["env"]["T"]`` (creating the section if missing).

    Args:
        data: the mapping read from YAML.
        overrides: ``key=value`` strings (values parsed as YAML) or a mapping.

    Returns:
        ``data``.

    Raises:
        ConfigError: a malformed override, or a dotted key through a non-section value.
    """
    for key, value in parse_overrides(overrides).items():
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {key}: {p!r} is not a section")
        node[parts[-1]] = value
    return data


__all__ = [
    "ConfigError",
    "apply_overrides",
    "dataclass_from_dict",
    "field_names",
    "load_yaml_mapping",
    "parse_overrides",
]
