"""A sweep's index as flat rows: :func:`load_index`, :func:`to_dataframe`, :func:`sweep_table`.

One row per finished (indexed) run, a flat dict::

    {"run_id": ..., <grid params>, "N": ..., <summary keys>, "wall_s": ..., "path": ...,
     "indexed": ...}

Grid parameters and :func:`flockenv.simulate.summarize` keys appear bare (``L``, ``seed``,
``control``, ``s_mean``, ``xi_mean``, ...). A summary key that collides with an earlier
column of a different value is kept as ``summary.<key>`` (the summary's ``N`` equals the
entry's and is dropped). Nothing is computed: rows come from ``index.jsonl`` alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flockenv.sweep.grid import SweepSpec, load_sweep
from flockenv.sweep.store import INDEX_NAME, Store

#: Summary columns of :func:`sweep_table` (when present in the index).
TABLE_SUMMARY = ("s_mean", "phi_mean", "xi_mean", "nn_mean")

_META_KEYS = ("run_id", "N", "wall_s", "path", "indexed")


def _resolve(source: Any) -> tuple[Store, SweepSpec | None]:
    """A store and, for a sweep config or spec, the sweep."""
    if isinstance(source, Store):
        return source, None
    if isinstance(source, SweepSpec):
        return Store(source.store), source
    path = Path(source)
    if path.is_dir():
        return Store(path), None
    if path.name == INDEX_NAME:
        return Store(path.parent), None
    if path.suffix in (".yaml", ".yml"):
        spec = load_sweep(path)
        return Store(spec.store), spec
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such store directory or sweep config")
    raise ValueError(f"{path}: expected a store directory, its index.jsonl or a sweep YAML")


def _flat_row(entry: dict[str, Any], params: dict[str, Any] | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": entry["run_id"]}
    for k, v in (entry.get("params") if params is None else params).items():
        row.setdefault(k, v)
    for k in _META_KEYS[1:]:
        if k not in row:
            row[k] = entry.get(k)
    for k, v in (entry.get("summary") or {}).items():
        if k not in row:
            row[k] = v
        elif row[k] != v and not (k == "N" and _same_number(row[k], v)):
            row[f"summary.{k}"] = v
    return row


def _same_number(a: Any, b: Any) -> bool:
    try:
        return math.isclose(float(a), float(b))
    except (TypeError, ValueError):
        return False


def load_index(store_or_config: Any) -> list[dict[str, Any]]:
    """Rows of a sweep's finished runs (module doc for the columns).

    Args:
        store_or_config: a store directory (or its ``index.jsonl``), a :class:`Store`, a
            sweep YAML or a :class:`SweepSpec`. For a store: every indexed run, in index
            order. For a sweep: its indexed points in grid order, with the grid values of
            the sweep (also for entries rebuilt from result files alone, which lack them);
            runs of the store that are not points of the sweep are left out.

    Returns:
        One flat dict per run.
    """
    store, spec = _resolve(store_or_config)
    entries = store.entries()
    if spec is None:
        return [_flat_row(e) for e in entries.values()]
    return [_flat_row(entries[p.run_id], p.params) for p in spec.points if p.run_id in entries]


def to_dataframe(store_or_config: Any) -> Any:
    """:func:`load_index` as a ``pandas.DataFrame`` (one row per run).

    Raises:
        ImportError: pandas is not installed (it is not a dependency of flockenv).
    """
    try:
        import pandas as pd
    except ImportError as exc:
        raise ImportError(
            "flockenv.sweep.to_dataframe needs pandas, which is not installed: pip install pandas"
            " (or use flockenv.sweep.load_index, which returns a list of dicts)"
        ) from exc
    return pd.DataFrame(load_index(store_or_config))


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def format_table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    """Rows as a plain-text table with a header (``-`` for a missing value)."""
    cells = [[_cell(r.get(c)) for c in columns] for r in rows]
    width = [max([len(c), *(len(row[i]) for row in cells)]) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, width, strict=True)).rstrip()]
    lines += [
        "  ".join(x.ljust(w) for x, w in zip(row, width, strict=True)).rstrip() for row in cells
    ]
    return "\n".join(lines)


def sweep_table(spec: SweepSpec) -> str:
    """The text of ``flockenv sweep CONFIG --table``: every point, finished or not, and counts.

    Columns: run id, status (``done``, ``checkpoint``: interrupted, resumes; ``todo``),
    the grid parameters, N, the summary numbers of :data:`TABLE_SUMMARY` and the wall time
    of the run's last segment (s). Nothing is run or written.
    """
    store = Store(spec.store)
    entries = store.entries()
    rows = []
    for p in spec.points:
        if p.run_id in entries:
            row = {**_flat_row(entries[p.run_id], p.params), "status": "done"}
        else:
            state = "checkpoint" if store.has_checkpoint(p.run_id) else "todo"
            row = {"run_id": p.run_id, **p.params, "N": p.sim.N, "status": state}
        rows.append(row)
    params: list[str] = []
    for p in spec.points:
        params += [k for k in p.params if k not in params and k not in _META_KEYS]
    summary = [k for k in TABLE_SUMMARY if any(k in r for r in rows)]
    columns = ["run_id", "status", *params, "N", *summary, "wall_s"]
    done = sum(r["status"] == "done" for r in rows)
    ckpt = sum(r["status"] == "checkpoint" for r in rows)
    extra = len(set(entries) - {p.run_id for p in spec.points})
    footer = (
        f"sweep {spec.name}: {len(rows)} points, {done} finished, {len(rows) - done} missing"
        f" ({ckpt} with a checkpoint); store {spec.store}"
        + (
            f"; {extra} other indexed run(s) in the store are not points of this sweep"
            if extra
            else ""
        )
    )
    return format_table(rows, columns) + "\n" + footer
