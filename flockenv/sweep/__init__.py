"""Parameter sweeps of ``flockenv.simulate`` runs on one machine or a Ray cluster.

* :mod:`flockenv.sweep.grid`: the sweep YAML (base run + ``grid:`` / ``blocks:``) and its
  expansion into run points named by a hash of their identity.
* :mod:`flockenv.sweep.store`: the result store (one ``.npz`` per run + ``index.jsonl``),
  idempotent, resumable and kill-safe.
* :mod:`flockenv.sweep.runner`: the ``local`` (process pool) and ``ray`` backends; a sweep
  stops cleanly on Ctrl-C / SIGTERM (``handle_signals=True``, as the CLI does).
* :mod:`flockenv.sweep.table`: the index as flat rows (:func:`load_index`), a pandas
  DataFrame (:func:`to_dataframe`, pandas optional) or a text table (``--table``).
* :mod:`flockenv.sweep.cli`: ``flockenv sweep CONFIG`` (``main(argv)``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name -> submodule. Imported on first use (PEP 562): ``python -m flockenv.sweep``
#: reaches its Ctrl-C handling before numba and scipy load.
_EXPORTS = {
    "RunPoint": "grid",
    "SweepSpec": "grid",
    "expand_grid": "grid",
    "load_sweep": "grid",
    "run_id": "grid",
    "run_identity": "grid",
    "sweep_from_dict": "grid",
    "LocalBackend": "runner",
    "RayBackend": "runner",
    "SweepReport": "runner",
    "run_sweep": "runner",
    "Store": "store",
    "load_index": "table",
    "sweep_table": "table",
    "to_dataframe": "table",
}

if TYPE_CHECKING:
    from flockenv.sweep.grid import (
        RunPoint,
        SweepSpec,
        expand_grid,
        load_sweep,
        run_id,
        run_identity,
        sweep_from_dict,
    )
    from flockenv.sweep.runner import LocalBackend, RayBackend, SweepReport, run_sweep
    from flockenv.sweep.store import Store
    from flockenv.sweep.table import load_index, sweep_table, to_dataframe


def __getattr__(name: str) -> Any:
    """Lazy access to the public names (PEP 562)."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"flockenv.sweep.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'flockenv.sweep' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "LocalBackend",
    "RayBackend",
    "RunPoint",
    "Store",
    "SweepReport",
    "SweepSpec",
    "expand_grid",
    "load_index",
    "load_sweep",
    "run_id",
    "run_identity",
    "run_sweep",
    "sweep_from_dict",
    "sweep_table",
    "to_dataframe",
]
