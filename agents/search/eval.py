"""Episodes of the law search: policies x episode plan -> rewards, in a job pool.

:class:`Evaluator` holds one :class:`flockenv.parallel.JobPool` for a whole search
(``workers == 1`` runs in this process) and scores any number of policies on the
same episodes (:func:`agents.search.config.episode_plan`). By default
(``Evaluator(batched=True)``) the episodes of a size with at most
:data:`flockenv.env.batch.BATCH_MAX_N` birds are grouped into jobs of up to
``batch_cap`` episodes, which :func:`flockenv.rollout.run_episodes_batched` steps in
lock step (one batched physics call and vectorised bookkeeping per step, on envs
built once per process and size); the other episodes are one job each, run by
:func:`flockenv.rollout.run_episode`. Both give bitwise the same record for an
episode, so batching changes only the speed. Rewards are gathered by index, not by
completion order, so 1 and 2 workers give the same arrays.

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
from agents.search.config import SearchConfig, episode_plan, objective
from flockenv.env.batch import BATCH_MAX_N
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import JobPool

#: Default most episodes of one batched job (:class:`Evaluator`): the lock-step gain
#: levels off well before this, and it bounds a job's memory and duration.
BATCH_CAP = 64

# ------------------------------------------------------------- per-process state
#: This process's env configs (one per size) and the envs built from them (per size,
#: a list: a batched job needs one env per episode).
_WORKER: dict[str, Any] = {}


def init_worker(env_dicts: Sequence[Mapping[str, Any]]) -> None:
    """Per-process setup: the env configs of the sizes (numba threads: set by the pool)."""
    _WORKER.clear()
    _WORKER["env_dicts"] = [dict(d) for d in env_dicts]
    _WORKER["envs"] = {}


def _envs(size_index: int, count: int = 1) -> list[Any]:
    """At least ``count`` envs of size ``size_index``, built on first use and kept."""
    envs = _WORKER["envs"].setdefault(size_index, [])
    if len(envs) < count:
        from flockenv.env.flock import FlockParallelEnv

        cfg = FlockEnvConfig.from_dict(_WORKER["env_dicts"][size_index])
        envs += [FlockParallelEnv(cfg) for _ in range(count - len(envs))]
    return envs[:count]


def _env(size_index: int) -> Any:
    return _envs(size_index)[0]


def _build_policy(policy: Mapping[str, Any], v0: float) -> Any:
    if "spec" in policy:
        from agents.policies import load_policy

        return load_policy(policy["spec"], v0=v0)
    return make_law(policy["family"], policy["params"], v0=v0, **policy.get("options", {}))


def run_task(task: tuple) -> tuple | list[tuple]:
    """Run one job of the pool (a module-level function: it is pickled by reference).

    Args:
        task: ``("episode", key, policy, size_index, seed, snapshot_index)``,
            ``("episodes", items, size_index)`` with ``items`` a sequence of
            ``(key, policy, seed, snapshot_index)`` (one lock-step batch of episodes
            of one size, :func:`flockenv.rollout.run_episodes_batched`), or
            ``("snapshot", key, size_index, k)`` (compute warm-start snapshot ``k``).

    Returns:
        ``(key, reward, terminated, seconds)`` (a snapshot scores 0 and not
        terminated); for ``"episodes"`` a list of them in ``items`` order, each with
        an equal share of the batch's seconds.
    """
    from flockenv.rollout import run_episode, run_episodes_batched

    t0 = time.perf_counter()
    kind, key = task[0], task[1]
    if kind == "snapshot":
        _env(task[2]).snapshot(task[3])
        return key, 0.0, False, time.perf_counter() - t0
    if kind == "episodes":
        items, size_index = task[1], task[2]
        envs = _envs(size_index, len(items))
        v0 = envs[0].config.v0
        recs = run_episodes_batched(
            [_build_policy(pol, v0) for _, pol, _, _ in items],
            envs,
            [seed for _, _, seed, _ in items],
            [{"snapshot_index": snap} if snap is not None else None for *_, snap in items],
        )
        share = (time.perf_counter() - t0) / len(items)
        return [
            (item[0], float(rec["reward"]), bool(rec["terminated"]), share)
            for item, rec in zip(items, recs, strict=True)
        ]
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
        batched: step the episodes of each size with at most
            :data:`flockenv.env.batch.BATCH_MAX_N` birds in lock-step batches (module
            docstring); ``False``: one job per episode. The rewards are bitwise the
            same either way.
        batch_cap: most episodes in one batched job (>= 1). A size's episodes of one
            :meth:`run` are split into about equal batches, at least one per worker
            when there are enough episodes, so that every worker gets work.
    """

    def __init__(
        self,
        cfg: SearchConfig,
        workers: int | None = None,
        *,
        batched: bool = True,
        batch_cap: int = BATCH_CAP,
    ) -> None:
        if int(batch_cap) < 1:
            raise ValueError(f"batch_cap={batch_cap!r}: must be >= 1")
        self.cfg = cfg
        self.workers = int(cfg.workers if workers is None else workers)
        self.batched = bool(batched)
        self.batch_cap = int(batch_cap)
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
            if isinstance(result, list):  # a batched job: one result per episode
                yield from result
            else:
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
        per_size: list[list[tuple]] = [[] for _ in plan]
        for i, pol in enumerate(policies):
            pol = dict(pol)
            if "params" in pol:
                pol["params"] = [float(x) for x in pol["params"]]
            for s, eps in enumerate(plan):
                for e, (seed, snap) in enumerate(eps):
                    per_size[s].append(((i, s, e), pol, int(seed), snap))
        tasks: list[tuple] = []
        for s, items in enumerate(per_size):
            if self.batched and len(items) > 1 and self.cfg.sizes[s].N <= BATCH_MAX_N:
                tasks += [("episodes", chunk, s) for chunk in self._chunks(items)]
            else:
                tasks += [("episode", key, pol, s, seed, snap) for key, pol, seed, snap in items]
        # Largest flocks first: better balance over the workers (the sort is stable).
        size_of = {"episode": 3, "episodes": 2}
        tasks.sort(key=lambda t: -self.cfg.sizes[t[size_of[t[0]]]].N)
        total = sum(len(p) for p in per_size)
        for done, (key, rew, term, busy) in enumerate(self._results(tasks), 1):
            rewards[key] = rew
            terminated[key] = term
            self.busy_s += busy
            if callback is not None:
                callback(done, total)
        self.episodes += total
        return rewards, terminated

    def _chunks(self, items: list[tuple]) -> list[list[tuple]]:
        # About equal batches of at most batch_cap episodes, and at least one per worker
        # while each keeps >= 2 episodes (a batch of one gains nothing).
        n = len(items)
        count = max(-(-n // self.batch_cap), min(self.workers, n // 2))
        bounds = np.linspace(0, n, count + 1).round().astype(int)
        return [items[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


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


__all__ = ["BATCH_CAP", "Evaluator", "evaluate_candidates", "init_worker", "law_policy", "run_task"]
