"""Parameter sweeps of ``flockenv.simulate`` runs on one machine or a Ray cluster.

* :mod:`flockenv.sweep.grid`: the sweep YAML (base run + ``grid:`` / ``blocks:``) and its
  expansion into run points named by a hash of their identity.
* :mod:`flockenv.sweep.store`: the result store (one ``.npz`` per run + ``index.jsonl``),
  idempotent, resumable and kill-safe.
* :mod:`flockenv.sweep.runner`: the ``local`` (process pool) and ``ray`` backends.
* :mod:`flockenv.sweep.cli`: ``flockenv sweep CONFIG`` (``main(argv)``).
"""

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

__all__ = [
    "LocalBackend",
    "RayBackend",
    "RunPoint",
    "Store",
    "SweepReport",
    "SweepSpec",
    "expand_grid",
    "load_sweep",
    "run_id",
    "run_identity",
    "run_sweep",
    "sweep_from_dict",
]
