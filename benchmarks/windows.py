"""Timing windows that run against whichever ``flockenv`` their process imports.

In a benchmark's own process that is the live tree; in the worker of
:class:`baseline.Baseline` it is the pinned baseline revision. Each function imports
``flockenv`` when called (never at module level, so importing this module loads no
engine) and uses only what both trees have: ``SimConfig(L=, control=, T=)``,
``Simulation(cfg, seed=)``, ``step(n)``, ``n_rebuilds`` and
``speed_correlation_counts(pos, vel, box, dr=, method=)``. A window times itself, so
the time of passing its arguments to the worker and its result back is left out.
"""

from __future__ import annotations

import time
from typing import Any

#: The flocks of :func:`loop_setup`, stepped by :func:`loop_step1` (per process).
_LOOP: list[Any] = []


def engine_rate(L: int, steps: int) -> tuple[float, int]:
    """Particle-steps/s of ``steps`` steps of a fresh flock, after a 20-step warm-up.

    An ordered flock (marginal control, T = 0.05, lattice start, seed 0) of side
    ``L``; the warm-up keeps the JIT (or cache load) and the first list build out of
    the timing.

    Returns:
        ``(rate, rebuilds)``: particle-steps per second and the neighbour-list rebuilds
        of the timed steps.
    """
    from flockenv.sim import SimConfig, Simulation

    cfg = SimConfig(L=L, control="marginal", T=0.05)
    sim = Simulation(cfg, seed=0)
    sim.step(20)
    r0 = sim.n_rebuilds
    t = time.perf_counter()
    sim.step(steps)
    return cfg.N * steps / (time.perf_counter() - t), sim.n_rebuilds - r0


def loop_setup(L: int, flocks: int) -> None:
    """``flocks`` flocks of side ``L`` (seeds 0, 1, ...) for :func:`loop_step1`.

    Marginal control, T = 0.05, lattice start; each stepped 10 + 1 steps, so the JIT
    (or cache load) and the first list builds stay outside the timings.
    """
    from flockenv.sim import SimConfig, Simulation

    cfgs = [SimConfig(L=L, control="marginal", T=0.05) for _ in range(flocks)]
    _LOOP[:] = [Simulation(c, seed=b) for b, c in enumerate(cfgs)]
    for s in _LOOP:
        s.step(10)
        s.step(1)


def loop_step1(steps: int) -> float:
    """Seconds for ``steps`` rounds of ``step(1)`` over each flock of :func:`loop_setup`."""
    t = time.perf_counter()
    for _ in range(steps):
        for s in _LOOP:
            s.step(1)
    return time.perf_counter() - t


def correlation_counts(pos, vel, box, dr: float, method: str = "fast") -> tuple:
    """The C(r) bin sums of one snapshot, timed.

    Returns:
        ``(wall seconds, CPU seconds, (edges, num, cnt))`` of
        ``speed_correlation_counts(pos, vel, box, dr=dr, method=method)``.
    """
    from flockenv.observables.correlation import speed_correlation_counts

    t0, c0 = time.perf_counter(), time.process_time()
    out = speed_correlation_counts(pos, vel, box, dr=dr, method=method)
    return time.perf_counter() - t0, time.process_time() - c0, out


def module_file(name: str) -> str:
    """``__file__`` of module ``name`` as this process imports it (which tree it is)."""
    import importlib

    return importlib.import_module(name).__file__
