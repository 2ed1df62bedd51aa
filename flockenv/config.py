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
* :func:`load_dataclass_config` -- the one loader of the workflows' configs (train,
  search, analyze, frontier, evaluate): a YAML file plus overrides into a config class.
* :func:`yaml_load` -- the one YAML reader behind both: PyYAML's safe loader plus YAML
  1.2's spellings of floats (``1e-3``, ``1E5``, ``+2e3``, ``.5``), which PyYAML (YAML 1.1)
  reads as strings. They become floats wherever they appear (top level, sections, lists);
  quoted values (``"1e-3"``) stay strings. Malformed YAML raises :class:`ConfigError`
  with a one-line message naming the file (or the override) and the line.
* :class:`BoxSize` -- ``N`` and ``L`` of a config entry that holds a flock ``box``.
* :func:`resolve_config` -- a config path as the docs write it (``configs/eval/flock_v1.yaml``):
  the file relative to the working directory if there is one, else the copy shipped inside
  the installed package (:data:`SHIPPED_CONFIGS_PACKAGE`, the repo's ``configs/``).
* :func:`add_deprecated_aliases` -- the commands' flags, one spelling per concept (below).

Every ``flockenv`` command spells a concept the same way:

==================  ==============================================  =========================
flag                meaning                                         deprecated spelling
==================  ==============================================  =========================
``--out``           the output file or folder                       ``--output``
``--restart``       start again, ignoring checkpoints / finished    ``--no-resume``
                    work
``--threads``       numba threads per run (per worker)              ``--threads-per-worker``
``--no-cache``      do not read the snapshot cache                  (unchanged)
``--overwrite``     recompute a finished output                     (unchanged)
==================  ==============================================  =========================

:func:`add_deprecated_alias` keeps an old spelling working for one release: it sets the
new flag's value and says once per process, on stderr, ``flockenv <cmd>: --output is
deprecated, use --out`` (and issues a :class:`DeprecationWarning` for programs and tests).
"""

from __future__ import annotations

import argparse
import dataclasses
import errno
import os
import re
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeVar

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


#: The resource package that holds the repo's top-level ``configs/`` folder in an install
#: (``pyproject.toml`` maps ``configs/`` onto it; no file is moved).
SHIPPED_CONFIGS_PACKAGE = "flockenv.configs"


def shipped_configs_dirs() -> list[Path]:
    """The folders that hold the configs shipped with flockenv (the repo's ``configs/``).

    The installed resource package :data:`SHIPPED_CONFIGS_PACKAGE` (a wheel install:
    ``site-packages/flockenv/configs``; an editable install: the checkout's ``configs/``),
    then the source checkout's ``configs/`` (an editable install made before the configs
    were packaged, or ``PYTHONPATH=.``). Only folders that exist are listed.
    """
    import importlib.util

    dirs: list[Path] = []
    try:
        spec = importlib.util.find_spec(SHIPPED_CONFIGS_PACKAGE)
    except (ImportError, ValueError):  # pragma: no cover - a broken install
        spec = None
    if spec is not None and spec.submodule_search_locations:
        dirs.extend(Path(p) for p in spec.submodule_search_locations)
    checkout = Path(__file__).resolve().parents[1]
    if (checkout / "pyproject.toml").is_file():  # a source checkout, not site-packages
        dirs.append(checkout / "configs")
    out: list[Path] = []
    for d in dirs:
        if d.is_dir() and all(d.resolve() != o.resolve() for o in out):
            out.append(d)
    return out


#: Configs that left ``configs/`` (issue #28, "studies carry their own configs"): a study's
#: record is in its folder (``docs/studies/<name>/configs/``), a smoke config that only the
#: tests use in ``tests/configs/``. :func:`resolve_config` names the new place when it is
#: given an old path that is no longer a file.
_LEARNING = "docs/studies/learning/configs/"
_FLOCK_V1 = "docs/studies/flock_v1_evaluation/configs/"
MOVED_CONFIGS: dict[str, str] = {
    **{
        f"configs/{name}": _LEARNING + name
        for name in (
            *(
                f"train/{run}.yaml"
                for run in (
                    "difference",
                    "individual",
                    "flock_v1_difference",
                    "flock_v1_drift_difference",
                    "flock_v1_flock_explore",
                    "flock_v1_impulse",
                    "flock_v1_impulse_drift",
                    "flock_v1_impulse_drift_balanced",
                    "flock_v1_impulse_drift_linstart",
                    "flock_v1_impulse_norm",
                    "flock_v1_individual",
                    "flock_v1_team",
                )
            ),
            "es/flock_v1_poly.yaml",
            "es/flock_v1_mlp.yaml",
            "es/flock_v1_actor.yaml",
            "eval/flock_v1_es_final.yaml",
            "search/flock_v1.yaml",
            "analyze/flock_v1.yaml",
            "experiment/flock_v1.yaml",
        )
    },
    **{
        f"configs/{name}": _FLOCK_V1 + name
        for name in (
            "eval/flock_v1_confirm.yaml",
            "eval/flock_v1_confirm64.yaml",
            "eval/flock_v1_confirm256.yaml",
        )
    },
    "docs/figures/eval_v1_fresh/config.yaml": _FLOCK_V1 + "eval/flock_v1_fresh.yaml",
    **{
        f"configs/{name}": f"tests/configs/{name}"
        for name in (
            "analyze/smoke.yaml",
            "experiment/smoke.yaml",
            "frontier/smoke.yaml",
            "eval/quick.yaml",
        )
    },
}


def _moved_to(p: Path) -> str | None:
    """The new path of a config that moved (:data:`MOVED_CONFIGS`), else ``None``."""
    if p.is_absolute():
        try:
            p = p.resolve().relative_to(Path(__file__).resolve().parents[1])
        except ValueError:
            return None
    key = p.as_posix()
    return MOVED_CONFIGS.get(key) or MOVED_CONFIGS.get(f"configs/{key}")


def resolve_config(path: str | Path) -> Path:
    """The config file that a path as written in the docs names.

    ``configs/eval/flock_v1.yaml`` is the file of that name relative to the working
    directory if it exists (a checkout, or the user's own copy), else the copy shipped
    inside the installed package (:func:`shipped_configs_dirs`; a leading ``configs/`` is
    dropped there, so ``eval/flock_v1.yaml`` names the same shipped file). An absolute
    path is taken as it is, except one into ``configs/`` next to the installed package
    (what the modules' ``DEFAULT_CONFIG`` constants compute: in a wheel install that
    folder does not exist), which is looked up among the shipped configs too.

    Args:
        path: the config path (a command line argument, a default, a path in a config).

    Returns:
        ``path`` itself if it is a file, else the shipped file.

    Raises:
        ConfigError: neither exists; the message names the path and where it looked, or,
            for a config that moved out of ``configs/`` (:data:`MOVED_CONFIGS`), its new path.
    """
    p = Path(path).expanduser()
    if p.is_file():
        return p
    looked = [str(p if p.is_absolute() else Path.cwd() / p)]
    parts: tuple[str, ...] = ()
    if not p.is_absolute():
        parts = p.parts[1:] if p.parts[:1] == ("configs",) else p.parts
    else:
        # ``<package parent>/configs/...``: what the modules' DEFAULT_CONFIG constants
        # compute; a folder of the checkout, absent from an install (site-packages/configs).
        repo_configs = Path(__file__).resolve().parents[1] / "configs"
        try:
            parts = p.resolve().relative_to(repo_configs).parts
        except ValueError:
            parts = ()
    for root in shipped_configs_dirs() if parts else []:
        candidate = root.joinpath(*parts)
        if candidate.is_file():
            return candidate
        looked.append(str(candidate))
    moved = _moved_to(p)
    if moved is not None:
        raise ConfigError(
            f"config file {str(path)!r} not found: it moved to {moved} (run from the "
            "repository root; a study's configs are in docs/studies/<name>/configs/, the "
            "tests' smoke configs in tests/configs/)"
        ) from FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))
    raise ConfigError(
        f"config file {str(path)!r} not found (No such file); looked for "
        f"{' and '.join(looked)}; give the path of an existing YAML file (flockenv ships "
        "its configs/ folder: configs/eval/flock_v1.yaml, configs/train/smoke.yaml, ...)"
    ) from FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))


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


def _list_index(key: str, name: str, part: str, seq: list[Any]) -> int:
    """The list index that the dotted part ``part`` of override ``key`` names."""
    try:
        i = int(part)
    except ValueError:
        raise ConfigError(
            f"override {key}: {name!r} is a list of {len(seq)} item(s), not a section; "
            f"index it with a number from 0 to {len(seq) - 1} ({name}.0...)"
        ) from None
    if not 0 <= i < len(seq):
        valid = f"0 to {len(seq) - 1}" if seq else "none: the list is empty"
        raise ConfigError(
            f"override {key}: index {i} out of range for {name!r}, a list of {len(seq)} "
            f"item(s) (valid indices: {valid})"
        )
    return i


def apply_overrides(
    data: dict[str, Any], overrides: Sequence[str] | Mapping[str, Any]
) -> dict[str, Any]:
    """Apply ``key=value`` overrides to a config mapping in place; dotted keys reach sections.

    ``"env.T=0.02"`` sets ``data["env"]["T"]`` (creating the section if missing or empty);
    a number indexes a list, so ``"controllers.0.g=0.2"`` sets ``g`` of the first
    controller and ``"sizes.1=[8,4,4]"`` replaces the second size (lists are never
    extended).

    Args:
        data: the mapping read from YAML.
        overrides: ``key=value`` strings (values parsed as YAML) or a mapping.

    Returns:
        ``data``.

    Raises:
        ConfigError: a malformed override, a dotted key through a value that is neither
            a section nor a list, a list indexed by a non-number, or an index out of range
            (the message gives the list's length).
    """
    for key, value in parse_overrides(overrides).items():
        parts = key.split(".")
        node: Any = data
        name = ""
        for depth, p in enumerate(parts):
            last = depth == len(parts) - 1
            name = f"{name}.{p}" if name else p
            if isinstance(node, list):
                i = _list_index(key, name.rsplit(".", 1)[0], p, node)
                if last:
                    node[i] = value
                else:
                    node = node[i]
            elif isinstance(node, dict):
                if last:
                    node[p] = value
                else:
                    if node.get(p) is None:  # a missing or empty (``env:``) section
                        node[p] = {}
                    node = node[p]
            else:
                parent = name.rsplit(".", 1)[0]
                raise ConfigError(
                    f"override {key}: {parent!r} is {type(node).__name__} {node!r}, not a "
                    f"section or a list"
                )
    return data


_C = TypeVar("_C")


def load_dataclass_config(
    cls: type[_C],
    path: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    *,
    prepare: Callable[[dict[str, Any]], None] | None = None,
    validate: Callable[[_C], None] | None = None,
) -> _C:
    """Read a config YAML plus ``key=value`` overrides into the config class ``cls``.

    The one loader behind the workflows' ``load_config`` functions: the file's mapping
    (:func:`load_yaml_mapping`; ``path=None``: an empty one, i.e. the class defaults),
    the overrides applied in place (:func:`apply_overrides`: dotted keys reach sections,
    numbers index lists), then ``cls.from_dict`` (or :func:`dataclass_from_dict` for a
    class without one). ``path`` is read as given: a caller that takes paths as the docs
    write them passes it through :func:`resolve_config` first.

    Args:
        cls: the config class.
        path: the YAML file, or ``None``.
        overrides: ``key=value`` strings or a mapping.
        prepare: called with the mapping after the overrides, before ``cls`` sees it
            (e.g. to append the command line's extra entries to a list).
        validate: called with the built config; raises on a config that is valid key
            by key but not as a whole.

    Returns:
        The config.

    Raises:
        ConfigError: a bad key or value (the class's message, naming it), a malformed
            override or file.
        FileNotFoundError: no such file (``OSError`` for other read errors).
    """
    data = load_yaml_mapping(path) if path is not None else {}
    apply_overrides(data, overrides)
    if prepare is not None:
        prepare(data)
    from_dict = getattr(cls, "from_dict", None)
    cfg = from_dict(data) if from_dict is not None else dataclass_from_dict(cls, data)
    if validate is not None:
        validate(cfg)
    return cfg


# ------------------------------------------------------------- command-line spellings
#: The deprecated spellings of the convention: old flag -> new flag.
DEPRECATED_SPELLINGS: dict[str, str] = {
    "--output": "--out",
    "--no-resume": "--restart",
    "--threads-per-worker": "--threads",
}

#: ``(prog, old flag)`` pairs already reported in this process (the note is said once).
_WARNED: set[tuple[str, str]] = set()


def deprecation_message(prog: str, old: str, new: str) -> str:
    """``flockenv <cmd>: --output is deprecated, use --out``."""
    return f"{prog}: {old} is deprecated, use {new}"


def warn_deprecated(prog: str, old: str, new: str) -> None:
    """Say once per process (stderr) that ``old`` is deprecated; also a DeprecationWarning.

    Args:
        prog: the command (``flockenv train``), the start of the line.
        old: the deprecated flag.
        new: the flag to use instead.
    """
    message = deprecation_message(prog, old, new)
    if (prog, old) not in _WARNED:
        _WARNED.add((prog, old))
        print(message, file=sys.stderr)
    warnings.warn(message, DeprecationWarning, stacklevel=3)


class _DeprecatedAlias(argparse.Action):
    """Stores into the new flag's ``dest`` (a value, or ``const`` for a switch) and warns."""

    def __init__(
        self,
        option_strings: Sequence[str],
        dest: str,
        new: str = "",
        const: Any = None,
        nargs: int | str | None = None,
        **kwargs: Any,
    ) -> None:
        self.new = new
        super().__init__(option_strings, dest, nargs=nargs, const=const, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        warn_deprecated(parser.prog, option_string or self.option_strings[0], self.new)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def _action_of(parser: argparse.ArgumentParser, flag: str) -> argparse.Action:
    for action in parser._actions:
        if flag in action.option_strings:
            return action
    raise ValueError(f"{parser.prog}: no option {flag} to alias (add it first)")


def add_deprecated_alias(parser: argparse.ArgumentParser, old: str, new: str) -> argparse.Action:
    """Make ``old`` a deprecated spelling of the parser's existing option ``new``.

    ``old`` stores what ``new`` stores (into the same ``dest``: a value of the same type,
    or the same constant for a switch such as ``--restart``), is hidden from ``--help``'s
    list and noted in ``new``'s help, and on use prints once
    ``<prog>: <old> is deprecated, use <new>`` (:func:`warn_deprecated`).

    Args:
        parser: the parser, which already has ``new``.
        old: the deprecated flag (``--output``).
        new: the flag it stands for (``--out``).

    Returns:
        The alias's action.

    Raises:
        ValueError: ``parser`` has no option ``new`` (a programming error).
    """
    target = _action_of(parser, new)
    switch = target.nargs == 0
    kwargs: dict[str, Any] = {"dest": target.dest, "help": argparse.SUPPRESS}
    if switch:
        kwargs.update(nargs=0, const=target.const)
    else:
        kwargs.update(type=target.type, metavar=target.metavar, choices=target.choices)
        if target.nargs is not None:
            kwargs["nargs"] = target.nargs
    if target.help and target.help is not argparse.SUPPRESS:
        target.help = f"{target.help} (old spelling {old}: deprecated)"
    return parser.add_argument(old, action=_DeprecatedAlias, new=new, **kwargs)


def add_deprecated_aliases(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """Add every deprecated spelling of :data:`DEPRECATED_SPELLINGS` whose new flag ``parser`` has.

    Returns:
        The aliases added.
    """
    have = {flag for action in parser._actions for flag in action.option_strings}
    return [
        add_deprecated_alias(parser, old, new)
        for old, new in DEPRECATED_SPELLINGS.items()
        if new in have and old not in have
    ]


__all__ = [
    "DEPRECATED_SPELLINGS",
    "SHIPPED_CONFIGS_PACKAGE",
    "ConfigError",
    "add_deprecated_alias",
    "add_deprecated_aliases",
    "apply_overrides",
    "dataclass_from_dict",
    "deprecation_message",
    "field_names",
    "load_dataclass_config",
    "load_yaml_mapping",
    "parse_overrides",
    "resolve_config",
    "shipped_configs_dirs",
    "warn_deprecated",
    "yaml_load",
]
