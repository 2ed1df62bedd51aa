r"""The runs of a frontier: family sweeps through the store, learned controllers through the env.

Families (``linear``, ``quartic``, ``marginal``): every (parameter, size, seed) is one
:func:`flockenv.simulate.simulate` run, a point of one sweep (:func:`build_sweep`) in
the store ``cfg.store_dir``. :func:`run_families` hands it to
:func:`flockenv.sweep.run_sweep`, so an interrupted frontier resumes (finished runs are
skipped, interrupted ones continue from their checkpoints) and ``backend="ray"`` works
as in ``flockenv sweep``. A ``reference: {kind: simulated}`` adds a linear run at
``reference.g`` on the ``L_max`` box to the same sweep.

Learned controllers (``learned``): one env episode per (controller, size, seed)
through :func:`flockenv.rollout.run_episode` (the env's external-force hook) in
:func:`flockenv.parallel.run_jobs` workers. Each finished episode is written
atomically to ``<out>/learned/<job_id>.json`` by the driver as it arrives, named by a
hash of the job (its env, lengths, controller spec and the file's modification time),
so a rerun reads the finished ones and runs only the rest.

Both give the same record per run (:func:`family_records`, :func:`run_learned`):
``{controller, param, label, kind, box, N, L, seed, dt_sample, s, xi}`` with ``s`` the
group mean speed ``mean_i |v_i| / v0`` and ``xi`` eq. (17)'s correlation length, both
sampled every ``sample_every`` physics steps of the production part (after
``thermalize``).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.frontier.config import FAMILIES, FrontierConfig, SizeRun, load_controller
from flockenv.io import json_safe, write_atomic
from flockenv.rollout import Accumulator, run_episode

#: Name of the simulated reference's controller in the records.
REFERENCE = "reference"


def _law(control: str, value: float) -> dict[str, Any]:
    pname = "lam" if control == "marginal" else "g"
    return {"control": control, pname: float(value)}


def build_sweep(cfg: FrontierConfig) -> Any:
    """The sweep of every family run (and the simulated reference), one block per size.

    Returns:
        A :class:`flockenv.sweep.SweepSpec` (store ``cfg.store_dir``).
    """
    from flockenv.sweep.grid import sweep_from_dict

    laws = [_law(FAMILIES[f][0], v) for f, vals in cfg.families.items() for v in vals]
    blocks = []
    for size in cfg.sizes:
        if laws:
            blocks.append(
                {
                    "set": {"box": list(size.box), **size.run},
                    "grid": {"law": laws, "seed": list(cfg.seeds)},
                }
            )
    if cfg.reference.kind == "simulated":
        size = cfg.l_max_size
        blocks.append(
            {
                "set": {"box": list(size.box), **size.run},
                "grid": {"law": [_law("linear", cfg.reference.g)], "seed": list(cfg.seeds)},
            }
        )
    data = {
        "name": cfg.name,
        "store": str(cfg.store_dir),
        "base": {"sim": dict(cfg.sim), "run": dict(cfg.run)},
        "blocks": blocks,
    }
    return sweep_from_dict(data)


def run_families(
    cfg: FrontierConfig,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool = False,
    handle_signals: bool = False,
) -> Any:
    """Run (or resume) the family sweep; returns its :class:`flockenv.sweep.SweepReport`.

    ``workers`` defaults to ``cfg.workers``; with one worker the runs go in this process.
    """
    from flockenv.sweep.runner import run_sweep

    spec = build_sweep(cfg)
    if not spec.points:
        from flockenv.sweep.runner import SweepReport

        return SweepReport(total=0, failed={})
    n = int(cfg.workers if workers is None else workers)
    if backend == "local" and n <= 1:
        n = 0  # in this process: no spawn, and the JIT cache is warm after the first run
    return run_sweep(
        spec,
        backend=backend,
        workers=n,
        address=address,
        threads_per_worker=int(cfg.threads_per_worker),
        progress=progress,
        handle_signals=handle_signals,
    )


def _point_controller(cfg: FrontierConfig, sim: Any) -> tuple[str, float]:
    """(controller, param) of a sweep point from its physics."""
    value = float(sim.lam if sim.control == "marginal" else sim.g)
    if cfg.reference.kind == "simulated" and sim.control == "linear":
        in_family = any(np.isclose(value, v, rtol=1e-12) for v in cfg.families.get("linear", ()))
        if np.isclose(value, cfg.reference.g, rtol=1e-12) and not in_family:
            return REFERENCE, value
    family = next(f for f, (control, _) in FAMILIES.items() if control == sim.control)
    return family, value


def family_records(cfg: FrontierConfig) -> list[dict[str, Any]]:
    """One record per finished family (and reference) run of the store (module docstring).

    A reference run whose ``g`` is also in the linear family is recorded twice (once
    as each).

    Raises:
        RuntimeError: a point of the sweep has no finished result (run the sweep first).
    """
    from flockenv.simulate import load_result
    from flockenv.sweep.grid import run_identity
    from flockenv.sweep.store import Store

    spec = build_sweep(cfg)
    store = Store(spec.store)
    missing = [
        p.run_id for p in spec.points if not store.is_finished(p.run_id, run_identity(p.sim, p.run))
    ]
    if missing:
        raise RuntimeError(
            f"{len(missing)} of {len(spec.points)} family runs are not finished in "
            f"{spec.store} (e.g. {missing[0]}); rerun the frontier to resume them"
        )
    out = []
    for p in spec.points:
        res = load_result(store.result_path(p.run_id))
        v0 = float(p.sim.v0)
        controller, value = _point_controller(cfg, p.sim)
        rec = {
            "kind": "family",
            "param": value,
            "box": tuple(int(b) for b in p.sim.box_array),
            "N": int(p.sim.N),
            "L": int(max(p.sim.box_array)),
            "seed": int(p.run.seed),
            "dt_sample": float(p.run.sample_every * p.sim.dt),
            "s": np.asarray(res["s"], dtype=np.float64) / v0,
            "xi": np.asarray(res["xi"], dtype=np.float64),
        }
        out.append({"controller": controller, "label": f"{controller} {value:g}", **rec})
        if controller == REFERENCE:
            continue
        if (
            cfg.reference.kind == "simulated"
            and controller == "linear"
            and np.isclose(value, cfg.reference.g, rtol=1e-12)
            and rec["L"] == cfg.l_max_size.L
        ):
            out.append({"controller": REFERENCE, "label": f"{REFERENCE} {value:g}", **rec})
    return out


# --------------------------------------------------------------------------- learned
class ProductionSeries(Accumulator):
    """``s / v0`` and ``xi`` after every ``every``-th env step past ``skip`` env steps.

    With ``every`` env steps between ``xi`` refreshes (the env's ``corr_every``), the
    samples are those of a :func:`flockenv.simulate.simulate` run with
    ``sample_every = every * substeps``.
    """

    def __init__(self, skip: int, every: int) -> None:
        self.skip = int(skip)
        self.every = int(every)

    def reset(self, env: Any, obs: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        self.s: list[float] = []
        self.xi: list[float] = []

    def step(self, k: int, obs: np.ndarray, reward: np.ndarray, info: Mapping[str, Any]) -> None:  # noqa: D102
        done = k + 1  # env steps completed
        if done > self.skip and done % self.every == 0:
            self.s.append(float(info["s_over_v0"]))
            self.xi.append(float(info["xi"]))

    def result(self) -> dict[str, Any]:  # noqa: D102
        return {"s_series": self.s, "xi_series": self.xi}


def _spec_stamp(spec: str) -> str:
    """The spec plus the modification time of its file (a retrained model is a new job)."""
    path = Path(spec)
    if spec.startswith("baseline:") or not path.exists():
        return spec
    target = path / "model.zip" if path.is_dir() and (path / "model.zip").exists() else path
    return f"{spec}@{os.stat(target).st_mtime_ns}"


def learned_jobs(cfg: FrontierConfig) -> list[dict[str, Any]]:
    """One job per (learned controller, size, seed), with its ``job_id``."""
    jobs = []
    for idx, ctrl in enumerate(cfg.learned):
        pol = load_controller(ctrl.spec, cfg.v0)
        label = ctrl.label or pol.label
        for size in cfg.sizes:
            run = cfg.run_config(size)
            for seed in cfg.seeds:
                env = cfg.learned_env(size, ctrl.spec, seed)
                sub = int(env["substeps"])
                job = {
                    "index": idx,
                    "spec": ctrl.spec,
                    "stamp": _spec_stamp(ctrl.spec),
                    "label": label,
                    "v0": cfg.v0,
                    "box": list(size.box),
                    "seed": int(seed),
                    "env": env,
                    "skip": run.thermalize // sub,
                    "every": run.sample_every // sub,
                    "dt_sample": float(run.sample_every * env["dt"]),
                }
                ident = json.dumps({k: v for k, v in job.items() if k != "label"}, sort_keys=True)
                job["job_id"] = hashlib.sha256(ident.encode()).hexdigest()[:16]
                jobs.append(job)
    return jobs


def learned_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One learned controller's episode (worker body): ``thermalize + steps`` physics steps.

    Returns:
        ``{"job_id", "spec", "label", "box", "seed", "dt_sample", "s", "xi",
        "terminated", "wall_s"}`` (JSON-ready).
    """
    from flockenv.env.config import FlockEnvConfig
    from flockenv.env.flock import FlockParallelEnv

    t0 = time.perf_counter()
    policy = load_controller(job["spec"], float(job["v0"]))
    env = FlockParallelEnv(FlockEnvConfig.from_dict(job["env"]))
    acc = ProductionSeries(job["skip"], job["every"])
    rec = run_episode(policy, env, seed=int(job["seed"]), accumulators=[acc])
    env.close()
    return json_safe(
        {
            **{k: job[k] for k in ("job_id", "spec", "label", "box", "seed", "dt_sample")},
            "s": rec["s_series"],
            "xi": rec["xi_series"],
            "terminated": bool(rec["terminated"]),
            "wall_s": time.perf_counter() - t0,
        }
    )


def _init_torch() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch comes with the train extra
        pass


def learned_dir(out: str | Path) -> Path:
    """Where the finished learned episodes go (``<out>/learned``)."""
    return Path(out) / "learned"


def run_learned(
    cfg: FrontierConfig,
    out: str | Path,
    *,
    workers: int | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run (or read back) every learned controller's episodes; one record per episode.

    Finished episodes are read from ``<out>/learned/<job_id>.json``; the others run in
    ``workers`` processes (default ``cfg.workers``; one: in this process), each written
    atomically by this process as soon as it arrives, so an interruption loses only the
    episodes in flight.
    """
    from flockenv.parallel import run_jobs

    jobs = learned_jobs(cfg)
    folder = learned_dir(out)
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for job in jobs:
        path = folder / f"{job['job_id']}.json"
        try:
            done[job["job_id"]] = json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            todo.append(job)
    if todo:
        n = min(int(cfg.workers if workers is None else workers), len(todo))

        def save(i: int, res: dict[str, Any]) -> None:
            write_atomic(folder / f"{res['job_id']}.json", json.dumps(res, sort_keys=True))
            done[res["job_id"]] = res

        run_jobs(
            learned_job,
            todo,
            workers=max(1, n),
            threads=int(cfg.threads_per_worker),
            progress=progress,
            desc="learned",
            initializer=_init_torch if n > 1 else None,
            on_result=save,
        )
    out_records = []
    for job in jobs:
        res = done[job["job_id"]]
        box = tuple(int(b) for b in job["box"])
        out_records.append(
            {
                "controller": f"learned:{job['index']}",
                "label": job["label"],
                "kind": "learned",
                "spec": job["spec"],
                "param": float("nan"),
                "box": box,
                "N": int(np.prod(box)),
                "L": int(max(box)),
                "seed": int(job["seed"]),
                "dt_sample": float(job["dt_sample"]),
                "s": np.asarray(res["s"], dtype=np.float64),
                "xi": np.asarray([np.nan if v is None else v for v in res["xi"]], dtype=float),
                "terminated": bool(res.get("terminated", False)),
            }
        )
    return out_records


def projected_cost(cfg: FrontierConfig) -> dict[str, float]:
    """Particle-steps of the family runs and of the learned episodes (for estimates)."""
    spec = build_sweep(cfg)
    fam = sum(p.sim.N * (p.run.steps + p.run.thermalize) for p in spec.points)
    learned = 0
    for _ctrl in cfg.learned:
        for size in cfg.sizes:
            run = cfg.run_config(size)
            learned += size.N * (run.steps + run.thermalize) * len(cfg.seeds)
    return {
        "family_runs": float(len(spec.points)),
        "family_particle_steps": float(fam),
        "learned_episodes": float(len(cfg.learned) * len(cfg.sizes) * len(cfg.seeds)),
        "learned_particle_steps": float(learned),
    }


def size_of(cfg: FrontierConfig, record: Mapping[str, Any]) -> SizeRun:
    """The :class:`SizeRun` of a record."""
    return next(s for s in cfg.sizes if s.box == tuple(record["box"]))


__all__ = [
    "REFERENCE",
    "ProductionSeries",
    "build_sweep",
    "family_records",
    "learned_dir",
    "learned_job",
    "learned_jobs",
    "projected_cost",
    "run_families",
    "run_learned",
    "size_of",
]
