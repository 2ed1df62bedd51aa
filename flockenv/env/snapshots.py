"""Cached pre-thermalised flock states (the env's fast warm start).

A reset from the paper's lattice starts every bird at exactly ``v0`` along
``x``: speed fluctuations, ``C(r)`` and the group-speed distribution then need
many relaxation times to reach their stationary values (``1/(2g)`` for the
uniform speed mode under linear control). A warm start instead resets to a state
thermalised for ``warm_start_time`` under one of the engine's built-in laws
(linear / marginal / quartic / none), computed once and cached on disk.

Cache key: a SHA-256 of the physics config, the law and its parameters, the
number of steps, the snapshot seed and the code version, so any change
recomputes. Files are ``<dir>/<key>.npz`` holding the
:class:`~flockenv.sim.SimState` arrays, written atomically (safe with parallel
workers). The default folder is ``$FLOCKENV_CACHE`` or
``~/.cache/flockenv/snapshots``.

A reset draws one snapshot of the pool, keeps its positions, velocities and
per-bird ``v0``, and gives it a fresh noise stream derived from the reset seed,
so episodes from the same snapshot differ unless the seed is the same.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from flockenv.io import savez_atomic
from flockenv.sim import SimConfig, SimState, Simulation

#: Bumped when the way snapshots are produced changes (invalidates old caches).
SNAPSHOT_FORMAT = 1


def default_cache_dir() -> Path:
    """``$FLOCKENV_CACHE`` if set, else ``~/.cache/flockenv/snapshots``."""
    env = os.environ.get("FLOCKENV_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "flockenv" / "snapshots"


def snapshot_key(config: SimConfig, steps: int, seed: int) -> str:
    """Hex digest identifying a thermalised state.

    Args:
        config: the thermalisation physics (a built-in ``control`` law).
        steps: thermalisation steps.
        seed: seed of the run.

    Returns:
        A 24-character hex string.
    """
    from flockenv.provenance import __version__

    blob = json.dumps(
        {
            "cfg": config.identity_dict(),
            "steps": int(steps),
            "seed": int(seed),
            "format": SNAPSHOT_FORMAT,
            "version": __version__,
        },
        sort_keys=True,
    )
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
    path = folder / f"{snapshot_key(config, steps, seed)}.npz"
    if use_cache and path.exists():
        try:
            with np.load(path) as data:
                return SimState.from_arrays(data)
        except (OSError, ValueError, KeyError):
            pass  # a damaged file is recomputed below
    sim = Simulation(config, seed=seed)
    sim.step(steps)
    state = sim.get_state()
    state.speed_force[:] = 0.0
    if use_cache:
        savez_atomic(path, state.to_arrays())
    return state
