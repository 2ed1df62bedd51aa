r"""Rank the baseline speed controllers on the flock environment.

``flockenv evaluate configs/eval/baselines.yaml`` (or ``python -m baselines.evaluate``)
runs every controller of the config on every flock size and seed, in up to
``workers`` processes with a progress bar, and writes to ``output``:

* ``baselines.md``: the size-averaged ranking, the check "marginal beats linear at
  every g", and the controller x N table (mean reward and its components, ``s/v0``,
  ``Phi``, ``xi/L``), with equilibration flags;
* ``baselines.csv``: the controller x N table (means and seed standard deviations);
* ``runs.csv``: one row per (controller, N, seed) run;
* ``baselines.png``: ``xi/L`` vs ``L``, ``s/v0`` vs ``N``, drift penalty vs ``N`` and
  reward vs ``N``.

Protocol of one run (controller, ``L``, seed):

1. **Warm start.** The flock is thermalised from the paper's lattice under the
   engine's built-in law equivalent to the controller (linear, marginal, quartic or
   none), for ``max(min_time, relax_factor / (2 g))`` time units (linear/quartic: the
   uniform speed mode relaxes at rate ``2 g``) or ``marginal_time``, capped at
   ``max_particle_steps / N`` steps but never below ``min_time``. Capped runs are
   flagged: their group speed has not reached its stationary value (for weak ``g``
   it is still rising from ``v0``, so their drift penalty is *under*estimated -- the
   flag marks results that favour linear control, not marginal). The state is
   cached on disk (:mod:`flockenv.env.snapshots`).
2. **Episode.** The controller drives the env (``step_array``, ``substeps = 1``, the
   same dynamics as the built-in law) for ``clip(particle_steps / N, min_steps,
   max_steps)`` steps; per-step rewards, ``s/v0`` and ``Phi`` are averaged over the
   episode, ``xi/L`` over its refreshes (every ``corr_every`` steps). First- and
   second-half means of ``s`` and ``xi`` are kept as a stationarity check.

The reward of each run is the episode mean of the env's per-step reward (the
default ``w_corr``/``w_drift`` of :class:`~flockenv.env.config.FlockEnvConfig`
unless the config's ``env:`` section overrides them); a controller's score is the
mean over sizes of its mean over seeds.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.controllers import builtin_law, controller_label, make_controller
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import set_numba_threads, spawn_pool
from flockenv.sim import ConfigError
from flockenv.sim.config import (
    apply_overrides,
    dataclass_from_dict,
    load_yaml_mapping,
)

DEFAULT_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "eval" / "baselines.yaml"


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class EpisodeSpec:
    """Episode length per size: ``clip(particle_steps / N, min_steps, max_steps)`` env steps."""

    min_steps: int = 3_000
    max_steps: int = 50_000
    particle_steps: float = 5.0e6

    def steps(self, n: int) -> int:
        """Env steps of an episode for ``n`` birds."""
        return int(min(self.max_steps, max(self.min_steps, round(self.particle_steps / n))))


@dataclass(frozen=True)
class ThermalizeSpec:
    """Warm-start length (time units) per controller, capped by a particle-step budget."""

    min_time: float = 30.0
    marginal_time: float = 60.0
    relax_factor: float = 3.0
    max_particle_steps: float = 1.0e7

    def target(self, spec: Mapping[str, Any]) -> float:
        """Wanted thermalisation time of a controller (time units)."""
        if spec["name"] in ("linear", "quartic"):
            g = float(spec["g"])
            return max(self.min_time, self.relax_factor / (2.0 * g)) if g > 0 else self.min_time
        if spec["name"] == "marginal":
            return self.marginal_time
        return self.min_time


@dataclass(frozen=True)
class SizeSpec:
    """One flock size: a box (density 1, ``N = L1 L2 L3``) and optionally its own seeds.

    YAML forms: ``8`` (cube), ``[48, 6, 6]`` (box; the paper's flocks are elongated,
    ``L1 / L2 ~ 6-8``), or ``{L: 3, seeds: [0, 1, 2, 3]}`` / ``{box: [...], seeds: [...]}``.
    ``L`` of ``xi / L`` is the longest side.
    """

    box: tuple[int, int, int]
    seeds: tuple[int, ...] | None = None

    @classmethod
    def parse(cls, item: Any) -> SizeSpec:
        """Build from a YAML item (see the class docstring)."""
        seeds = None
        if isinstance(item, Mapping):
            extra = sorted(set(item) - {"L", "box", "seeds"})
            if extra or ("L" in item) == ("box" in item):
                raise ConfigError(f"sizes: {dict(item)!r}: give exactly one of L or box (+ seeds)")
            seeds = item.get("seeds")
            if seeds is not None:
                if (
                    isinstance(seeds, int | str)
                    or not seeds
                    or any(isinstance(v, bool) or not isinstance(v, int) for v in seeds)
                ):
                    raise ConfigError(f"sizes: seeds={seeds!r}: must be a list of integers")
                seeds = tuple(int(v) for v in seeds)
            item = item["L"] if "L" in item else item["box"]
        if isinstance(item, bool):
            raise ConfigError(f"sizes: {item!r}: must be an integer L or a box [L1, L2, L3]")
        if isinstance(item, int):
            box = (item, item, item)
        elif isinstance(item, Sequence) and not isinstance(item, str) and len(item) == 3:
            box = tuple(item)
        else:
            raise ConfigError(f"sizes: {item!r}: must be an integer L or a box [L1, L2, L3]")
        if any(isinstance(v, bool) or not isinstance(v, int) or v < 3 for v in box):
            raise ConfigError(f"sizes: {item!r}: sides must be integers >= 3")
        return cls(tuple(int(v) for v in box), seeds)

    @property
    def N(self) -> int:  # noqa: N802 - the paper's symbol
        """Number of birds."""
        return self.box[0] * self.box[1] * self.box[2]

    @property
    def L(self) -> int:  # noqa: N802 - the paper's symbol
        """Longest side (the flock's linear size)."""
        return max(self.box)

    @property
    def label(self) -> str:
        """``8^3`` for a cube, ``48x6x6`` for a box."""
        a, b, c = self.box
        return f"{a}^3" if a == b == c else f"{a}x{b}x{c}"

    def env_kwargs(self) -> dict[str, Any]:
        """``{"L": L}`` for a cube, ``{"box": [...]}`` otherwise."""
        a, b, c = self.box
        return {"L": a, "box": None} if a == b == c else {"box": list(self.box)}


@dataclass(frozen=True)
class EvalConfig:
    """An evaluation: controllers x sizes x seeds on one env configuration.

    Attributes:
        env: :class:`~flockenv.env.config.FlockEnvConfig` overrides shared by all runs
            (``L``, ``max_cycles`` and the warm-start fields are set per run).
        controllers: specs ``{"name": "linear", "g": 0.01}`` etc.
        sizes: flock sizes (:class:`SizeSpec`: cube sides, boxes, optional own seeds).
        seeds: default seeds; each run uses its seed for the warm start and the episode.
        episode: episode lengths.
        thermalize: warm-start lengths.
        workers: parallel processes (the machine has 2 cores: keep <= 2).
        threads_per_worker: numba threads per process.
        output: output folder.
        cache_dir: snapshot cache (default: the env's default cache).
        reference: label of the controller checked against every linear one.
    """

    env: dict = field(default_factory=dict)
    controllers: tuple = ()
    sizes: tuple = (3, 4, 6, 8, 12, 16)
    seeds: tuple = (0, 1)
    episode: EpisodeSpec = EpisodeSpec()
    thermalize: ThermalizeSpec = ThermalizeSpec()
    workers: int = 2
    threads_per_worker: int = 1
    output: str = "runs/eval/baselines"
    cache_dir: str | None = None
    reference: str = "marginal"

    def __post_init__(self) -> None:
        if not self.controllers:
            raise ConfigError("controllers: at least one controller spec is needed")
        for spec in self.controllers:
            try:
                make_controller(spec)
            except ValueError as exc:
                raise ConfigError(f"controllers: {exc}") from exc
        if not self.sizes:
            raise ConfigError("sizes: at least one size is needed")
        object.__setattr__(
            self,
            "sizes",
            tuple(SizeSpec.parse(v) if not isinstance(v, SizeSpec) else v for v in self.sizes),
        )
        vals = self.seeds
        if not vals or any(isinstance(v, bool) or not isinstance(v, int) for v in vals):
            raise ConfigError(f"seeds={list(vals)!r}: must be a non-empty list of integers")
        if isinstance(self.workers, bool) or not 1 <= int(self.workers) <= 64:
            raise ConfigError(f"workers={self.workers!r}: must be an integer >= 1")
        if int(self.threads_per_worker) < 1:
            raise ConfigError(f"threads_per_worker={self.threads_per_worker!r}: must be >= 1")
        for size in self.sizes:
            self.env_config(size, self.controllers[0], 0, 1)  # raises ConfigError early

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EvalConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        if "episode" in data:
            data["episode"] = dataclass_from_dict(EpisodeSpec, dict(data["episode"] or {}))
        if "thermalize" in data:
            data["thermalize"] = dataclass_from_dict(ThermalizeSpec, dict(data["thermalize"] or {}))
        for key in ("controllers", "sizes", "seeds"):
            if key in data:
                data[key] = tuple(data[key])
        data["controllers"] = tuple(dict(c) for c in data.get("controllers", ()))
        if "env" in data:
            data["env"] = dict(data["env"] or {})
        return dataclass_from_dict(cls, data)

    def seeds_of(self, size: SizeSpec) -> tuple[int, ...]:
        """The seeds of one size (its own, else the default list)."""
        return size.seeds if size.seeds is not None else tuple(int(v) for v in self.seeds)

    def env_config(
        self, size: SizeSpec | int, spec: Mapping[str, Any], seed: int, steps: int
    ) -> FlockEnvConfig:
        """The env of one run (warm start = the controller's built-in law)."""
        if not isinstance(size, SizeSpec):
            size = SizeSpec.parse(size)
        n = size.N
        target = self.thermalize.target(spec)
        base = FlockEnvConfig.from_dict({**self.env, **size.env_kwargs()})
        # The budget cap never cuts below min_time: every controller gets at least
        # that long for its correlations to develop (what xi/L measures).
        floor = int(round(self.thermalize.min_time / base.dt))
        cap_steps = max(floor, int(self.thermalize.max_particle_steps // n))
        therm_steps = min(int(round(target / base.dt)), cap_steps)
        return base.replace(
            max_cycles=int(steps),
            warm_start_time=therm_steps * base.dt,
            warm_start_seed=int(seed),
            snapshot_dir=self.cache_dir,
            **builtin_law(spec),
        )


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> EvalConfig:
    """Read an evaluation YAML plus ``key=value`` overrides (dotted keys reach sections).

    Example overrides: ``workers=1``, ``seeds=[0]``, ``episode.min_steps=2000``, ``env.T=0.02``.
    """
    data = load_yaml_mapping(path) if path is not None else {}
    apply_overrides(data, overrides)
    return EvalConfig.from_dict(data)


# ---------------------------------------------------------------------------- runs
def _jobs(cfg: EvalConfig) -> list[dict[str, Any]]:
    jobs = []
    for spec in cfg.controllers:
        for size in cfg.sizes:
            n = size.N
            steps = cfg.episode.steps(n)
            for seed in cfg.seeds_of(size):
                env_cfg = cfg.env_config(size, spec, int(seed), steps)
                target = cfg.thermalize.target(spec)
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
    # Longest first: better load balance over the workers.
    return sorted(jobs, key=lambda j: -j["cost"])


def run_one(job: Mapping[str, Any]) -> dict[str, Any]:
    """One (controller, size, seed) run; returns its record (see the module docstring)."""
    from flockenv.env.flock import FlockParallelEnv

    cfg = FlockEnvConfig.from_dict(job["env"])
    env = FlockParallelEnv(cfg)
    ctrl = make_controller(job["controller"], v0=cfg.v0)
    t0 = time.perf_counter()
    env.snapshot(0)
    t1 = time.perf_counter()
    obs, info = env.reset_array(seed=job["seed"])
    steps = int(job["steps"])
    half = steps // 2
    keys = ("team_reward", "corr_term", "drift_term", "drift_penalty", "s_over_v0", "polarization")
    sums = dict.fromkeys(keys, 0.0)
    s_sq = 0.0
    s_half = [0.0, 0.0]
    xi, xi_half = [], [[], []]
    reward_sum = 0.0
    terminated = False
    done = 0
    for k in range(steps):
        obs, rew, term, trunc, info = env.step_array(ctrl(obs))
        done += 1
        reward_sum += float(rew.mean())
        for key in keys:
            sums[key] += info[key]
        s = info["s_over_v0"]
        s_sq += s * s
        s_half[k >= half] += s
        if info["xi_age"] == 0:
            xi.append(info["xi_over_L"])
            xi_half[k >= half].append(info["xi_over_L"])
        if term or trunc:
            terminated = bool(term)
            break
    t2 = time.perf_counter()
    mean = {key: v / done for key, v in sums.items()}
    s_mean = mean["s_over_v0"]
    n_first = min(done, half)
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
        "reward": reward_sum / done,
        "corr_term": mean["corr_term"],
        "drift_term": mean["drift_term"],
        "drift_penalty": mean["drift_penalty"],
        "s_over_v0": s_mean,
        "s_std": math.sqrt(max(0.0, s_sq / done - s_mean * s_mean)),
        "phi": mean["polarization"],
        "xi_over_L": float(np.mean(xi)) if xi else 0.0,
        "n_xi": len(xi),
        "s_first_half": s_half[0] / max(1, n_first),
        "s_second_half": s_half[1] / max(1, done - n_first),
        "xi_first_half": float(np.mean(xi_half[0])) if xi_half[0] else 0.0,
        "xi_second_half": float(np.mean(xi_half[1])) if xi_half[1] else 0.0,
        "nn_mean_end": float(env.sim.neighbour_counts.mean()),
        "terminated": terminated,
        "wall_thermalize": t1 - t0,
        "wall_episode": t2 - t1,
    }


def run_all(cfg: EvalConfig, progress: bool = True) -> list[dict[str, Any]]:
    """Run every job of ``cfg`` (in ``cfg.workers`` spawned processes when > 1)."""
    from tqdm import tqdm

    jobs = _jobs(cfg)
    out_dir = Path(cfg.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = open(out_dir / "runs.jsonl", "w")  # noqa: SIM115 - closed below
    records = []
    bar = tqdm(total=len(jobs), desc="evaluate", unit="run", disable=not progress, file=sys.stderr)
    threads_before = None
    try:
        if cfg.workers == 1:
            threads_before = set_numba_threads(cfg.threads_per_worker)
            results = map(run_one, jobs)
            pool = None
        else:
            pool = spawn_pool(cfg.workers, cfg.threads_per_worker)
            results = pool.imap_unordered(run_one, jobs, chunksize=1)
        for rec in results:
            records.append(rec)
            log.write(json.dumps(rec) + "\n")
            log.flush()
            bar.set_postfix_str(f"{rec['label']} L={rec['L']}")
            bar.update(1)
        if pool is not None:
            pool.close()
            pool.join()
    finally:
        bar.close()
        log.close()
        if threads_before is not None:
            set_numba_threads(threads_before)
    return records


# ------------------------------------------------------------------------- reports
TABLE_KEYS = (
    "reward",
    "corr_term",
    "drift_term",
    "drift_penalty",
    "s_over_v0",
    "s_std",
    "phi",
    "xi_over_L",
)


def aggregate(
    records: Sequence[Mapping[str, Any]], size_order: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Controller x size table: means over seeds (``*_sd``: seed standard deviation).

    Rows follow the controllers' order of appearance and ``size_order`` (size labels;
    default: increasing ``N``).
    """
    groups: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault((r["label"], r["size"]), []).append(r)
    rows = []
    for (label, _size), rs in groups.items():
        row: dict[str, Any] = {
            "label": label,
            "controller": rs[0]["controller"],
            "param": rs[0]["param"],
            "size": rs[0]["size"],
            "L": rs[0]["L"],
            "N": rs[0]["N"],
            "seeds": len(rs),
            "steps": rs[0]["steps"],
            "episode_time": rs[0]["episode_time"],
            "therm_time": rs[0]["therm_time"],
            "therm_capped": any(r["therm_capped"] for r in rs),
            "terminated": any(r["terminated"] for r in rs),
        }
        for key in TABLE_KEYS:
            vals = np.array([r[key] for r in rs], dtype=float)
            row[key] = float(vals.mean())
            row[key + "_sd"] = float(vals.std(ddof=1)) if len(vals) > 1 else 0.0
        s1 = np.mean([r["s_first_half"] for r in rs])
        s2 = np.mean([r["s_second_half"] for r in rs])
        row["s_half_change"] = float(s2 - s1)
        row["xi_half_change"] = float(
            np.mean([r["xi_second_half"] - r["xi_first_half"] for r in rs])
        )
        row["nn_mean_end"] = float(np.mean([r["nn_mean_end"] for r in rs]))
        rows.append(row)
    order = {lab: k for k, lab in enumerate(dict.fromkeys(r["label"] for r in records))}
    if size_order is None:
        size_order = [r["size"] for r in sorted(rows, key=lambda r: (r["N"], r["L"]))]
    sizes = {lab: k for k, lab in enumerate(dict.fromkeys(size_order))}
    return sorted(rows, key=lambda r: (order[r["label"]], sizes.get(r["size"], len(sizes))))


def summarize(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[dict[str, Any]]:
    """Per controller: means over sizes of the table columns, ranked by reward."""
    out = []
    for label in labels:
        rs = [r for r in rows if r["label"] == label]
        if not rs:
            continue
        item = {"label": label, "controller": rs[0]["controller"], "param": rs[0]["param"]}
        for key in ("reward", "corr_term", "drift_term", "drift_penalty", "s_over_v0", "xi_over_L"):
            item[key] = float(np.mean([r[key] for r in rs]))
        # Seed noise of the size average (sizes independent): sqrt(sum sd^2 / seeds) / n_sizes.
        item["reward_se"] = float(
            math.sqrt(sum(r["reward_sd"] ** 2 / r["seeds"] for r in rs)) / len(rs)
        )
        out.append(item)
    ranked = sorted(out, key=lambda x: -x["reward"])
    for k, item in enumerate(ranked, 1):
        item["rank"] = k
    return out


def reference_checks(summary: Sequence[Mapping[str, Any]], reference: str) -> list[dict[str, Any]]:
    """``reference`` (a controller name or label) vs every linear controller."""
    ref = next(
        (s for s in summary if s["label"] == reference or s["controller"] == reference), None
    )
    if ref is None:
        return []
    checks = []
    for s in summary:
        if s["controller"] != "linear":
            continue
        diff = ref["reward"] - s["reward"]
        se = math.hypot(ref["reward_se"], s["reward_se"])
        checks.append(
            {
                "reference": ref["label"],
                "other": s["label"],
                "diff": diff,
                "se": se,
                "wins": diff > 0,
            }
        )
    return checks


def weight_window(
    summary: Sequence[Mapping[str, Any]], reference: str, w_corr: float
) -> tuple[float, float]:
    """Range of ``w_drift`` over which ``reference`` beats every linear controller.

    The size-averaged reward is linear in the weights, ``R = w_corr xi/L - w_drift pen``
    (with the measured ``xi/L`` and penalty, which do not depend on the weights), so
    the window follows from the components without rerunning. ``(nan, nan)`` if empty.
    """
    ref = next(
        (s for s in summary if s["label"] == reference or s["controller"] == reference), None
    )
    lo, hi = 0.0, math.inf
    if ref is None:
        return math.nan, math.nan
    for s in summary:
        if s["controller"] != "linear":
            continue
        d_corr = w_corr * (ref["xi_over_L"] - s["xi_over_L"])
        d_pen = ref["drift_penalty"] - s["drift_penalty"]
        # wins iff d_corr - w d_pen > 0
        if d_pen > 0:
            hi = min(hi, d_corr / d_pen)
        elif d_pen < 0:
            lo = max(lo, d_corr / d_pen)
        elif d_corr <= 0:
            return math.nan, math.nan
    return (lo, hi) if lo < hi else (math.nan, math.nan)


def _fmt(x: float, digits: int = 4) -> str:
    if x == 0:
        return "0"
    if abs(x) < 10 ** (-digits + 1) or abs(x) >= 1e4:
        return f"{x:.2e}"
    return f"{x:.{digits}f}"


def write_reports(
    cfg: EvalConfig, records: Sequence[Mapping[str, Any]], wall: float
) -> dict[str, Path]:
    """Write ``baselines.md``, ``baselines.csv``, ``runs.csv`` and ``baselines.png``."""
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    labels = [controller_label(s) for s in cfg.controllers]
    rows = aggregate(records, [z.label for z in cfg.sizes])
    summary = summarize(rows, labels)
    checks = reference_checks(summary, cfg.reference)
    paths = {
        "csv": out / "baselines.csv",
        "runs": out / "runs.csv",
        "md": out / "baselines.md",
        "png": out / "baselines.png",
    }
    with open(paths["csv"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(paths["runs"], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(records[0]))
        w.writeheader()
        w.writerows(
            sorted(records, key=lambda r: (labels.index(r["label"]), r["N"], r["size"], r["seed"]))
        )
    paths["md"].write_text(markdown_report(cfg, rows, summary, checks, wall))
    plot(rows, labels, paths["png"])
    return paths


def markdown_report(
    cfg: EvalConfig,
    rows: Sequence[Mapping[str, Any]],
    summary: Sequence[Mapping[str, Any]],
    checks: Sequence[Mapping[str, Any]],
    wall: float,
) -> str:
    """The markdown report (ranking, check, controller x N table, flags)."""
    env = FlockEnvConfig.from_dict({**cfg.env, **cfg.sizes[0].env_kwargs()})
    lines = [
        "# Baseline speed controllers on flock_v0",
        "",
        f"Reward per step: `{env.w_corr:g} * xi/L - {env.w_drift:g} * ((s - v0)/v0)^2`"
        + (f" `- {env.w_ind:g} * ((v_i - v0_i)/v0_i)^2`" if env.w_ind else "")
        + f"; T = {env.T:g}, J = {env.J:g}, r_c = {env.r_c:g}, v0 = {env.v0:g}, dt = {env.dt:g}, "
        f"substeps = {env.substeps}, xi every {env.corr_every} steps (dr = {env.corr_dr:g}).",
        "Sizes "
        + ", ".join(f"{z.label} (N = {z.N}, {len(cfg.seeds_of(z))} seeds)" for z in cfg.sizes)
        + "; episodes of "
        f"clip({cfg.episode.particle_steps:.3g} / N, {cfg.episode.min_steps}, "
        f"{cfg.episode.max_steps}) "
        "steps after a warm start under the equivalent built-in law "
        f"(max({cfg.thermalize.min_time:g}, {cfg.thermalize.relax_factor:g}/(2g)) time units for "
        f"linear/quartic, {cfg.thermalize.marginal_time:g} for marginal, capped at "
        f"{cfg.thermalize.max_particle_steps:.3g} particle-steps). Wall time {wall / 60:.1f} min, "
        f"{cfg.workers} worker(s).",
        "",
        "## Ranking (mean over sizes of the mean over seeds)",
        "",
        "| rank | controller | reward | ± (seeds) | w_corr·xi/L | -w_drift·pen | s/v0 | xi/L |",
        "|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in sorted(summary, key=lambda x: x["rank"]):
        lines.append(
            f"| {s['rank']} | {s['label']} | {_fmt(s['reward'])} | {_fmt(s['reward_se'], 2)} | "
            f"{_fmt(s['corr_term'])} | {_fmt(s['drift_term'])} | {s['s_over_v0']:.4f} | "
            f"{s['xi_over_L']:.4f} |"
        )
    if checks:
        wins = all(c["wins"] for c in checks)
        lines += [
            "",
            f"**Paper's conclusion ({checks[0]['reference']} scores above linear control at "
            "every g): "
            f"{'YES' if wins else 'NO'}.**",
            "",
        ]
        lo, hi = weight_window(summary, cfg.reference, env.w_corr)
        if math.isfinite(lo):
            lines += [
                f"With these measurements the conclusion holds for {lo:.2f} < w_drift < "
                f"{hi:.3g} (w_corr = {env.w_corr:g}; the default is {env.w_drift:g}).",
                "",
            ]
        else:
            lines += ["No w_drift makes it hold with these measurements.", ""]
        for c in checks:
            z = c["diff"] / c["se"] if c["se"] > 0 else math.inf
            lines.append(
                f"- vs {c['other']}: {c['diff']:+.4f} (seed noise ± {c['se']:.4f}, {z:.1f} sigma) "
                f"{'win' if c['wins'] else 'LOSS'}"
            )
    sizes = list(dict.fromkeys(r["size"] for r in rows))
    for key, title in (("reward", "Mean reward"), ("xi_over_L", "xi/L"), ("s_over_v0", "s/v0")):
        lines += [
            "",
            f"### {title} by size",
            "",
            "| controller | " + " | ".join(f"{z}" for z in sizes) + " |",
            "|---|" + "---:|" * len(sizes),
        ]
        for s in summary:
            cells = {r["size"]: r[key] for r in rows if r["label"] == s["label"]}
            lines.append(
                f"| {s['label']} | "
                + " | ".join(f"{cells[z]:.4f}" if z in cells else "" for z in sizes)
                + " |"
            )
    lines += [
        "",
        "## Controller x N",
        "",
        "| controller | size | N | steps | reward | w_corr·xi/L | -w_drift·pen | s/v0 | std(s)/v0 "
        "| Phi | xi/L | flags |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        flags = []
        if r["therm_capped"]:
            flags.append(f"warm start capped ({r['therm_time']:.0f} t.u.)")
        if r["terminated"]:
            flags.append("unstable")
        if abs(r["s_half_change"]) > 3 * max(r["s_std"], 1e-12) / math.sqrt(2):
            flags.append("s not stationary")
        lines.append(
            f"| {r['label']} | {r['size']} | {r['N']} | {r['steps']} | {_fmt(r['reward'])} | "
            f"{_fmt(r['corr_term'])} | "
            f"{_fmt(r['drift_term'])} | {r['s_over_v0']:.4f} | {r['s_std']:.4f} | {r['phi']:.4f} | "
            f"{r['xi_over_L']:.4f} | {'; '.join(flags)} |"
        )
    nn = [r["nn_mean_end"] for r in rows]
    lines += [
        "",
        "Notes: `s/v0` and `std(s)/v0` are over the per-step group speed of the episode; `xi/L` "
        "averages eq. (17) over the refreshes. Mean neighbour count at the end of the episodes: "
        f"{min(nn):.1f} - {max(nn):.1f} (6 on the starting lattice; metric flocks cluster slowly).",
        "",
    ]
    return "\n".join(lines)


def plot(rows: Sequence[Mapping[str, Any]], labels: Sequence[str], path: Path) -> None:
    """Four panels: xi/L vs L, s/v0 vs N, drift penalty vs N, reward vs N."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels = [
        ("L", "xi_over_L", "xi / L", False),
        ("N", "s_over_v0", "s / v0", True),
        ("N", "drift_penalty", "<((s - v0)/v0)^2>", True),
        ("N", "reward", "mean reward", True),
    ]
    for ax, (x, y, ylabel, logx) in zip(axes.flat, panels, strict=True):
        for label in labels:
            rs = sorted((r for r in rows if r["label"] == label), key=lambda r: (r[x], r["N"]))
            if not rs:
                continue
            style = (
                "-o"
                if rs[0]["controller"] == "marginal"
                else "--s"
                if rs[0]["controller"] == "linear"
                else ":^"
            )
            ax.errorbar(
                [r[x] for r in rs],
                [r[y] for r in rs],
                yerr=[r[y + "_sd"] for r in rs],
                fmt=style,
                ms=4,
                capsize=2,
                label=label,
            )
        ax.set_xlabel(x)
        ax.set_ylabel(ylabel)
        if logx:
            ax.set_xscale("log")
        if y == "drift_penalty":
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(
        "Baseline speed controllers on flock_v0 (L = longest box side; error bars: seed std)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------- CLI
def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv evaluate [CONFIG] [key=value ...]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="flockenv evaluate", description="Rank the baseline speed controllers."
    )
    parser.add_argument(
        "config",
        nargs="?",
        default=str(DEFAULT_CONFIG),
        help="evaluation YAML (default: configs/eval/baselines.yaml)",
    )
    parser.add_argument(
        "overrides",
        nargs="*",
        help="key=value overrides, dotted for sections (workers=1, env.T=0.02)",
    )
    parser.add_argument("--output", help="output folder (overrides `output`)")
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="thermalise in a temporary cache (timings from scratch)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    # Intermixed: overrides may follow flags (``--quiet workers=1``).
    args = parser.parse_intermixed_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = str(DEFAULT_CONFIG)
    tmp = None
    try:
        overrides = list(args.overrides)
        if args.output:
            overrides.append(f"output={args.output}")
        if args.no_cache:
            tmp = tempfile.TemporaryDirectory(prefix="flockenv-snapshots-")
            overrides.append(f"cache_dir={tmp.name}")
        cfg = load_config(args.config, overrides)
    except (ConfigError, OSError) as exc:
        print(f"flockenv evaluate: configuration error: {exc}", file=sys.stderr)
        return 2
    try:
        t0 = time.perf_counter()
        records = run_all(cfg, progress=not args.quiet)
        wall = time.perf_counter() - t0
        paths = write_reports(cfg, records, wall)
    finally:
        if tmp is not None:
            tmp.cleanup()
    text = paths["md"].read_text()
    print(text.split("## Controller x N")[0].rstrip())
    print(f"\nwrote {', '.join(str(p) for p in paths.values())}")
    return 0


__all__ = [
    "EpisodeSpec",
    "EvalConfig",
    "ThermalizeSpec",
    "aggregate",
    "load_config",
    "main",
    "run_all",
    "run_one",
    "summarize",
    "write_reports",
]

if __name__ == "__main__":
    raise SystemExit(main())
