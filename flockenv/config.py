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
* :func:`yaml_load` -- the one YAML reader behind both: PyYAML's safe loader plus YAML
  1.2's spellings of floats (``1e-3``, ``1E5``, ``+2e3``, ``.5``), which PyYAML (YAML 1.1)
  reads as strings. They become floats wherever they appear (top level, sections, lists);
  quoted values (``"1e-3"``) stay strings. Malformed YAML raises :class:`ConfigError`
  with a one-line message naming the file (or the override) and the line.
* :class:`BoxSize` -- ``N`` and ``L`` of a config entry that holds a flock ``box``.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

#: YAML 1.2 (core schema) floats, plus YAML 1.1's sexagesimal and special values: a
#: mantissa with a dot or an exponent (``1e-3``, ``1E5``, ``+2e3``, ``.5``, ``5.``,
#: ``1_000.5``), ``.inf`` and ``.nan``. Integers (no dot, no exponent) do not match.
_FLOAT_RE = re.compile(
    r"""^(?:
        [-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
      | [-+]?(?:[0-9][0-9_]*)[eE][-+]?[0-9]+
      | [-+]?\.[0-9][0-9_]*(?:[eE][-+]?[0-9]+)?
      | [-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*
      | [-+]?\.(?:inf|Inf|INF)
      | \.(?:nan|NaN|NAN)
    )$""",
    re.VERBOSE,
)


class ConfigError(ValueError):
    """An invalid simulation or environment parameter (the message names the field)."""


class BoxSize:
    """Mixin: ``N`` and ``L`` of a (dataclass) size entry with ``box = (L1, L2, L3)``.

    Density 1 (lattice spacing 1), so ``N = L1 L2 L3``; ``L`` is the longest side (the
    flock's linear size, the ``L`` of ``xi / L``). Used by the size entries of the
    evaluation and frontier configs, which parse and label their sizes differently.
    """

    __slots__ = ()
    box: tuple[int, int, int]

    @property
    def N(self) -> int:  # noqa: N802 - the paper's symbol
        """Number of birds."""
        return self.box[0] * self.box[1] * self.box[2]

    @property
    def L(self) -> int:  # noqa: N802 - the paper's symbol
        """Longest side (the flock's linear size)."""
        return max(self.box)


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


@lru_cache(maxsize=1)
def _loader() -> type:
    """PyYAML's ``SafeLoader`` with YAML 1.2 floats (built once, on first use)."""
    import yaml

    class FlockenvLoader(yaml.SafeLoader):
        """``yaml.SafeLoader`` that also reads ``1e-3``, ``1E5``, ``+2e3``, ``.5`` as floats."""

    # add_implicit_resolver copies the inherited table first: SafeLoader is unchanged.
    # Appended after the int resolver, so plain integers stay ints.
    FlockenvLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789.")
    )
    return FlockenvLoader


def _yaml_error_line(exc: Exception) -> str:
    """One line from a PyYAML error: its problem and where (line, column)."""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
    context = getattr(exc, "context", None)
    return f"{context + ': ' if context else ''}{problem}{where}"


def yaml_load(text: str | Any, source: str = "<string>") -> Any:
    """Parse YAML text (or an open file) with YAML 1.2 floats (module docstring).

    Args:
        text: YAML text or a readable stream.
        source: what the text is, for error messages (a file path, an override).

    Returns:
        The parsed data (``None`` for empty text).

    Raises:
        ConfigError: malformed YAML (one line: ``source``, the problem, line and column).
    """
    import yaml

    try:
        return yaml.load(text, Loader=_loader())  # a SafeLoader subclass: safe
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: malformed YAML: {_yaml_error_line(exc)}") from exc


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must contain a mapping (numbers as in YAML 1.2: :func:`yaml_load`).

    Args:
        path: file path.

    Returns:
        The mapping (empty for an empty file).

    Raises:
        ConfigError: the file does not hold a mapping, or is not valid YAML.
        FileNotFoundError: no such file (``OSError`` for other read errors).
    """
    with open(path) as fh:
        data = yaml_load(fh, source=str(path))
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{path}: expected a YAML mapping of key: value, got {type(data).__name__}"
        )
    return dict(data)


def parse_overrides(overrides: Sequence[str] | Mapping[str, Any]) -> dict[str, Any]:
    """Parse ``key=value`` strings (values as YAML, floats as in YAML 1.2) into a dict.

    ``lr=3e-4`` gives the float ``0.0003``, ``name="1e-3"`` the string ``"1e-3"``.

    Args:
        overrides: strings like ``"T=0.02"`` or ``"box=[32,8,8]"``, or a mapping.

    Returns:
        A dict of parsed values.

    Raises:
        ConfigError: an item without ``=`` or with a malformed YAML value.
    """
    if isinstance(overrides, Mapping):
        return dict(overrides)
    out: dict[str, Any] = {}
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        out[key.strip()] = yaml_load(raw, source=f"override {item!r}")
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
    "yaml_load",
]
