"""Cached pre-thermalised flock states (the env's fast warm start).

A reset from the paper's lattice starts every bird at exactly ``v0`` along
``x``: speed fluctuations, ``C(r)`` and the group-speed distribution then need
many relaxation times to reach their stationary values (``1/(2g)`` for the
uniform speed mode under linear control). A warm start instead resets to a state
thermalised for ``warm_start_time`` under one of the engine's built-in laws
(linear / marginal / quartic / none), computed once and cached on disk.

Cache key: a SHA-256 of the physics config, the law and its parameters, the
number of steps, the snapshot seed and the *code* that computes a snapshot
(:func:`flockenv.provenance.code_key` ``("snapshot")``: a digest of the engine's and
this module's sources and of the numba / numpy versions), so any change of either
recomputes, and a snapshot written by other code is never served. Files are
``<dir>/<key>.npz`` holding the :class:`~flockenv.sim.SimState` arrays and a ``meta``
JSON of the key's inputs (checked on every read: a file whose recorded code or key is
not the present one is recomputed), written atomically (safe with parallel workers).
The default folder is :func:`flockenv.cache.snapshot_dir`: ``$FLOCKENV_CACHE/snapshots``,
else ``~/.cache/flockenv/snapshots``; ``flockenv cache`` lists and clears it.

A reset draws one snapshot of the pool, keeps its positions, velocities and
per-bird ``v0``, and gives it a fresh noise stream derived from the reset seed,
so episodes from the same snapshot differ unless the seed is the same.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.cache import META_KEY, snapshot_dir
from flockenv.io import savez_atomic
from flockenv.provenance import code_key
from flockenv.sim import SimConfig, SimState, Simulation

#: Bumped when the file layout of a snapshot changes (2: files record ``meta``).
SNAPSHOT_FORMAT = 2


def default_cache_dir() -> Path:
    """The snapshot folder: ``$FLOCKENV_CACHE/snapshots``, else ``~/.cache/flockenv/snapshots``."""
    return snapshot_dir()


def snapshot_identity(
    config: SimConfig, steps: int, seed: int, code: str | None = None
) -> dict[str, Any]:
    """What a thermalised state is a function of: physics, length, seed, format, code.

    Args:
        config: the thermalisation physics (a built-in ``control`` law).
        steps: thermalisation steps.
        seed: seed of the run.
        code: the code key (default: the present ``code_key("snapshot")``).
    """
    return {
        "cfg": config.identity_dict(),
        "steps": int(steps),
        "seed": int(seed),
        "format": SNAPSHOT_FORMAT,
        "code": code or code_key("snapshot"),
    }


def snapshot_key(config: SimConfig, steps: int, seed: int, code: str | None = None) -> str:
    """Hex digest identifying a thermalised state (:func:`snapshot_identity`).

    Args:
        config: the thermalisation physics (a built-in ``control`` law).
        steps: thermalisation steps.
        seed: seed of the run.
        code: the code key (default: the present ``code_key("snapshot")``; another
            value gives the key that other code files its snapshot under).

    Returns:
        A 24-character hex string.
    """
    blob = json.dumps(snapshot_identity(config, steps, seed, code), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def thermalised_state(
    config: SimConfig,
    steps: int,
    seed: int,
    cache_dir: str | Path | None = None,
    *,
    use_cache: bool = True,
) -> SimState:
    """The state after ``steps`` steps of ``config`` from ``seed``, cached on disk.

    Args:
        config: physics with a built-in speed-control law (not ``"external"``).
        steps: thermalisation steps (``>= 0``).
        seed: seed of the thermalisation run.
        cache_dir: cache folder (default :func:`default_cache_dir`).
        use_cache: read and write the cache (``False``: always recompute).

    Returns:
        The thermalised :class:`~flockenv.sim.SimState` (``speed_force`` zero).

    Raises:
        ValueError: for ``control="external"`` (no law to thermalise with).
        flockenv.sim.SimulationUnstableError: if the thermalisation blows up.
    """
    if config.control == "external":
        raise ValueError("warm start: thermalise with a built-in law, not control='external'")
    if steps < 0:
        raise ValueError(f"warm start: steps must be >= 0, got {steps}")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    ident = snapshot_identity(config, steps, seed)
    key = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:24]
    path = folder / f"{key}.npz"
    if use_cache and path.exists():
        try:
            with np.load(path) as data:
                meta = json.loads(str(data[META_KEY]))
                # The name is the key, but a file is served only if it also says it was
                # made under that key by the present code (a copied or foreign file is not).
                if meta.get("key") == key and meta.get("code") == ident["code"]:
                    return SimState.from_arrays(data)
        except (OSError, ValueError, KeyError):
            pass  # a damaged or foreign file is recomputed below
    sim = Simulation(config, seed=seed)
    sim.step(steps)
    state = sim.get_state()
    state.speed_force[:] = 0.0
    if use_cache:
        meta = {**ident, "key": key}
        savez_atomic(path, {**state.to_arrays(), META_KEY: np.array(json.dumps(meta))})
    return state
