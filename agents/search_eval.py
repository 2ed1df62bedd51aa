"""Episodes of the law search: policies x episode plan -> rewards, in a job pool.

:class:`Evaluator` holds one :class:`flockenv.parallel.JobPool` for a whole search
(``workers == 1`` runs in this process) and scores any number of policies on the
same episodes (:func:`agents.search_config.episode_plan`); every episode is one job
(:func:`run_task`), run by :func:`flockenv.rollout.run_episode` on an env built once
per process and size. Rewards are gathered by index, not by completion order, so 1
and 2 workers give the same arrays.

A policy travels to the workers as plain data: ``{"family", "params", "options"}``
(a law of :mod:`agents.laws`, :func:`law_policy`) or ``{"spec": "baseline:zero"}``
(any :func:`agents.policies.load_policy` spec that needs no observation features).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from agents.laws import make_law
from agents.search_config import SearchConfig, episode_plan, objective
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import JobPool

# ------------------------------------------------------------- per-process state
#: This process's env configs (one per size) and the envs built from them.
_WORKER: dict[str, Any] = {}


def init_worker(env_dicts: Sequence[Mapping[str, Any]]) -> None:
    """Per-process setup: the env configs of the sizes (numba threads: set by the pool)."""
    _WORKER.clear()
    _WORKER["env_dicts"] = [dict(d) for d in env_dicts]
    _WORKER["envs"] = {}


def _env(size_index: int) -> Any:
    envs = _WORKER["envs"]
    if size_index not in envs:
        from flockenv.env.flock import FlockParallelEnv

        envs[size_index] = FlockParallelEnv(
            FlockEnvConfig.from_dict(_WORKER["env_dicts"][size_index])
        )
    return envs[size_index]


def _build_policy(policy: Mapping[str, Any], v0: float) -> Any:
    if "spec" in policy:
        from agents.policies import load_policy

        return load_policy(policy["spec"], v0=v0)
    return make_law(policy["family"], policy["params"], v0=v0, **policy.get("options", {}))


def run_task(task: tuple) -> tuple:
    """Run one job of the pool (a module-level function: it is pickled by reference).

    Args:
        task: ``("episode", key, policy, size_index, seed, snapshot_index)`` or
            ``("snapshot", key, size_index, k)`` (compute warm-start snapshot ``k``).

    Returns:
        ``(key, reward, terminated, seconds)`` (a snapshot scores 0 and not terminated).
    """
    from flockenv.rollout import run_episode

    t0 = time.perf_counter()
    kind, key = task[0], task[1]
    if kind == "snapshot":
        _env(task[2]).snapshot(task[3])
        return key, 0.0, False, time.perf_counter() - t0
    _, _, policy, size_index, seed, snap = task
    env = _env(size_index)
    options = {"snapshot_index": snap} if snap is not None else None
    rec = run_episode(_build_policy(policy, env.config.v0), env, seed=seed, options=options)
    return key, float(rec["reward"]), bool(rec["terminated"]), time.perf_counter() - t0


# --------------------------------------------------------------------- evaluator
class Evaluator:
    """Runs episodes of policies on the sizes of a search, in a process pool or in-process.

    Use as a context manager (the pool lives for the whole search)::

        with Evaluator(cfg) as ev:
            ev.prepare_snapshots()
            rewards, terminated = ev.run(policies, episode_plan(cfg, 0))

    Policies are described as in the module docstring.

    Args:
        cfg: the search.
        workers: processes (default ``cfg.workers``); 1 runs in this process.
    """

    def __init__(self, cfg: SearchConfig, workers: int | None = None) -> None:
        self.cfg = cfg
        self.workers = int(cfg.workers if workers is None else workers)
        self.env_dicts = [cfg.env_config(s).to_dict() for s in cfg.sizes]
        self._pool: JobPool | None = None
        self.episodes = 0
        #: Seconds spent inside episodes (all workers), for cost accounting.
        self.busy_s = 0.0

    def __enter__(self) -> Evaluator:
        pool = JobPool(
            self.workers,
            self.cfg.threads_per_worker,
            initializer=init_worker,
            initargs=(self.env_dicts,),
        )
        self._pool = pool.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        pool, self._pool = self._pool, None
        try:
            if pool is not None:
                pool.__exit__(*exc)
        finally:
            if pool is not None and pool.in_process:
                _WORKER.clear()  # the envs of an in-process pool live in this process

    def _results(self, tasks: list[tuple]) -> Iterator[tuple]:
        if self._pool is None:
            raise RuntimeError("Evaluator: use it as a context manager (with Evaluator(...))")
        for _, result in self._pool.imap(run_task, tasks):
            yield result

    def prepare_snapshots(self) -> None:
        """Compute (or read) every warm-start snapshot once, before any episode.

        Each ``(size, k)`` is one job (so no two workers ever compute the same file);
        the parent then reads them all through ``env.snapshot(k)``.
        """
        from flockenv.env.flock import FlockParallelEnv

        tasks = []
        for i, d in enumerate(self.env_dicts):
            if d["warm_start"] != "none":
                tasks += [("snapshot", (i, k), i, k) for k in range(int(d["n_snapshots"]))]
        if not tasks:
            return
        # Largest flocks first: better balance.
        tasks.sort(key=lambda t: -self.cfg.sizes[t[2]].N)
        for *_, busy in self._results(tasks):
            self.busy_s += busy
        for d in self.env_dicts:
            if d["warm_start"] != "none":
                env = FlockParallelEnv(FlockEnvConfig.from_dict(d))
                for k in range(int(d["n_snapshots"])):
                    env.snapshot(k)

    def run(
        self,
        policies: Sequence[Mapping[str, Any]],
        plan: Sequence[Sequence[tuple[int, int | None]]],
        callback: Callable[[int, int], Any] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every policy on every episode of ``plan`` (the same episodes for all).

        Args:
            policies: policy descriptions (module docstring).
            plan: per size, ``(reset seed, snapshot_index)`` (:func:`episode_plan`).
            callback: optional ``callback(done, total)`` after each episode.

        Returns:
            ``(rewards, terminated)``, arrays ``(n_policies, n_sizes, n_episodes)``
            indexed by the inputs' order (whatever the completion order).
        """
        n_eps = len(plan[0])
        if any(len(p) != n_eps for p in plan):
            raise ValueError("plan: every size needs the same number of episodes")
        shape = (len(policies), len(plan), n_eps)
        rewards = np.full(shape, np.nan)
        terminated = np.zeros(shape, dtype=bool)
        tasks = []
        for i, pol in enumerate(policies):
            pol = dict(pol)
            if "params" in pol:
                pol["params"] = [float(x) for x in pol["params"]]
            for s, eps in enumerate(plan):
                for e, (seed, snap) in enumerate(eps):
                    tasks.append(("episode", (i, s, e), pol, s, int(seed), snap))
        # Largest flocks first: better balance over the workers.
        tasks.sort(key=lambda t: -self.cfg.sizes[t[3]].N)
        for done, (key, rew, term, busy) in enumerate(self._results(tasks), 1):
            rewards[key] = rew
            terminated[key] = term
            self.busy_s += busy
            if callback is not None:
                callback(done, len(tasks))
        self.episodes += len(tasks)
        return rewards, terminated


def law_policy(cfg: SearchConfig, params: Sequence[float]) -> dict[str, Any]:
    """The :class:`Evaluator` description of the law with search vector ``params``."""
    return {
        "family": cfg.family,
        "params": [float(x) for x in params],
        "options": cfg.law_options,
    }


def evaluate_candidates(
    cfg: SearchConfig,
    candidates: Sequence[Sequence[float]],
    generation: int = 0,
    workers: int | None = None,
) -> list[float]:
    """Objectives of search vectors on the episodes of ``generation`` (a one-off pool).

    The search itself keeps one :class:`Evaluator` for all generations; this helper is
    for checks and tests.
    """
    with Evaluator(cfg, workers) as ev:
        ev.prepare_snapshots()
        rewards, _ = ev.run([law_policy(cfg, x) for x in candidates], episode_plan(cfg, generation))
    return [objective(r) for r in rewards]


__all__ = ["Evaluator", "evaluate_candidates", "init_worker", "law_policy", "run_task"]
