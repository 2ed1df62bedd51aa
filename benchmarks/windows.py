"""Timing windows that run against whichever ``flockenv`` their process imports.

In a benchmark's own process that is the live tree; in the worker of
:class:`baseline.Baseline` it is the pinned baseline revision. Each function imports
``flockenv`` when called (never at module level, so importing this module loads no
engine) and uses only what both trees have: ``SimConfig(L=, control=, T=)``,
``Simulation(cfg, seed=)``, ``step(n)``, ``n_rebuilds`` and
``speed_correlation_counts(pos, vel, box, dr=, method=)``. A window times itself, so
the time of passing its arguments to the worker and its result back is left out.

Every timed window first waits :data:`GAP_S`: after a window on numba's threads the
process's OpenMP threads keep spinning for a while, and on two cores they slowed
whichever window of the other process came next (measured at 64 x 4 x 4, 2 threads,
step(10) calls: live/baseline 0.63-0.71 when the baseline's window ran first, 1.28-1.58
when the live one did; with the wait, 1.05-1.12 either way).
"""

from __future__ import annotations

import tempfile
import time
from typing import Any

#: Seconds a timed window waits before it starts (module docstring).
GAP_S = 0.2

#: The flocks of :func:`loop_setup`, stepped by :func:`loop_step1` (per process).
_LOOP: list[Any] = []


def _gap() -> None:
    time.sleep(GAP_S)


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
    _gap()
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
    _gap()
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

    _gap()
    t0, c0 = time.perf_counter(), time.process_time()
    out = speed_correlation_counts(pos, vel, box, dr=dr, method=method)
    return time.perf_counter() - t0, time.process_time() - c0, out


def module_file(name: str) -> str:
    """``__file__`` of module ``name`` as this process imports it (which tree it is)."""
    import importlib

    return importlib.import_module(name).__file__


#: Flocks of :func:`flock_setup`, stepped by :func:`flock_rate` (per process, by name).
_FLOCKS: dict[str, Any] = {}


def flock_setup(name: str, config: dict, settle: int, seed: int = 0) -> int:
    """A flock ``SimConfig(**config)`` stepped ``settle`` steps, kept as ``name``.

    Returns:
        ``N``.
    """
    from flockenv.sim import SimConfig, Simulation

    sim = Simulation(SimConfig(**config), seed=seed)
    sim.step(settle)
    _FLOCKS[name] = sim
    return sim.pos.shape[0]


def flock_rate(name: str, calls: int, per_call: int) -> float:
    """Particle-steps/s of ``calls`` calls ``step(per_call)`` of the flock ``name``.

    ``per_call = 10`` is how flock_v1's env steps the physics (10 substeps a decision).
    """
    sim = _FLOCKS[name]
    _gap()
    t = time.perf_counter()
    for _ in range(calls):
        sim.step(per_call)
    return sim.pos.shape[0] * calls * per_call / (time.perf_counter() - t)


# ------------------------------------------------------------ one law's evaluation
_EVAL_JOBS: dict[str, list[dict]] = {}


def eval_setup(name: str, config: str, policy: str, seeds: list[int]) -> list[str]:
    """The policy jobs of ``policy`` on ``seeds`` under the evaluation ``config``, kept as ``name``.

    Their warm starts are computed (or read from the cache) here, outside any timing;
    one run of each size is made here too, so that the timed windows load compiled
    kernels. Returns the size labels, one job per (size, seed).
    """
    from baselines.evaluate import run as eval_run
    from baselines.evaluate.config import EvalConfig
    from flockenv.config import load_yaml_mapping

    data = load_yaml_mapping(config)
    data["seeds"] = [int(s) for s in seeds]
    data["sizes"] = [
        {k: v for k, v in z.items() if k != "seeds"} if isinstance(z, dict) else z
        for z in data["sizes"]
    ]
    data["policies"] = [{"policy": policy, "label": "law"}]
    data["output"] = tempfile.mkdtemp(prefix="flockenv-bench-eval-")
    jobs = [j for j in eval_run.make_jobs(EvalConfig.from_dict(data)) if "policy" in j]
    jobs.sort(key=lambda j: (j["N"], j["seed"]))
    _EVAL_JOBS[name] = jobs
    for job in jobs:
        eval_run.run_policy(job)
    return [f"{j['size']} seed {j['seed']}" for j in jobs]


def eval_seconds(name: str, index: int) -> float:
    """Wall seconds of one run (burn-in + measured episode) of the kept job ``index``."""
    from baselines.evaluate import run as eval_run

    _gap()
    t = time.perf_counter()
    eval_run.run_policy(_EVAL_JOBS[name][index])
    return time.perf_counter() - t


#: The ES jobs of :func:`es_setup` per name: ``(lock-step 3^3 batch, 64x4x4 jobs)``.
_ES_JOBS: dict[str, tuple[list[dict], list[dict]]] = {}


def es_jobs(
    config: str, candidates: int, seeds: list[int], overrides: list[str] | None = None
) -> tuple[list[dict], list[dict]]:
    """One ES generation's policy jobs under the evaluation ``config``, warm starts made.

    ``candidates`` polynomial laws near the marginal one (``agents.laws.PolynomialLaw``,
    c = (0.002 k, 0, 0.08)) on ``seeds``, through ``agents.es.fitness.Evaluator``'s
    config (with ``overrides``); their warm starts are computed (or read from the cache)
    here, outside any timing. Returns ``(3^3 jobs, long-box jobs)``.
    """
    import numpy as np

    from agents.es.fitness import Evaluator, PolyFamily, warm_start
    from baselines.evaluate import run as eval_run

    fam = PolyFamily()
    ev = Evaluator(config, list(overrides or []), workers=1)
    pols = [fam.policy(np.array([0.002 * k, 0.0, 0.08]), ev.v0) for k in range(candidates)]
    jobs = [j for j in eval_run.make_jobs(ev.config(pols, list(seeds))) if "policy" in j]
    for env in {(j["size"], j["seed"]): j["env"] for j in jobs}.values():
        warm_start(env)
    return [j for j in jobs if j["N"] == 27], [j for j in jobs if j["N"] > 27]


def es_setup(name: str, config: str, candidates: int, seeds: list[int]) -> tuple[int, int]:
    """:func:`es_jobs`, kept as ``name``, after one run of each size (outside any timing).

    Returns ``(small runs, long-box runs)``.
    """
    from baselines.evaluate import run as eval_run

    small, large = es_jobs(config, candidates, seeds)
    eval_run.run_policy_batch(small[:2])
    eval_run.run_policy(large[0])
    _ES_JOBS[name] = (small, large)
    return len(small), len(large)


def es_small_seconds(name: str) -> float:
    """Wall seconds of the kept 3^3 runs as one lock-step batch (the ES's way)."""
    from baselines.evaluate import run as eval_run

    _gap()
    t = time.perf_counter()
    eval_run.run_policy_batch(_ES_JOBS[name][0])
    return time.perf_counter() - t


def es_large_seconds(name: str, index: int = 0) -> float:
    """Wall seconds of the kept long-box job ``index`` (one job, as a worker runs it)."""
    from baselines.evaluate import run as eval_run

    _gap()
    t = time.perf_counter()
    eval_run.run_policy(_ES_JOBS[name][1][index])
    return time.perf_counter() - t
