r"""The fitness of an ES candidate is the task's evaluation; the families it searches.

**Fitness.** A candidate ``x`` of a :class:`Family` becomes one shared policy
``family.policy(x, v0)`` applied to every bird, and is scored by the evaluation's own
policy path (:func:`baselines.evaluate.run.run_policy`: the reference law's warm-start
snapshot of that size and seed, a burn-in under the candidate itself, then the measured
episode), on the task's evaluation config (``configs/eval/flock_v2.yaml`` by default, with
the ES config's ``eval_overrides``) and on the generation's seeds at every size. Its
fitness is the evaluation's reward of it: the mean over sizes of the seed-mean episode
reward (:func:`baselines.evaluate.report.aggregate` / ``summarize``), exactly what
:func:`baselines.score.score` reports for the same policy on the same seeds (tested).
Nothing of the protocol is re-implemented here: the jobs are
:func:`baselines.evaluate.run.make_jobs`'s, run through :func:`run_policy`.

**Lock step.** The runs of the flocks of at most :data:`flockenv.env.batch.BATCH_MAX_N`
birds (3^3) of one call -- every candidate on every seed -- run as one lock-step batch
per worker (:func:`baselines.evaluate.run.run_policy_batch`: one batched physics call per
step for all of them, burn-ins together, then episodes); the long boxes run one job
each. The records are bitwise those of one :func:`baselines.evaluate.run.run_policy` per job
(tested), so batching changes only the wall time (``benchmarks/bench_es_fitness.py``).

**Paired ranking.** Every candidate of a generation runs on the same seeds (common
random numbers). The per-seed mean reward over the candidates is then a common offset
of every candidate's seed-averaged reward, so ranking on the seed-averaged reward is
ranking on the paired differences.

**Families** (:data:`FAMILIES`; the optimiser code is the same for all):

* ``poly``: :class:`agents.laws.PolynomialLaw`, ``f = sum_k c_k |v| (1 - u^2)^k``
  (``degree`` coefficients). ``zero``: all ``c_k = 0``; ``linear``: ``c_1 = 0.1`` (the
  quartic law, whose slope at ``v0`` is the linear law's with ``g = 0.1``; the exact
  linear law is not in the family).
* ``mlp``: :class:`SpeedMLP`, ``f = a_scale * (v0_i / v0) * W3 . tanh(W2 tanh(W1 z + b1)
  + b2) + b3``, ``z = input_scale * (u - 1)``, ``u = |v_i| / v0_i``, hidden ``[8, 8]``,
  ``a_scale = 0.02`` (force units), numpy; the linear start is fitted at the family's
  ``v0`` (0.1, the task's). Both starts keep the hidden layers at a fixed
  seeded draw (``SeedSequence(0)``, scaled ``1/sqrt(fan_in)``); ``zero`` sets the output
  layer to zero (zero force); ``linear`` sets it by least squares to the linear law
  ``2 g (v0 - |v|)``, ``g = 0.1``, on 201 speeds ``u in [0.5, 1.5]``.
* ``actor``: :class:`agents.es.actor.ActorFamily`, the PPO runs' actor network (its
  inputs, standardisation, ``net_arch``, ``tanh`` and action scale; module
  :mod:`agents.es.actor`). Its policies carry ``env_kwargs`` (the PPO runs' observation
  layout), which :meth:`Evaluator.config` passes to the evaluation as the policy's env.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from agents.es.actor import ActorFamily, actor_shapes, unpack
from agents.laws import PolynomialLaw
from baselines.controllers import controller_label
from baselines.evaluate import run as eval_run
from baselines.evaluate.config import EvalConfig
from baselines.evaluate.report import aggregate, summarize
from flockenv.config import apply_overrides, load_yaml_mapping, resolve_config
from flockenv.env.batch import BATCH_MAX_N
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import JobPool, RayPool, check_backend, make_pool

LINEAR_G = 0.1  # the linear start's gain (1/time)


# ------------------------------------------------------------------------- families
class Family(Protocol):
    """A parametric shared speed controller."""

    name: str
    dim: int

    def x0(self, start: str) -> np.ndarray:
        """The start vector (``"zero"``: no force; ``"linear"``: the linear law)."""

    def policy(self, x: np.ndarray, v0: float) -> Callable[[np.ndarray], np.ndarray]:
        """The policy of ``x``: observations ``(N, k)`` -> forces ``(N, 1)``."""

    def describe(self, x: np.ndarray) -> dict[str, Any]:
        """JSON-ready description of ``x``."""


@dataclass(frozen=True)
class PolyFamily:
    """:class:`agents.laws.PolynomialLaw` with ``degree`` coefficients."""

    degree: int = 3
    name: str = "poly"

    @property
    def dim(self) -> int:
        """Number of coefficients."""
        return int(self.degree)

    def x0(self, start: str) -> np.ndarray:
        """``zero``: no force; ``linear``: ``c_1 = 0.1`` (module docstring)."""
        x = np.zeros(self.dim)
        if start == "linear":
            x[0] = LINEAR_G
        return x

    def policy(self, x: np.ndarray, v0: float) -> PolynomialLaw:
        """The law of ``x`` at the env's ``v0``."""
        return PolynomialLaw(np.asarray(x, dtype=np.float64), v0=v0)

    def describe(self, x: np.ndarray) -> dict[str, Any]:
        """The coefficients."""
        return {
            "family": "poly",
            "coeffs": [float(c) for c in x],
            "law": "agents.laws.PolynomialLaw",
        }


class SpeedMLP:
    """A picklable numpy MLP of the bird's own speed ``u`` (:class:`MLPFamily`)."""

    def __init__(
        self, x: np.ndarray, hidden: Sequence[int], a_scale: float, input_scale: float, v0: float
    ) -> None:
        self.x = np.asarray(x, dtype=np.float64).copy()
        self.hidden = tuple(int(h) for h in hidden)
        self.a_scale, self.input_scale, self.v0 = float(a_scale), float(input_scale), float(v0)
        self.layers = unpack_mlp(self.x, self.hidden)

    def features(self, u: np.ndarray) -> np.ndarray:
        """The last hidden layer's activations at speeds ``u`` (any 1-d array)."""
        h = (self.input_scale * (np.asarray(u, dtype=np.float64) - 1.0))[:, None]
        for w, b in self.layers[:-1]:
            h = np.tanh(h @ w.T + b)
        return h

    def force_u(self, u: np.ndarray, ref: np.ndarray | float = 1.0) -> np.ndarray:
        """Forces ``(n,)`` at speeds ``u`` and reference ratios ``ref = v0_i / v0``."""
        w, b = self.layers[-1]
        return self.a_scale * np.asarray(ref) * (self.features(u) @ w.T + b)[:, 0]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` from observations (columns ``u``, ``v0_i / v0``)."""
        obs = np.asarray(obs, dtype=np.float64)
        return self.force_u(obs[:, 0], obs[:, 1])[:, None]


def mlp_shapes(hidden: Sequence[int]) -> list[tuple[int, int]]:
    """(out, in) of every layer of ``1 -> hidden... -> 1``."""
    return actor_shapes(1, hidden)


def unpack_mlp(x: np.ndarray, hidden: Sequence[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``x`` as ``[(W, b), ...]``, packed layer by layer as ``W (row-major), b``."""
    return unpack(x, mlp_shapes(hidden), what="mlp", detail=f"hidden={list(hidden)}")


@dataclass(frozen=True)
class MLPFamily:
    """A ``1 -> hidden -> 1`` tanh MLP of ``u`` (module docstring)."""

    hidden: tuple = (8, 8)
    a_scale: float = 0.02
    input_scale: float = 2.0
    v0: float = 0.1
    name: str = "mlp"

    @property
    def dim(self) -> int:
        """Number of parameters."""
        return sum(o * n + o for o, n in mlp_shapes(self.hidden))

    @property
    def n_out(self) -> int:
        """Parameters of the output layer (the last ones of ``x``)."""
        return int(self.hidden[-1]) + 1

    def x0(self, start: str) -> np.ndarray:
        """Seeded hidden layers; output zero (``zero``) or fitted to linear (``linear``)."""
        rng = np.random.default_rng(np.random.SeedSequence(0))
        parts = []
        for o, n in mlp_shapes(self.hidden)[:-1]:
            parts += [rng.standard_normal(o * n) / math.sqrt(n), np.zeros(o)]
        x = np.concatenate([*parts, np.zeros(self.n_out)])
        if start == "linear":
            u = np.linspace(0.5, 1.5, 201)
            feats = SpeedMLP(x, self.hidden, self.a_scale, self.input_scale, 1.0).features(u)
            design = self.a_scale * np.hstack([feats, np.ones((len(u), 1))])
            target = 2.0 * LINEAR_G * self.v0 * (1.0 - u)  # 2 g (v0 - |v|), force units
            coef, *_ = np.linalg.lstsq(design, target, rcond=None)
            x[-self.n_out :] = coef
        return x

    def policy(self, x: np.ndarray, v0: float) -> SpeedMLP:
        """The network of ``x``."""
        # a_scale is in force units (the task's v0 = 0.1: the family's v0, which the
        # linear start is fitted at); the env's v0 enters only through u = |v| / v0_i.
        return SpeedMLP(x, self.hidden, self.a_scale, self.input_scale, v0)

    def describe(self, x: np.ndarray) -> dict[str, Any]:
        """Architecture and parameters."""
        return {
            "family": "mlp",
            "hidden": list(self.hidden),
            "a_scale": self.a_scale,
            "input_scale": self.input_scale,
            "v0": self.v0,
            "params": [float(v) for v in x],
        }


FAMILIES: dict[str, type] = {"poly": PolyFamily, "mlp": MLPFamily, "actor": ActorFamily}


def make_family(name: str, options: Mapping[str, Any] | None = None) -> Any:
    """The family ``name`` with ``options``.

    ``poly``: ``degree``; ``mlp``: ``hidden``, ``a_scale``, ``input_scale``, ``v0``;
    ``actor``: ``train_config``, ``center``, ``scale`` (:class:`agents.es.actor.ActorFamily`).
    """
    opts = dict(options or {})
    if "hidden" in opts:
        opts["hidden"] = tuple(int(h) for h in opts["hidden"])
    return FAMILIES[name](**opts)


# ------------------------------------------------------------------------- evaluation
class Evaluator:
    """Scores candidate policies by the evaluation's policy path (module docstring).

    Args:
        eval_config: the evaluation YAML (the task's).
        overrides: ``key=value`` overrides of it.
        sizes: flock sizes (``None``: the evaluation's).
        workers: processes (a :class:`~flockenv.parallel.JobPool`, open across calls
            inside ``with``); with ``backend="ray"``, the CPUs of a Ray instance started
            here and the number of lock-step batches a call's small flocks are split into.
        batched: run the small flocks of a call in lock step (:meth:`groups`,
            :func:`baselines.evaluate.run.run_policy_batch`); ``False``: one
            :func:`baselines.evaluate.run.run_policy` per job. The records are bitwise the
            same either way (tested); only the wall times differ.
        backend: ``"local"`` (spawned processes) or ``"ray"``
            (:class:`~flockenv.parallel.RayPool`: the same jobs as Ray tasks, for a
            cluster). The records do not depend on it (tested).
        address: the Ray cluster to join (``"auto"``, ``"host:6379"``); ``None`` starts a
            local instance of ``workers`` CPUs. Only with ``backend="ray"``.

    On a cluster, each node computes the warm starts its runs need into its own
    ``FLOCKENV_CACHE`` (or reads them from a shared one): the same snapshots, since a
    warm start is a function of its config and seed.
    """

    def __init__(
        self,
        eval_config: str,
        overrides: Sequence[str] = (),
        sizes: Sequence[Any] | None = None,
        workers: int = 1,
        batched: bool = True,
        backend: str = "local",
        address: str | None = None,
    ) -> None:
        check_backend(backend, address)  # before any warm start, not when the pool opens
        self.backend = backend
        self.address = address
        self.batched = bool(batched)
        data = load_yaml_mapping(resolve_config(eval_config))
        apply_overrides(data, list(overrides))
        if sizes is not None:
            data["sizes"] = list(sizes)
        data["sizes"] = [
            {k: v for k, v in z.items() if k != "seeds"} if isinstance(z, Mapping) else z
            for z in data.get("sizes") or EvalConfig.sizes
        ]
        self._tmp = tempfile.mkdtemp(prefix="flockenv-es-")
        data["output"] = self._tmp
        data["workers"] = int(workers)
        base = EvalConfig.from_dict(data)
        ref = base.reference_spec()
        data["controllers"] = [dict(ref)]  # only its warm start is used
        data["reference"] = controller_label(ref)
        self.data = data
        self.base = EvalConfig.from_dict(data)
        self.workers = int(workers)
        self.pool: JobPool | RayPool | None = None
        self.v0 = float(self.base.policy_env_config(self.base.sizes[0], 0, 1).v0)

    def __enter__(self) -> Evaluator:
        pool = make_pool(self.backend, self.workers, self.base.threads_per_worker, self.address)
        self.pool = pool.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.pool is not None:
            self.pool.__exit__(*exc)
            self.pool = None

    def config(self, policies: Sequence[Any], seeds: Sequence[int]) -> EvalConfig:
        """The evaluation of ``policies`` (labels ``c0, c1, ...``) on ``seeds``.

        A policy with an ``env_kwargs`` attribute (the ``actor`` family's) runs in the
        evaluation's env with those arguments (its observation layout).
        """
        data = dict(self.data)
        data["seeds"] = [int(s) for s in seeds]
        data["policies"] = [
            {"policy": p, "label": f"c{i}", "env": dict(getattr(p, "env_kwargs", {}) or {})}
            for i, p in enumerate(policies)
        ]
        return EvalConfig.from_dict(data)

    def _map(self, fn: Callable[[Any], Any], jobs: Sequence[Any]) -> list[Any]:
        if self.pool is None:
            with self:
                return self._map(fn, jobs)
        out: list[Any] = [None] * len(jobs)
        for i, res in self.pool.imap(fn, jobs):
            out[i] = res
        return out

    def groups(self, jobs: Sequence[Mapping[str, Any]]) -> list[list[int]]:
        """Indices of ``jobs`` as the pool runs them (:func:`baselines.evaluate.run.batches`).

        Flocks of at most :data:`flockenv.env.batch.BATCH_MAX_N` birds run in lock step,
        split into one batch per worker (all candidates x seeds of a size at once when
        ``batched`` is on); larger flocks run one job each.
        """
        if not self.batched:
            return [[i] for i in range(len(jobs))]
        small = sum(1 for j in jobs if j["N"] <= BATCH_MAX_N)
        per = max(1, math.ceil(small / max(1, self.workers)))
        return eval_run.batches(jobs, per, BATCH_MAX_N)

    def evaluate(
        self, policies: Sequence[Any], seeds: Sequence[int]
    ) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Rewards and their seed noise of every policy on ``seeds`` (every size).

        Returns:
            ``(reward, reward_se, records)``: the evaluation's size-averaged reward of
            each policy (``summarize``'s ``reward``, ``reward_se``), and the run records.
        """
        cfg = self.config(policies, seeds)
        jobs = [j for j in eval_run.make_jobs(cfg) if "policy" in j]
        # The reference warm starts first, one per (size, seed): cached on disk, so the
        # candidates' runs read them instead of computing the same state concurrently.
        warm = {}
        for j in jobs:
            warm.setdefault((j["size"], j["seed"]), j["env"])
        self._map(warm_start, list(warm.values()))
        groups = self.groups(jobs)
        records: list[Any] = [None] * len(jobs)
        for idx, recs in zip(
            groups, self._map(run_candidates, [[jobs[i] for i in g] for g in groups]), strict=True
        ):
            for i, rec in zip(idx, recs, strict=True):
                records[i] = rec
        labels = [p.label for p in cfg.policies]
        rows = aggregate(records, [z.label for z in cfg.sizes], labels)
        summary = {s["label"]: s for s in summarize(rows, labels)}
        reward = np.array([summary[lab]["reward"] for lab in labels])
        se = np.array([summary[lab]["reward_se"] for lab in labels])
        return reward, se, records


def warm_start(env: Mapping[str, Any]) -> None:
    """Compute (or read) the warm-start snapshot of one run's env (cached on disk)."""
    from flockenv.env.flock import FlockParallelEnv

    e = FlockParallelEnv(FlockEnvConfig.from_dict(dict(env)))
    e.snapshot(0)
    e.close()


def run_candidates(group: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One job (:func:`run_candidate`) or a lock-step batch of one size's jobs.

    The batch is :func:`baselines.evaluate.run.run_policy_batch` (records bitwise
    :func:`baselines.evaluate.run.run_policy`'s but the wall times).
    """
    if len(group) == 1:
        return [run_candidate(group[0])]
    try:
        return eval_run.run_policy_batch(group)
    finally:
        eval_run.clear_policy_cache()


def run_candidate(job: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`baselines.evaluate.run.run_policy` of one job, then forget the resolved policy.

    ``eval_run`` keeps every resolved policy of a process; candidates are used once.
    """
    try:
        return eval_run.run_policy(job)
    finally:
        eval_run.clear_policy_cache()


__all__ = [
    "FAMILIES",
    "LINEAR_G",
    "Evaluator",
    "Family",
    "MLPFamily",
    "PolyFamily",
    "SpeedMLP",
    "make_family",
    "run_candidate",
    "run_candidates",
    "unpack_mlp",
    "warm_start",
]
