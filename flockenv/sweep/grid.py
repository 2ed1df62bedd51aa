"""Sweep specifications: a base run plus a grid of parameter values, expanded to run points.

A sweep YAML has the form::

    name: demo                     # free text, shown in logs
    store: runs/sweeps/demo        # directory of the result store (relative to the CWD)
    base:                          # one run config (flockenv.simulate): sim: and run: sections
      sim: {L: 8, control: marginal, v0: 0.1, T: 5.0e-4}
      run: {steps: 20000, thermalize: 2000}
    grid:                          # the Cartesian product of these axes
      seed: [0, 1, 2]
      L: [4, 8, 16]
      law:                         # an axis whose values are mappings = a *zipped* axis:
        - {control: linear, g: 1.0e-3}   # the keys of one entry vary together
        - {control: marginal, lam: 0.1}
    blocks:                        # optional: more grids, each over base + its own `set:`
      - set: {steps: 400000}       # (the union of all blocks and `grid` is the sweep)
        grid: {L: [3, 4], law: [{control: linear, g: 1.0e-3}]}
    analysis: {...}                # optional, free form (read by flockenv.paper, ignored here)

A key is a :class:`~flockenv.sim.SimConfig` field, a
:class:`~flockenv.simulate.RunConfig` field, or explicitly ``sim.KEY`` / ``run.KEY``
(same rule as ``flockenv simulate`` overrides). ``run.output`` is never set by hand:
each point's output path is ``<store>/results/<run_id>.npz`` where ``run_id`` is a hash
of the run's *identity* (both configs without the output path), so two grid entries
that describe the same run collapse into one point, and a store can be moved.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from flockenv.config import (
    ConfigError,
    dataclass_from_dict,
    field_names,
    load_yaml_mapping,
    parse_overrides,
)
from flockenv.sim import SimConfig
from flockenv.simulate import RunConfig

SWEEP_KEYS = ("name", "store", "base", "grid", "blocks", "analysis")
BLOCK_KEYS = ("set", "grid")


def run_identity(sim_cfg: SimConfig, run_cfg: RunConfig) -> str:
    """The identity string that ``flockenv.simulate`` stores in a result's ``meta``.

    Both configs as sorted JSON, ``run.output`` excluded (a moved result stays the same run).
    Kept byte-identical to ``flockenv.simulate._identity`` (a test checks it), because the
    store compares it against the ``identity`` field of result files.
    """
    run = asdict(run_cfg)
    run.pop("output")
    return json.dumps({"sim": sim_cfg.identity_dict(), "run": run}, sort_keys=True)


def run_id(sim_cfg: SimConfig, run_cfg: RunConfig) -> str:
    """16 hex digits of the SHA-256 of :func:`run_identity` (64 bits: no collisions in practice)."""
    return hashlib.sha256(run_identity(sim_cfg, run_cfg).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep.

    Attributes:
        run_id: hash of the run's identity (file stem in the store).
        sim: validated physics config.
        run: validated run config (``output`` points into the store).
        params: the grid values that produced this point (flat ``key: value``), for tables.
    """

    run_id: str
    sim: SimConfig
    run: RunConfig
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep: where results go and the expanded list of points.

    Attributes:
        name: sweep name.
        store: store directory.
        points: unique run points, in grid order.
        analysis: the free-form ``analysis:`` section (``{}`` if absent).
        source: the YAML path it came from (``None`` for a dict).
    """

    name: str
    store: Path
    points: tuple[RunPoint, ...]
    analysis: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None


def _split_key(key: str) -> tuple[str, str]:
    """Which section (``sim`` or ``run``) a flat key belongs to, and its bare name."""
    sim_keys, run_keys = field_names(SimConfig), field_names(RunConfig)
    if key.startswith("sim."):
        section, name = "sim", key[4:]
    elif key.startswith("run."):
        section, name = "run", key[4:]
    elif key in sim_keys:
        section, name = "sim", key
    elif key in run_keys:
        section, name = "run", key
    else:
        raise ConfigError(
            f"sweep key {key!r}: not a sim key {sorted(sim_keys)} nor a run key {sorted(run_keys)}"
        )
    if name == "output":
        raise ConfigError("sweep key 'output': output paths are chosen by the store (run id)")
    if name not in (sim_keys if section == "sim" else run_keys):
        raise ConfigError(f"sweep key {key!r}: unknown {section} field {name!r}")
    return section, name


def expand_grid(grid: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """Expand a ``grid:`` mapping into a list of flat parameter dicts.

    Each axis is a list. A list of scalars (or YAML lists, e.g. box sides) is a plain axis;
    a list of mappings is a zipped axis whose entries set several keys together (its own
    name is only a label). Axes combine as a Cartesian product, in the order written, the
    last axis varying fastest. A scalar value is a one-element axis.

    Args:
        grid: the mapping, or ``None`` for a single empty point.

    Returns:
        One dict per point, ``{key: value}``.

    Raises:
        ConfigError: an empty axis, or a zipped axis mixing mappings and scalars.

    Example:
        >>> expand_grid({"seed": [0, 1], "law": [{"control": "linear", "g": 0.1},
        ...                                      {"control": "marginal"}]})
        ... # doctest: +NORMALIZE_WHITESPACE
        [{'seed': 0, 'control': 'linear', 'g': 0.1}, {'seed': 0, 'control': 'marginal'},
         {'seed': 1, 'control': 'linear', 'g': 0.1}, {'seed': 1, 'control': 'marginal'}]
    """
    if not grid:
        return [{}]
    axes: list[list[dict[str, Any]]] = []
    for name, values in grid.items():
        if not isinstance(values, list):
            values = [values]
        if not values:
            raise ConfigError(f"grid axis {name!r} is empty")
        kinds = {isinstance(v, Mapping) for v in values}
        if kinds == {True}:
            axes.append([dict(v) for v in values])
        elif kinds == {False}:
            axes.append([{name: v} for v in values])
        else:
            raise ConfigError(f"grid axis {name!r} mixes mappings and plain values")
    points = []
    for combo in itertools.product(*axes):
        merged: dict[str, Any] = {}
        for part in combo:
            merged.update(part)
        points.append(merged)
    return points


def build_point(base: Mapping[str, Any], params: Mapping[str, Any], store: Path) -> RunPoint:
    """Validate one point: base sections updated by flat ``params``; output set by the store.

    Args:
        base: ``{"sim": {...}, "run": {...}}``.
        params: flat grid values (see module doc for the key rule).
        store: store directory.

    Returns:
        The :class:`RunPoint`.
    """
    extra = sorted(set(base) - {"sim", "run"})
    if extra:
        raise ConfigError(f"sweep base: unknown section(s) {extra}; expected 'sim' and 'run'")
    sim = dict(base.get("sim") or {})
    run = dict(base.get("run") or {})
    if "output" in run:
        raise ConfigError("sweep base: run.output is chosen by the store; remove it")
    for key, value in params.items():
        section, name = _split_key(key)
        (sim if section == "sim" else run)[name] = value
    sim_cfg = SimConfig.from_dict(sim)
    run_cfg = dataclass_from_dict(RunConfig, {**run, "output": "placeholder.npz"})
    rid = run_id(sim_cfg, run_cfg)
    run_cfg = replace(run_cfg, output=str(Path(store) / "results" / f"{rid}.npz"))
    return RunPoint(rid, sim_cfg, run_cfg, dict(params))


def _merge_base(base: Mapping[str, Any], flat: Mapping[str, Any]) -> dict[str, Any]:
    out = {"sim": dict(base.get("sim") or {}), "run": dict(base.get("run") or {})}
    for key, value in flat.items():
        section, name = _split_key(key)
        out[section][name] = value
    return out


def sweep_from_dict(
    data: Mapping[str, Any],
    *,
    store: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    source: Path | None = None,
) -> SweepSpec:
    """Parse and expand a sweep mapping (the YAML's content).

    Args:
        data: the mapping (keys in :data:`SWEEP_KEYS`).
        store: override of the ``store:`` directory.
        overrides: ``key=value`` strings applied to ``base`` (and so to every point unless a
            grid axis sets the same key).
        source: where the mapping came from (for messages).

    Returns:
        The :class:`SweepSpec` with unique points (first occurrence kept).
    """
    extra = sorted(set(data) - set(SWEEP_KEYS))
    if extra:
        raise ConfigError(
            f"sweep {source or ''}: unknown key(s) {extra}; valid: {list(SWEEP_KEYS)}"
        )
    store_dir = Path(store if store is not None else data.get("store") or "runs/sweep")
    base = _merge_base(data.get("base") or {}, parse_overrides(overrides))
    blocks: list[tuple[dict[str, Any], Any]] = []
    if data.get("grid") is not None or not data.get("blocks"):
        blocks.append(({}, data.get("grid")))
    for i, block in enumerate(data.get("blocks") or []):
        if not isinstance(block, Mapping):
            raise ConfigError(f"blocks[{i}]: expected a mapping with 'set' and/or 'grid'")
        bad = sorted(set(block) - set(BLOCK_KEYS))
        if bad:
            raise ConfigError(f"blocks[{i}]: unknown key(s) {bad}; valid: {list(BLOCK_KEYS)}")
        blocks.append((dict(block.get("set") or {}), block.get("grid")))
    points: dict[str, RunPoint] = {}
    for fixed, grid in blocks:
        block_base = _merge_base(base, fixed)
        for params in expand_grid(grid):
            p = build_point(block_base, params, store_dir)
            # The block's `set:` values are part of what describes the point in tables.
            p = replace(p, params={**fixed, **params})
            points.setdefault(p.run_id, p)
    return SweepSpec(
        name=str(data.get("name") or (source.stem if source else "sweep")),
        store=store_dir,
        points=tuple(points.values()),
        analysis=dict(data.get("analysis") or {}),
        source=source,
    )


def load_sweep(
    path: str | Path,
    *,
    store: str | Path | None = None,
    overrides: Sequence[str] | Mapping[str, Any] = (),
) -> SweepSpec:
    """Read a sweep YAML (see module doc) and expand it.

    Args:
        path: YAML file.
        store: override of its ``store:``.
        overrides: ``key=value`` strings applied to ``base``.

    Returns:
        The :class:`SweepSpec`.
    """
    path = Path(path)
    return sweep_from_dict(load_yaml_mapping(path), store=store, overrides=overrides, source=path)
