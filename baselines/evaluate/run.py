r"""How an evaluation runs: its jobs, one run, and all runs in parallel.

* :func:`make_jobs` -- one picklable job per (controller or policy, size, seed) of an
  :class:`~baselines.evaluate.config.EvalConfig`, longest first;
* :func:`run_one` -- one job: warm start, then one episode through the project's episode
  loop (:func:`flockenv.rollout.run_episode` with :class:`~flockenv.rollout.HalfMeans`);
* :func:`run_policy` -- one job of a policy that is not a built-in law: the reference's
  warm start, a burn-in under the policy, then the measured episode;
* :func:`probe_policies` -- every policy called once on a small flock (a bad output fails
  before the evaluation runs);
* :func:`run_batch` -- several jobs of one size: their warm starts, then their episodes
  in lock step (:func:`flockenv.rollout.run_episodes_batched`), records bitwise those of
  :func:`run_one` except the wall times;
* :func:`run_policy_batch` -- several policy jobs of one size: burn-ins, then episodes,
  each in lock step; records bitwise those of :func:`run_policy` except the wall times;
* :func:`batches` -- the jobs grouped into such batches (``batch`` of the config);
* :func:`run_all` -- every job (or batch) through the project's job runner
  (:func:`flockenv.parallel.run_jobs`), logging each record to ``runs.jsonl`` as it
  finishes; with ``resume``, an evaluation continues in its output folder (the runs
  recorded for unchanged jobs are kept, the others run; :func:`job_fingerprint`).

Protocol of one run (controller, ``L``, seed):

1. **Warm start.** The flock is thermalised from the paper's lattice under the
   engine's built-in law equivalent to the controller (linear, marginal, quartic or
   none), for ``max(min_time, relax_factor / (2 g))`` time units (linear/quartic: the
   uniform speed mode relaxes at rate ``2 g``) or ``marginal_time``, capped at
   ``max_particle_steps / N`` steps but never below ``min_time``. Capped runs are
   flagged: their group speed has not reached its stationary value (for weak ``g``
   it is still rising from ``v0``, so their drift penalty is *under*-estimated -- the
   flag marks results that favour linear control, not marginal). The state is
   cached on disk (:mod:`flockenv.env.snapshots`).
2. **Episode.** The controller drives the env (``step_array``; with ``substeps = 1`` the
   same dynamics as the built-in law) for ``clip(particle_steps / N, min_steps,
   max_steps)`` steps; per-step rewards, ``s/v0`` and ``Phi`` are averaged over the
   episode, ``xi/L`` over its refreshes (every ``corr_every`` steps). First- and
   second-half means of ``s`` and ``xi`` are kept as a stationarity check. An episode
   (or half) with no ``xi`` refresh scores the ``xi/L`` in force -- the last refresh, or
   the value computed at the reset -- as :mod:`flockenv.rollout` defines it (before the
   move onto that loop such an interval scored 0.0).

The reward of each run is the episode mean of the env's per-step reward (the
default ``w_corr``/``w_drift`` of :class:`~flockenv.env.config.FlockEnvConfig`
unless the config's ``env:`` section overrides them).

Protocol of a policy's run (``policies:`` / ``--policy``; :mod:`baselines.policy_spec`).
No controller is scored from another's stationary state, so a policy that is not a
built-in law (it has no engine twin to thermalise under) gets its own:

1. **Start.** The warm-start snapshot of the reference controller's run of the same size
   and seed (the task's warm start: for ``flock_v2`` the marginal law ``lam = 0.01``
   for 200 time units, the env's own default), with a fresh noise stream from the seed.
2. **Burn-in.** ``thermalize.policy_time`` time units (default the longest built-in warm
   start without ``g``, ``max(min_time, marginal_time)``; capped as a warm start) under
   the policy itself, through the env (``step_array``), discarded; recorded as
   ``burn_in_time``, ``burn_in_steps``, ``burn_in_capped``, ``burn_in_terminated``.
   Only its end state is used, so it runs *state-only* (:mod:`flockenv.rollout`): no
   ``xi``, no rewards -- the same trajectory, at about a fifth less time for the long
   box. Should it become unstable, its record is the run's (``burn_in_terminated``), so
   it is run again from the start with ``xi`` and rewards: the same steps, now scored.
   A factory policy other than a built-in controller runs its burn-in scored from the
   start (it holds the env and could read ``xi``).
3. **Episode.** Continued from the burned-in state (``reset(options={"state": ...})``,
   the noise stream goes on), measured as a built-in's episode, of the same length in
   time. A policy with its own env arguments (a PPO run's ``features``, ``substeps``,
   ``a_max``) runs in the evaluation's env with those on top; a ``substeps`` other than
   the evaluation's rescales the episode, the burn-in and ``corr_every`` (unless given)
   to the same times.

A factory policy (``module:make(env)``) is called once per run, before the burn-in.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from baselines.controllers import controller_label, make_controller
from baselines.evaluate.config import EvalConfig
from baselines.policy_spec import PolicyError, PolicySpec, ResolvedPolicy, resolve_policy
from flockenv.config import ConfigError
from flockenv.env.config import FlockEnvConfig
from flockenv.io import json_safe, write_atomic
from flockenv.parallel import run_jobs
from flockenv.rollout import HalfMeans, check_policy, run_episode, run_episodes_batched


def make_jobs(cfg: EvalConfig) -> list[dict[str, Any]]:
    """The jobs of ``cfg``: one per (controller, size, seed), the most expensive first.

    Each job is a plain dict (picklable for the worker processes): the controller spec
    and label, the size (``L``, ``N``, ``size`` label), ``seed``, episode ``steps``, the
    run's env config (``env``, a dict), ``therm_target`` and a rough ``cost`` in seconds.
    """
    jobs = []
    for spec in cfg.controllers:
        target = cfg.thermalize.target(spec)
        for size in cfg.sizes:
            n = size.N
            steps = cfg.episode.steps(n)
            for seed in cfg.seeds_of(size):
                env_cfg = cfg.env_config(size, spec, int(seed), steps)
                jobs.append(
                    {
                        "controller": dict(spec),
                        "label": controller_label(spec),
                        "L": size.L,
                        "N": n,
                        "size": size.label,
                        "seed": int(seed),
                        "steps": steps,
                        "env": env_cfg.to_dict(),
                        "therm_target": target,
                        # Rough cost in seconds: particle-steps plus per-step overhead.
                        "cost": n * (steps + env_cfg.warm_start_steps) / 3e6 + 6e-5 * steps,
                    }
                )
    if cfg.policies:
        ref = cfg.reference_spec()
        ref_target = cfg.thermalize.target(ref)
    for pol in cfg.policies:
        for size in cfg.sizes:
            n = size.N
            steps = cfg.episode.steps(n)
            for seed in cfg.seeds_of(size):
                env_cfg = cfg.policy_env_config(size, int(seed), steps)
                burn = cfg.policy_burn_in(size, pol, env_cfg.dt)
                target = pol.burn_in_time
                if target is None:
                    target = cfg.thermalize.policy_target()
                jobs.append(
                    {
                        "policy": pol,
                        "controller": {"name": pol.kind},
                        "label": pol.label,
                        "L": size.L,
                        "N": n,
                        "size": size.label,
                        "seed": int(seed),
                        "steps": steps,
                        "env": env_cfg.to_dict(),
                        "start": controller_label(ref),
                        "therm_target": ref_target,
                        "burn_in_physics_steps": burn,
                        "burn_in_target": float(target),
                        "burn_in_capped": burn < int(round(target / env_cfg.dt)),
                        # Physics of warm start, burn-in and episode, plus a Python call
                        # per decision (burn-in and episode).
                        "cost": n
                        * (steps * env_cfg.substeps + burn + env_cfg.warm_start_steps)
                        / 3e6
                        + 6e-5 * (steps + burn / env_cfg.substeps),
                    }
                )
    # Longest first: better load balance over the workers.
    return sorted(jobs, key=lambda j: -j["cost"])


def _record(
    job: Mapping[str, Any], env: Any, ep: Mapping[str, Any], wall_therm: float, wall_ep: float
) -> dict[str, Any]:
    cfg = env.config
    done = ep["steps"]
    return {
        "label": job["label"],
        "controller": job["controller"]["name"],
        "param": next((float(v) for k, v in job["controller"].items() if k != "name"), math.nan),
        "L": job["L"],
        "N": job["N"],
        "size": job["size"],
        "seed": job["seed"],
        "steps": done,
        "episode_time": done * cfg.dt * cfg.substeps,
        "therm_time": cfg.warm_start_time,
        "therm_target": job["therm_target"],
        "therm_capped": bool(cfg.warm_start_time + 1e-9 < job["therm_target"]),
        "reward": ep["reward"],
        "corr_term": ep["corr_term"],
        "drift_term": ep["drift_term"],
        "drift_penalty": ep["drift_penalty"],
        "s_over_v0": ep["s_over_v0"],
        "s_std": ep["s_std"],
        "phi": ep["polarization"],
        "xi_over_L": ep["xi_over_L"],
        "n_xi": ep["n_xi"],
        "s_first_half": ep["s_first_half"],
        "s_second_half": ep["s_second_half"],
        "xi_first_half": ep["xi_first_half"],
        "xi_second_half": ep["xi_second_half"],
        "nn_mean_end": float(env.sim.neighbour_counts.mean()),
        "terminated": ep["terminated"],
        "wall_thermalize": wall_therm,
        "wall_episode": wall_ep,
    }


def _warm_env(job: Mapping[str, Any]) -> tuple[Any, Any, float]:
    # The job's env with its warm start (cached on disk), its controller, the wall time.
    from flockenv.env.flock import FlockParallelEnv

    cfg = FlockEnvConfig.from_dict(job["env"])
    env = FlockParallelEnv(cfg)
    ctrl = make_controller(job["controller"], env=env)
    t0 = time.perf_counter()
    env.snapshot(0)
    return env, ctrl, time.perf_counter() - t0


def run_one(job: Mapping[str, Any]) -> dict[str, Any]:
    """One (controller, size, seed) run (module docstring); returns its record.

    The record: the job's identity (``label, controller, param, L, N, size, seed``), the
    episode's length (``steps``, ``episode_time``) and warm start (``therm_time``,
    ``therm_target``, ``therm_capped``), the episode means ``reward, corr_term,
    drift_term, drift_penalty, s_over_v0, s_std, phi, xi_over_L`` (and ``n_xi``, the
    refreshes), the half means ``s_first_half, s_second_half, xi_first_half,
    xi_second_half``, ``nn_mean_end`` (mean neighbour count at the end), ``terminated``
    (unstable integration) and the wall times ``wall_thermalize``, ``wall_episode``.
    """
    env, ctrl, wall_therm = _warm_env(job)
    steps = int(job["steps"])
    t1 = time.perf_counter()
    ep = run_episode(ctrl, env, seed=job["seed"], accumulators=(HalfMeans(steps),))
    return _record(job, env, ep, wall_therm, time.perf_counter() - t1)


def run_batch(jobs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Several runs at once: warm starts one by one, then the episodes in lock step.

    Each record is :func:`run_one`'s for its job, bitwise, except ``wall_episode``: the
    batch's episode wall time divided by the number of its episodes (the cost per
    episode). The jobs may differ in controller and seed; one size per batch keeps the
    episodes the same length (:func:`batches`).
    """
    warm = [_warm_env(job) for job in jobs]
    envs = [env for env, _, _ in warm]
    t1 = time.perf_counter()
    eps = run_episodes_batched(
        [ctrl for _, ctrl, _ in warm],
        envs,
        [job["seed"] for job in jobs],
        half_steps=[int(job["steps"]) for job in jobs],
    )
    wall = (time.perf_counter() - t1) / max(1, len(jobs))
    return [
        _record(job, env, ep, wall_therm, wall)
        for job, (env, _, wall_therm), ep in zip(jobs, warm, eps, strict=True)
    ]


def batches(
    jobs: Sequence[Mapping[str, Any]], batch: int, max_n: int | None = None
) -> list[list[int]]:
    """Indices of ``jobs`` in batches of at most ``batch`` with one size (``N``, steps) each.

    Jobs with more than ``max_n`` birds get a batch of their own. Policy jobs
    (:func:`run_policy_batch`) are batched with policy jobs of the same size, episode,
    burn-in and policy env arguments only. The order of the jobs is kept within a
    group, and the batches come in the order of their first job (longest first, as
    :func:`make_jobs` sorts).
    """
    groups: dict[tuple[Any, ...], list[int]] = {}
    out = []
    for i, job in enumerate(jobs):
        key: tuple[Any, ...] = (job["size"], job["N"], job["steps"])
        if "policy" in job:
            env_args = repr(sorted(job["policy"].env.items()))
            key = ("policy", *key, job["burn_in_physics_steps"], env_args)
        groups.setdefault(key, []).append(i)
    for idx in groups.values():
        per = 1 if max_n is not None and jobs[idx[0]]["N"] > max_n else int(batch)
        out += [idx[k : k + per] for k in range(0, len(idx), per)]
    return sorted(out, key=lambda b: b[0])


#: The file beside ``runs.jsonl`` that names the jobs its records belong to.
JOBS_FILE = "eval_jobs.json"
JOBS_FORMAT = "flockenv-eval-jobs/1"

Key = tuple[str, str, int]


def job_key(job: Mapping[str, Any]) -> Key:
    """``(label, size, seed)``: what names a job and its record."""
    return str(job["label"]), str(job["size"]), int(job["seed"])


def _source_digest(source: str) -> str:
    # The files a saved policy is read from: a file's bytes, or those of the files directly
    # in a folder (a PPO run, an ES run: its summary and checkpoint change while it runs).
    path = Path(source)
    h = hashlib.sha256()
    if path.is_file():
        h.update(path.read_bytes())
    elif path.is_dir():
        for f in sorted(p for p in path.iterdir() if p.is_file()):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def job_fingerprint(job: Mapping[str, Any]) -> str:
    """SHA-256 of what a job's record depends on: env, seed, protocol, the policy's files.

    The env's snapshot cache folder is left out (it does not change a run). Two jobs with
    the same key and fingerprint give the same record, so one's record can stand for the
    other's (:func:`run_all`'s ``resume``). A policy given as a Python object enters by its
    ``repr``, which usually holds its address: its runs are not resumed but run again.
    """
    plain = {k: v for k, v in job.items() if k not in ("policy", "cost")}
    # Where warm starts are cached does not change a run (the snapshots are keyed by
    # their physics and code), so --no-cache's temporary folder does not either.
    plain["env"] = {k: v for k, v in job["env"].items() if k != "snapshot_dir"}
    h = hashlib.sha256(json.dumps(json_safe(plain), sort_keys=True, default=repr).encode())
    pol = job.get("policy")
    if pol is not None:
        h.update(repr(pol).encode())
        source = getattr(pol, "source", None)
        if isinstance(source, str):
            h.update(_source_digest(source).encode())
    return h.hexdigest()


def _restored(rec: Mapping[str, Any]) -> dict[str, Any]:
    # A record read back from runs.jsonl: json_safe wrote NaN (and inf) as null, and no
    # record field is None otherwise.
    return {k: (math.nan if v is None else v) for k, v in rec.items()}


def logged_runs(log: Path) -> dict[Key, dict[str, Any]]:
    """The records of a ``runs.jsonl`` by :func:`job_key`, NaN restored for ``null``.

    The last record of a key wins (a batch that ran again after an interruption); a
    truncated last line (the process was killed while writing it) is ignored. Whether a
    record's job is unchanged is :func:`recorded_runs`'s question, not this one's.
    """
    done: dict[Key, dict[str, Any]] = {}
    for line in Path(log).read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except ValueError:
            continue  # a line cut short by a kill
        done[job_key(rec)] = _restored(rec)
    return done


def recorded_runs(out_dir: Path, fingerprints: Mapping[Key, str]) -> dict[Key, dict[str, Any]]:
    """The records in ``out_dir`` whose jobs are unchanged, by :func:`job_key`.

    A record is kept when its key is one of ``fingerprints`` and the fingerprint
    :data:`JOBS_FILE` recorded for it is the same (:func:`job_fingerprint`); the records
    of jobs that changed or are gone are left out. Empty when the folder holds no
    ``runs.jsonl``. The log is read by :func:`logged_runs` (the last record of a key
    wins; a truncated last line is ignored).

    Raises:
        ConfigError: ``runs.jsonl`` exists but :data:`JOBS_FILE` is missing or unreadable
            (an older flockenv's folder, or not an evaluation's): its records cannot be
            matched to their jobs.
    """
    log = out_dir / "runs.jsonl"
    if not log.is_file():
        return {}
    try:
        meta = json.loads((out_dir / JOBS_FILE).read_text(encoding="utf-8"))
        old = {(str(r[0]), str(r[1]), int(r[2])): str(r[3]) for r in meta["jobs"]}
        if meta.get("format") != JOBS_FORMAT:
            raise ValueError(meta.get("format"))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        raise ConfigError(
            f"resume: {out_dir} has runs.jsonl but no readable {JOBS_FILE} (written by an older "
            "flockenv, or not an evaluation folder), so its runs cannot be matched to their "
            "jobs; run without --resume to start afresh, or give another --out"
        ) from None
    return {
        key: rec
        for key, rec in logged_runs(log).items()
        if key in fingerprints and old.get(key) == fingerprints[key]
    }


def run_all(cfg: EvalConfig, progress: bool = True, resume: bool = False) -> list[dict[str, Any]]:
    """Run every job of ``cfg`` in ``cfg.workers`` processes (in this one when 1).

    With ``cfg.batch > 1`` the jobs of one size of at most ``cfg.batch_max_n`` birds run
    ``batch`` at a time in lock step (:func:`run_batch`); the records are the same. Each
    record is appended to ``<output>/runs.jsonl`` (strict JSON, NaN as ``null``) when
    its run (or batch) finishes, in completion order; the returned records are in the order of
    :func:`make_jobs`, whatever the number of workers and the batch size. Every job's
    :func:`job_fingerprint` is written to ``<output>/eval_jobs.json`` first.

    Args:
        cfg: the evaluation.
        progress: show a progress bar (and, with ``resume``, what was kept).
        resume: continue an earlier evaluation in ``cfg.output``: the jobs with an
            unchanged record in its ``runs.jsonl`` (:func:`recorded_runs`) are not run
            again, and their records are returned as read (the same values; wall times
            those of the earlier run); the others run, batched among themselves. So an
            interrupted
            evaluation loses no finished run, and one extended by policies or seeds
            runs only what is new.

    Raises:
        ConfigError: ``resume`` in a folder whose records cannot be matched to jobs.
    """
    probe_policies(cfg)
    jobs = make_jobs(cfg)
    out_dir = Path(cfg.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    prints = {job_key(j): job_fingerprint(j) for j in jobs}
    done = recorded_runs(out_dir, prints) if resume else {}
    # Only the jobs without a record run, batched among themselves (a lock-step record is
    # bitwise the job's own whatever its batch).
    missing = [i for i, j in enumerate(jobs) if job_key(j) not in done]
    todo = [
        [missing[k] for k in idx]
        for idx in batches([jobs[i] for i in missing], cfg.batch, cfg.batch_max_n)
    ]
    if resume and progress:
        print(f"evaluate: resuming in {out_dir}: {len(done)} of {len(jobs)} runs recorded")
    meta = {
        "format": JOBS_FORMAT,
        "jobs": [[*job_key(j), prints[job_key(j)]] for j in jobs],
    }
    # The log keeps only the records that stand (rewritten whole, atomically), then
    # grows by the new ones; the jobs file names the fingerprints they were made with.
    lines = [json.dumps(json_safe(done[k]), allow_nan=False) + "\n" for k in prints if k in done]
    write_atomic(out_dir / "runs.jsonl", "".join(lines))
    write_atomic(out_dir / JOBS_FILE, json.dumps(meta) + "\n")
    with open(out_dir / "runs.jsonl", "a") as log:

        def record(_index: int, recs: Sequence[Mapping[str, Any]]) -> str:
            for rec in recs:
                log.write(json.dumps(json_safe(rec), allow_nan=False) + "\n")
            log.flush()
            return f"{recs[-1]['label']} L={recs[-1]['L']}"

        ran = run_jobs(
            _run_group,
            [[jobs[i] for i in idx] for idx in todo],
            workers=cfg.workers,
            threads=cfg.threads_per_worker,
            progress=progress,
            desc="evaluate",
            on_result=record,
        )
    records: list[Any] = [done.get(job_key(job)) for job in jobs]
    for idx, recs in zip(todo, ran, strict=True):
        for i, rec in zip(idx, recs, strict=True):
            records[i] = rec
    return records


def _run_group(group: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    # One job through run_one (the reference path), several through run_batch; a policy's
    # through run_policy, several through run_policy_batch.
    if "policy" in group[0]:
        return [run_policy(group[0])] if len(group) == 1 else run_policy_batch(group)
    return [run_one(group[0])] if len(group) == 1 else run_batch(group)


# ------------------------------------------------------------------------- policies
#: Policies resolved in this process (a PPO model is loaded once per worker).
_RESOLVED: dict[tuple[Any, ...], ResolvedPolicy] = {}


def clear_policy_cache() -> None:
    """Forget the policies resolved in this process.

    A callable policy is keyed by its ``id``, which Python reuses once the object is
    gone: a caller that scores many short-lived callables (the ES learner scores one per
    candidate) clears the cache after each, so a new callable never meets an old one's
    entry, and the memory does not grow with every candidate.
    """
    _RESOLVED.clear()


def _resolved(pol: PolicySpec, v0: float) -> ResolvedPolicy:
    src = pol.source if isinstance(pol.source, str) else id(pol.source)
    key = (pol.kind, src, repr(sorted(pol.env.items())), float(v0))
    if key not in _RESOLVED:
        _RESOLVED[key] = resolve_policy(pol, v0)
    return _RESOLVED[key]


def policy_run_config(base: FlockEnvConfig, env_kwargs: Mapping[str, Any]) -> FlockEnvConfig:
    """The env of a policy's run: ``base`` (the evaluation's) with the policy's arguments.

    A ``substeps`` other than ``base``'s rescales ``corr_every`` (unless the policy gives
    it) so that ``xi`` is refreshed at the same times: ``corr_every * substeps`` physics
    steps, as in ``base``.
    """
    cfg = base.replace(**dict(env_kwargs)) if env_kwargs else base
    if cfg.substeps != base.substeps and "corr_every" not in env_kwargs:
        every = max(1, round(base.corr_every * base.substeps / cfg.substeps))
        cfg = cfg.replace(corr_every=every)
    return cfg


def _policy_run(job: Mapping[str, Any]) -> dict[str, Any]:
    # A policy job's env (with its start snapshot loaded), policy and lengths.
    from flockenv.env.flock import FlockParallelEnv

    pol: PolicySpec = job["policy"]
    base = FlockEnvConfig.from_dict(job["env"])
    resolved = _resolved(pol, base.v0)
    cfg = policy_run_config(base, resolved.env_kwargs)
    # The same times as the evaluation's: episode, burn-in (physics steps / substeps).
    steps = max(1, round(int(job["steps"]) * base.substeps / cfg.substeps))
    burn = int(round(int(job["burn_in_physics_steps"]) / cfg.substeps))
    env = FlockParallelEnv(cfg.replace(max_cycles=steps))
    t0 = time.perf_counter()
    env.snapshot(0)
    wall_therm = time.perf_counter() - t0
    return {
        "env": env,
        "cfg": cfg,
        "policy": resolved.make(env),
        # Whether the burn-in may run state-only: the policy sees the observations only
        # (none depends on xi or the rewards). A factory's policy holds the env and might
        # read its xi (NaN in a state-only episode); a built-in controller's does not.
        "state_only": not resolved.factory or resolved.kind == "baseline",
        "seed": int(job["seed"]),
        "steps": steps,
        "burn": burn,
        "wall_therm": wall_therm,
    }


def _policy_record(
    job: Mapping[str, Any],
    run: Mapping[str, Any],
    ep: Mapping[str, Any],
    burn_failed: bool,
    wall_burn: float,
    wall_ep: float,
) -> dict[str, Any]:
    env, cfg, burn = run["env"], run["cfg"], run["burn"]
    rec = _record(job, env, ep, run["wall_therm"], wall_ep)
    burn_capped = bool(job["burn_in_capped"])
    pol: PolicySpec = job["policy"]
    rec.update(
        {
            "therm_capped": bool(rec["therm_capped"] or burn_capped),
            "kind": pol.kind,
            "spec": pol.spec,
            "start": job["start"],
            "burn_in_time": burn * cfg.substeps * cfg.dt,
            "burn_in_target": float(job["burn_in_target"]),
            "burn_in_steps": burn,
            "burn_in_capped": burn_capped,
            "burn_in_terminated": bool(burn_failed),
            "substeps": int(cfg.substeps),
            "wall_burn_in": wall_burn,
        }
    )
    return rec


def _burn_in_state_only(run: Mapping[str, Any], burn_in_xi: bool) -> bool:
    return bool(run["state_only"]) and not burn_in_xi


def run_policy(job: Mapping[str, Any], burn_in_xi: bool = False) -> dict[str, Any]:
    """One (policy, size, seed) run: start snapshot, burn-in, episode (module docstring).

    The record is :func:`run_one`'s (``controller``: the policy's kind, ``param``: NaN,
    ``therm_time``: the start snapshot's warm start, ``therm_capped``: it or the burn-in
    was capped) plus ``kind``, ``spec``, ``start`` (the controller whose warm start it
    starts from), ``burn_in_time`` (time units run), ``burn_in_target``,
    ``burn_in_steps`` (env steps), ``burn_in_capped``, ``burn_in_terminated`` (the
    burn-in became unstable: the record is then the burn-in's), ``substeps`` and
    ``wall_burn_in``.

    The burn-in runs state-only (module docstring) unless ``burn_in_xi``; the record is
    the same bitwise either way (tested), but the wall times.

    Args:
        job: one policy job of :func:`make_jobs`.
        burn_in_xi: compute ``xi`` and the rewards during the burn-in although only its
            end state is used (as before the state-only burn-in; the reference the
            tests and ``benchmarks/bench_es_fitness.py`` compare against).

    Raises:
        PolicyError: the policy cannot be loaded or returns a bad output.
    """
    run = _policy_run(job)
    env, policy, seed, steps, burn = (run[k] for k in ("env", "policy", "seed", "steps", "burn"))
    t1 = time.perf_counter()
    options = None
    burn_rec = None
    if burn > 0:
        env.max_cycles = burn
        scored = not _burn_in_state_only(run, burn_in_xi)
        if not scored:
            burn_rec = run_episode(policy, env, seed=seed, state_only=True)
        if scored or burn_rec["terminated"]:
            # An unstable burn-in's record is the run's: the same steps again, scored.
            burn_rec = run_episode(policy, env, seed=seed, accumulators=(HalfMeans(burn),))
        options = {"state": env.sim.get_state()}
        env.max_cycles = steps
    t2 = time.perf_counter()
    burn_failed = burn_rec is not None and bool(burn_rec["terminated"])
    if burn_failed:
        ep = burn_rec
    else:
        ep = run_episode(policy, env, seed=seed, options=options, accumulators=(HalfMeans(steps),))
    return _policy_record(job, run, ep, burn_failed, t2 - t1, time.perf_counter() - t2)


def run_policy_batch(
    jobs: Sequence[Mapping[str, Any]], burn_in_xi: bool = False
) -> list[dict[str, Any]]:
    """Several policy runs of one size in lock step: burn-ins together, then episodes.

    Each record is :func:`run_policy`'s for its job, bitwise, except the wall times
    (``wall_burn_in`` and ``wall_episode`` are the batch's divided by its runs): the
    burn-ins run as one :func:`flockenv.rollout.run_episodes_batched` call, and the
    episodes of the runs whose burn-in stayed stable as a second one, each from its
    own burned-in state. The policies may differ (each flock calls its own); their env
    arguments must agree in the observation layout (:func:`batches` groups them so).
    The burn-ins run state-only as in :func:`run_policy` (``burn_in_xi``: scored, as
    before); the few that became unstable run again, scored, as a third call.

    Raises:
        PolicyError: a policy cannot be loaded.
        ValueError: a policy returns a bad output (naming its index in the batch).
    """
    runs = [_policy_run(job) for job in jobs]
    n = len(runs)
    t1 = time.perf_counter()
    options: list[dict | None] = [None] * n
    burn_recs: list[dict[str, Any] | None] = [None] * n
    burning = [i for i, r in enumerate(runs) if r["burn"] > 0]
    for i in burning:
        runs[i]["env"].max_cycles = runs[i]["burn"]
    quiet = [i for i in burning if _burn_in_state_only(runs[i], burn_in_xi)]
    scored = [i for i in burning if i not in quiet]
    if quiet:
        recs = run_episodes_batched(
            [runs[i]["policy"] for i in quiet],
            [runs[i]["env"] for i in quiet],
            [runs[i]["seed"] for i in quiet],
            state_only=True,
        )
        for i, rec in zip(quiet, recs, strict=True):
            burn_recs[i] = rec  # its "terminated" only is read, when stable
            if rec["terminated"]:  # an unstable burn-in's record is the run's: rerun, scored
                scored.append(i)
    scored.sort()
    if scored:
        recs = run_episodes_batched(
            [runs[i]["policy"] for i in scored],
            [runs[i]["env"] for i in scored],
            [runs[i]["seed"] for i in scored],
            half_steps=[runs[i]["burn"] for i in scored],
        )
        for i, rec in zip(scored, recs, strict=True):
            burn_recs[i] = rec
    for i in burning:
        options[i] = {"state": runs[i]["env"].sim.get_state()}
        runs[i]["env"].max_cycles = runs[i]["steps"]
    t2 = time.perf_counter()
    failed = [burn_recs[i] is not None and bool(burn_recs[i]["terminated"]) for i in range(n)]
    going = [i for i in range(n) if not failed[i]]
    eps: list[Any] = list(burn_recs)
    if going:
        recs = run_episodes_batched(
            [runs[i]["policy"] for i in going],
            [runs[i]["env"] for i in going],
            [runs[i]["seed"] for i in going],
            options=[options[i] for i in going],
            half_steps=[runs[i]["steps"] for i in going],
        )
        for i, rec in zip(going, recs, strict=True):
            eps[i] = rec
    t3 = time.perf_counter()
    return [
        _policy_record(job, run, ep, failed[i], (t2 - t1) / n, (t3 - t2) / n)
        for i, (job, run, ep) in enumerate(zip(jobs, runs, eps, strict=True))
    ]


def probe_policies(cfg: EvalConfig) -> None:
    """Call every policy of ``cfg`` once on its env at the smallest size (lattice start).

    A policy that cannot be loaded, whose env arguments are invalid or whose output has
    the wrong shape or a non-finite force fails here, in this process, before any run.

    Raises:
        PolicyError: a bad policy (the message names it).
        ConfigError: a policy's env arguments are invalid.
    """
    from flockenv.env.flock import FlockParallelEnv

    if not cfg.policies:
        return
    size = min(cfg.sizes, key=lambda z: z.N)
    base = cfg.policy_env_config(size, 0, 1).replace(warm_start="none")
    for pol in cfg.policies:
        resolved = _resolved(pol, base.v0)
        env = FlockParallelEnv(policy_run_config(base, resolved.env_kwargs))
        obs, _ = env.reset_array(seed=0)
        policy = resolved.make(env)
        try:
            check_policy(policy, env)
        except ValueError as exc:  # e.g. a controller built for another v0
            raise PolicyError(f"policy {pol.label!r}: {exc}") from None
        policy(obs)
        env.close()


__all__ = [
    "clear_policy_cache",
    "batches",
    "make_jobs",
    "policy_run_config",
    "probe_policies",
    "run_all",
    "run_batch",
    "run_one",
    "run_policy",
    "run_policy_batch",
]
