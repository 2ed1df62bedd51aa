"""Checking what a user hands the env: reset seeds and actions (clear errors, never NaN).

* :func:`check_seed` -- a reset seed as a Python ``int >= 0`` (NumPy integers accepted);
* :func:`reject_none` -- ``None`` actions, which NumPy would silently turn into NaN;
* :func:`actions_from_dict` -- the PettingZoo dict API's actions as one ``(N,)`` array.

Every error is a ``ValueError`` that names the value or the agent.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def check_seed(seed: Any) -> int | None:
    """A reset seed as a Python ``int >= 0`` (``None`` passes through).

    NumPy integers are accepted (``np.int64(3)`` is a common seed); booleans,
    non-integers and negative values raise a ``ValueError`` naming the value, where
    Gymnasium's seeding would give a generic error.
    """
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed={seed!r}: must be an integer >= 0 or None")
    if int(seed) < 0:
        raise ValueError(f"seed={int(seed)}: must be >= 0 (NumPy's seeding takes no negative seed)")
    return int(seed)


def reject_none(values: Any, names: Any) -> None:
    """Raise for ``None`` actions, which NumPy would silently turn into NaN."""
    if values is None:
        raise ValueError("actions: got None; give one speed force (a number) per bird")
    if isinstance(values, np.ndarray) and values.dtype != object:
        return
    flat = list(np.asarray(values, dtype=object).reshape(-1))
    for i, v in enumerate(flat):
        if v is None:
            raise ValueError(f"action of {names[i]} is None: give a number (the speed force)")


def actions_from_dict(
    actions: Any, agents: Sequence[str], possible: frozenset[str] | set[str]
) -> np.ndarray:
    """The ``(N,)`` forces of a PettingZoo action dict, checked.

    Args:
        actions: ``{agent: action}``, one scalar (or shape ``(1,)``) per live agent.
        agents: the live agents, in bird order.
        possible: every agent name of the env.

    Raises:
        ValueError: not a mapping, an unknown or missing agent, a ``None``, a wrong
            shape, not a number, or not finite -- naming the agent.
    """
    if not isinstance(actions, Mapping):
        raise ValueError(f"actions: expected a dict agent -> action, got {type(actions).__name__}")
    if len(actions) != len(agents) or actions.keys() != possible:
        live = set(agents)
        unknown = [a for a in actions if a not in live]
        if unknown:
            raise ValueError(
                f"actions: unknown agent {unknown[0]!r} "
                f"(agents are bird_0 ... bird_{len(possible) - 1})"
            )
        missing = [a for a in agents if a not in actions]
        raise ValueError(f"actions: missing action for agent {missing[0]!r}")
    vals = [actions[a] for a in agents]
    for a, v in zip(agents, vals, strict=True):
        if v is None:
            raise ValueError(f"action of {a} is None: give a number (the speed force)")
    try:
        arr = np.asarray(vals, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    n = len(agents)
    if arr is None or arr.shape not in ((n,), (n, 1)):
        for a, v in zip(agents, vals, strict=True):
            shape = np.shape(v)
            if shape not in ((), (1,)):
                raise ValueError(f"action of {a}: expected shape (1,), got {shape}")
            try:
                float(np.asarray(v, dtype=np.float64).reshape(()))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action of {a}: not a number ({v!r})") from exc
        arr = np.array([np.asarray(v, dtype=np.float64).reshape(()) for v in vals])
    arr = arr.reshape(n)
    finite = np.isfinite(arr)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"action of {agents[i]} is not finite: {arr[i]!r}")
    return arr


__all__ = ["actions_from_dict", "check_seed", "reject_none"]
