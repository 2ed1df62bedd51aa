r"""Evaluation of controllers at unseen flock sizes: plan, episode jobs, aggregate.

Part of ``flockenv analyze`` (:mod:`agents.analyze`, unless ``--no-eval``):
:func:`evaluate` gives one ``evaluation`` object per analysed controller (keys:
:mod:`agents.analyze.report`).

Evaluation
----------
Each analysed controller runs on its env: the config's ``env`` with the controller's
``LoadedPolicy.env_kwargs`` on top (a PPO policy brings its ``features``, ``substeps``,
``a_max``, ...). The ``evaluation.baselines`` run on the same physics (identical env
minus the observation-only keys ``features``, ``speed_obs_max``, ``obs_dtype``; runs
shared between controllers with the same physics are done once). For every size of
``evaluation.sizes`` (default ``5^3, 7^3, 10^3`` and the elongated ``40x5x5``: none
of them a training size; the law search and PPO both train on ``3^3, 4^3`` and
``32x4x4``) and seed of
``evaluation.seeds``:

1. **Same start for everyone**: the env's warm start (default: the marginal law
   ``lam = 0.1`` for ``warm_start_time = 100`` time units, cached on disk), snapshot
   seed = the run's seed, so all controllers of a (size, seed) start from one state.
2. **Burn-in**: ``burn_in_time`` time units (100; ``>= 2 / (2 g)`` for ``g >= 0.01``)
   under the controller, discarded. Then ``measure_time`` (200) time units, continued
   from the burned-in state (``reset(options={"state": ...})``, the noise stream goes
   on; a policy that observes ``time`` sees its clock restart), measured with
   :func:`flockenv.rollout.run_episode` with a
   :class:`~flockenv.rollout.SpeedHistogram`: episode means of the reward, ``s / v0``,
   ``Phi``, the drift penalty, ``xi / L`` (refreshes every ``corr_every`` steps; an
   episode with no refresh scores the ``xi`` in force, never 0: see
   :mod:`flockenv.rollout`) and the histogram of single-bird speeds ``|v_i| / v0_i``
   after every ``speed_every``-th env step (bins :data:`flockenv.rollout.SPEED_BINS`).

Per (controller, size) the seeds are averaged (``*_sd``: their standard deviation) and
the histograms summed; ``speed_std`` is the histogram's standard deviation with
Sheppard's correction (``- w^2 / 12``, ``w`` the bin width). For linear baselines
``s_eq7`` is the eq. (7) typical speed ``(v0 / 2)(1 + sqrt(1 + 4 T / (N g v0^2)))``
(fixed-network theory, single physics step; a guide, not a fit). Jobs run through
:func:`flockenv.parallel.run_jobs` in ``workers`` spawned processes
(``threads_per_worker`` numba threads each; ``workers = 1``: in this process, with the
numba thread count set for the run and restored); PPO models are loaded inside the
workers (one torch thread).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.analyze.config import AnalyzeConfig, load, policy_env
from agents.policies import LoadedPolicy
from baselines.evaluate import SizeSpec
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import run_jobs
from flockenv.rollout import SPEED_BINS, SpeedHistogram, run_episode

#: Env arguments that change only the observations, not the dynamics.
OBS_ONLY_KEYS = ("features", "speed_obs_max", "obs_dtype")


def _physics_key(env: Mapping[str, Any]) -> str:
    return json.dumps(
        {k: v for k, v in sorted(env.items()) if k not in OBS_ONLY_KEYS},
        sort_keys=True,
        default=str,
    )


def _run_env(
    base: Mapping[str, Any], size: SizeSpec, seed: int, cache_dir: str | None
) -> dict[str, Any]:
    env = {**base, **size.env_kwargs(), "warm_start_seed": int(seed), "snapshot_dir": cache_dir}
    return FlockEnvConfig.from_dict(env).to_dict()


def _steps(env: Mapping[str, Any], t: float) -> int:
    cfg = FlockEnvConfig.from_dict(env)
    return int(round(t / (cfg.dt * cfg.substeps)))


def plan_evaluation(
    cfg: AnalyzeConfig, policies: Sequence[LoadedPolicy]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The evaluation's groups (one per distinct physics) and its episode jobs.

    Returns:
        ``(groups, jobs)``: a group is ``{"env", "members": [(spec, label, role)],
        "subjects": [controller index]}``; a job is one (controller, size, seed) run.
    """
    e = cfg.evaluation
    groups: dict[str, dict[str, Any]] = {}
    for idx, pol in enumerate(policies):
        env = policy_env(cfg, pol)
        key = _physics_key(env)
        grp = groups.setdefault(key, {"env": env, "members": {}, "subjects": []})
        grp["subjects"].append(idx)
        grp["members"].setdefault(pol.spec, {"spec": pol.spec, "label": pol.label, "env": env})
    for grp in groups.values():
        for spec in e.baselines:
            bl = load(str(spec), v0=cfg.v0)
            benv = {**grp["env"], "features": []}
            grp["members"].setdefault(bl.spec, {"spec": bl.spec, "label": bl.label, "env": benv})
    jobs = []
    for gi, grp in enumerate(groups.values()):
        for m in grp["members"].values():
            burn = _steps(m["env"], e.burn_in_time)
            measure = max(1, _steps(m["env"], e.measure_time))
            for size in e.sizes:
                for seed in e.seeds:
                    env = _run_env(m["env"], size, seed, cfg.cache_dir)
                    n = size.N
                    jobs.append(
                        {
                            "group": gi,
                            "spec": m["spec"],
                            "label": m["label"],
                            "v0": cfg.v0,
                            "size": size.label,
                            "L": size.L,
                            "N": n,
                            "seed": int(seed),
                            "env": env,
                            "burn_steps": burn,
                            "measure_steps": measure,
                            "speed_every": int(e.speed_every),
                            "cost": n * (burn + measure) * env["substeps"],
                        }
                    )
    jobs.sort(key=lambda j: -j["cost"])  # longest first: load balance
    return list(groups.values()), jobs


_POLICY_CACHE: dict[tuple[str, float], LoadedPolicy] = {}


def _worker_policy(spec: str, v0: float) -> LoadedPolicy:
    key = (spec, v0)
    if key not in _POLICY_CACHE:
        _POLICY_CACHE[key] = load(spec, v0=v0)
    return _POLICY_CACHE[key]


def snapshot_job(env: Mapping[str, Any]) -> str:
    """Thermalise (or read from the cache) the warm-start snapshot of one run's env."""
    from flockenv.env.flock import FlockParallelEnv

    cfg = FlockEnvConfig.from_dict(env)
    if cfg.warm_start != "none":
        FlockParallelEnv(cfg).snapshot(0)
    return cfg.warm_start


def episode_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One (controller, size, seed) run: burn-in, then the measured episode.

    Both are :func:`flockenv.rollout.run_episode` calls with a
    :class:`~flockenv.rollout.SpeedHistogram`; the measured one continues from the
    burned-in state. If the burn-in terminates (unstable), its record is returned.
    """
    from flockenv.env.flock import FlockParallelEnv

    policy = _worker_policy(job["spec"], float(job["v0"]))
    t0 = time.perf_counter()
    env = FlockParallelEnv(FlockEnvConfig.from_dict(job["env"]))
    seed = int(job["seed"])
    every = int(job["speed_every"])
    options = None
    rec = None
    if job["burn_steps"] > 0:
        env.max_cycles = int(job["burn_steps"])
        rec = run_episode(policy, env, seed=seed, accumulators=[SpeedHistogram(every)])
        options = {"state": env.sim.get_state()}
    if rec is None or not rec["terminated"]:
        env.max_cycles = int(job["measure_steps"])
        rec = run_episode(
            policy, env, seed=seed, options=options, accumulators=[SpeedHistogram(every)]
        )
    env.close()
    out = {k: job[k] for k in ("group", "spec", "label", "size", "L", "N", "seed")}
    out.update(rec)
    out["speed_hist"] = np.asarray(rec["speed_hist"]).tolist()
    out["wall"] = time.perf_counter() - t0
    return out


def _init_torch() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is installed with the train extra
        pass


def _run_jobs(cfg: AnalyzeConfig, fn: Any, items: Sequence[Any], progress: bool, desc: str) -> list:
    """``[fn(x) for x in items]`` in ``cfg.workers`` processes (order kept; see ``run_jobs``).

    Never more processes than items; one process runs in this one. Worker processes
    also get one torch thread (:func:`_init_torch`); this process's torch is left alone.
    """
    workers = min(int(cfg.workers), max(1, len(items)))
    return run_jobs(
        fn,
        items,
        workers=workers,
        threads=int(cfg.threads_per_worker),
        progress=progress,
        desc=desc,
        initializer=_init_torch if workers > 1 else None,
    )


def _hist_stats(hist: np.ndarray) -> tuple[float | None, float | None]:
    tot = hist.sum()
    if tot == 0:
        return None, None
    centres = 0.5 * (SPEED_BINS[1:] + SPEED_BINS[:-1])
    w = float(SPEED_BINS[1] - SPEED_BINS[0])
    mean = float(centres @ hist / tot)
    var = float(((centres - mean) ** 2) @ hist / tot) - w * w / 12.0
    return mean, math.sqrt(max(var, 0.0))


def _eq7(spec: str, n: int, env: Mapping[str, Any]) -> float | None:
    from agents.policies import parse_baseline
    from flockenv.theory.linear import linear_typical_speed

    if not spec.startswith("baseline:"):
        return None
    params = parse_baseline(spec)
    if params["name"] != "linear" or params.get("g", 0) <= 0:
        return None
    cfg = FlockEnvConfig.from_dict(env)
    return float(linear_typical_speed(n, params["g"], cfg.T, cfg.v0) / cfg.v0)


def aggregate_runs(
    records: Sequence[Mapping[str, Any]], sizes: Sequence[SizeSpec]
) -> list[dict[str, Any]]:
    """Rows per size (in ``sizes`` order) of one controller's runs: seed means and histograms."""
    rows = []
    for size in sizes:
        rs = sorted((r for r in records if r["size"] == size.label), key=lambda r: r["seed"])
        if not rs:
            continue
        row: dict[str, Any] = {
            "size": size.label,
            "N": size.N,
            "L": size.L,
            "seeds": len(rs),
            "steps": int(rs[0]["steps"]),
        }
        for key in ("s_over_v0", "s_std", "xi_over_L", "polarization", "reward", "drift_penalty"):
            vals = np.array([r[key] for r in rs], dtype=float)
            row[key] = float(vals.mean())
            if key in ("s_over_v0", "xi_over_L", "reward"):
                row[key + "_sd"] = float(vals.std(ddof=1)) if len(vals) > 1 else 0.0
        hist = np.sum([np.asarray(r["speed_hist"], dtype=np.int64) for r in rs], axis=0)
        row["speed_mean"], row["speed_std"] = _hist_stats(hist)
        row["speed_hist"] = hist.tolist()
        row["terminated"] = any(bool(r["terminated"]) for r in rs)
        rows.append(row)
    return rows


def evaluate(
    cfg: AnalyzeConfig, policies: Sequence[LoadedPolicy], progress: bool = True
) -> list[dict[str, Any]]:
    """Run the evaluation; returns one ``evaluation`` object per policy (module docstring).

    Args:
        cfg: the analysis config (``env``, ``evaluation``, ``workers``, ...).
        policies: the analysed controllers.
        progress: progress bars on stderr.
    """
    groups, jobs = plan_evaluation(cfg, policies)
    snaps = list({json.dumps(j["env"], sort_keys=True): j["env"] for j in jobs}.values())
    _run_jobs(cfg, snapshot_job, snaps, progress, "warm starts")
    records = _run_jobs(cfg, episode_job, jobs, progress, "analyze")
    e = cfg.evaluation
    protocol = {
        "warm_start": {
            k: v
            for k, v in jobs[0]["env"].items()
            if k.startswith("warm_start") and k != "warm_start_seed"
        },
        "burn_in_time": e.burn_in_time,
        "measure_time": e.measure_time,
        "seeds": list(e.seeds),
        "speed_every": e.speed_every,
        "sizes": [s.label for s in e.sizes],
    }
    out: list[dict[str, Any]] = [None] * len(policies)  # type: ignore[list-item]
    for gi, grp in enumerate(groups):
        results = []
        subject_specs = {policies[i].spec for i in grp["subjects"]}
        for m in grp["members"].values():
            recs = [r for r in records if r["group"] == gi and r["spec"] == m["spec"]]
            rows = aggregate_runs(recs, e.sizes)
            for row in rows:
                row["s_eq7"] = _eq7(m["spec"], row["N"], m["env"])
            results.append(
                {
                    "label": m["label"],
                    "spec": m["spec"],
                    "role": "subject" if m["spec"] in subject_specs else "baseline",
                    "sizes": rows,
                }
            )
        ev = {
            "env": {k: v for k, v in grp["env"].items()},
            "protocol": protocol,
            "speed_bins": SPEED_BINS.tolist(),
            "results": results,
        }
        for i in grp["subjects"]:
            out[i] = ev
    return out


__all__ = [
    "OBS_ONLY_KEYS",
    "aggregate_runs",
    "episode_job",
    "evaluate",
    "plan_evaluation",
    "snapshot_job",
]
