r"""The ES loop: ask, score on the generation's shared seeds, tell, validate, checkpoint.

One generation ``g`` (1-based):

1. CMA-ES proposes ``popsize`` candidates in mirrored pairs (``CMA_mirrors = popsize / 2``,
   ``CMA_mirrormethod = 0``: candidates ``2i`` and ``2i + 1`` are ``m + d`` and ``m - d``
   about the mean ``m``), from its own ``RandomState(seed)`` (option ``randn``; the global
   NumPy generator is isolated around every CMA call, so nothing else perturbs it);
2. every candidate is scored by the task's evaluation (:class:`agents.es.fitness.Evaluator`)
   on the seeds ``cfg.generation_seeds(g)`` shared by the whole generation; CMA-ES is told
   the negated fitness (it minimises); under ``unstable: fail`` a candidate with a run that
   became unstable is told ``BAD_FITNESS`` (:mod:`agents.es.config`, "Why unstable: fail");
3. every ``validate_every`` generations (and at the first and last) the incumbent, the CMA
   mean after the update, is scored on the fixed ``validation_seeds``: the learning
   curve, ``validated ± se`` (NaN for an unstable incumbent under ``unstable: fail``);
4. the stopping rule (:func:`stopping_rule`) is checked; the state (CMA-ES object, its
   generator, the global-generator state, the history) is pickled atomically to
   ``checkpoint.pkl``, and ``history.csv``, ``summary.json`` (``stopping_reason: "not
   finished"`` until the run stops) and ``learning_curve.png`` rewritten, so a run stopped
   between generations can be scored, probed and plotted as it stands.

**Stopping rule.** After generation ``g >= min_generations``: let ``v_g ± se_g`` be the
latest validated fitness and ``v_0`` the latest one at or before generation
``g - ceil(g / 4)`` (the start of the last quarter). The run has converged when
``v_g - v_0 < se_g`` (it improved by less than one standard error over the last quarter)
**and** CMA's ``sigma < sigma_stop_fraction * sigma0``. Else it stops at
``max_generations``, and the summary says "not converged".

**Resume.** Rerunning the same command resumes from ``checkpoint.pkl``: the next
generation draws the same candidates and seeds as an uninterrupted run would, so the
history is bitwise the same (except wall times). The config must be the same except
``max_generations`` (a stopped-at-budget run continues when it is raised; ``workers``
and ``tensorboard`` may change too).

Why pycma: it is maintained, it adapts the step size and covariance (also separable,
``CMA_diagonal=True``, for the larger families), it supports mirrored sampling
(``CMA_mirrors``), and it is already a dependency (the law search uses it).
"""

from __future__ import annotations

import math
import pickle
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.es.config import ESConfig
from agents.es.fitness import Evaluator, make_family
from agents.search.cma import (
    global_numpy_state,  # the law search's: cma draws from NumPy's global generator
)
from flockenv.config import ConfigError
from flockenv.io import write_atomic

CHECKPOINT_FORMAT = "flockenv-es/1"
#: Fitness told for a candidate whose evaluation is not finite.
BAD_FITNESS = -1.0e3
#: Config keys that may change on resume.
RESUMABLE_KEYS = ("max_generations", "workers", "tensorboard", "output", "backend", "address")
#: Keys added after runs were checkpointed, with the value that means what those runs
#: did: a checkpoint without the key resumes under that value.
ADDED_KEYS = {"unstable": "score"}


def new_state(cfg: ESConfig) -> dict[str, Any]:
    """A fresh run: CMA-ES at the family's start."""
    import cma

    family = make_family(cfg.family, cfg.family_options)
    x0 = family.x0(cfg.start)
    holder: dict[str, Any] = {"np_state": np.random.RandomState(cfg.seed).get_state()}
    opts: dict[str, Any] = {
        "popsize": cfg.popsize,
        "CMA_mirrors": cfg.popsize // 2,
        "CMA_mirrormethod": 0,
        "CMA_diagonal": bool(cfg.diagonal),
        "seed": np.nan,
        "randn": np.random.RandomState(cfg.seed).randn,
        "maxiter": np.inf,
        "maxfevals": np.inf,
        "tolfun": 0,
        "tolfunhist": 0,
        "tolflatfitness": np.inf,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        **cfg.cma_options,
    }
    try:
        with global_numpy_state(holder):
            es = cma.CMAEvolutionStrategy(x0.tolist(), cfg.sigma0, opts)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"cma: {exc}") from exc
    return {
        "format": CHECKPOINT_FORMAT,
        "config": cfg.to_dict(),
        "es": es,
        "np_state": holder["np_state"],
        "generation": 0,
        "history": [],
        "stop": None,
        "converged": False,
    }


def stopping_rule(
    history: Sequence[Mapping[str, Any]],
    sigma: float,
    sigma0: float,
    fraction: float,
    min_generations: int = 4,
) -> tuple[bool, str]:
    """The convergence test of the module docstring on ``history``.

    ``history``: rows with ``generation``, ``validated``, ``validated_se`` (NaN where
    not validated).

    Returns:
        ``(converged, reason)``.
    """
    if not history:
        return False, "no generation yet"
    g = int(history[-1]["generation"])
    val = [r for r in history if math.isfinite(r["validated"])]
    if g < min_generations or not val:
        return False, f"generation {g} < min_generations={min_generations}"
    start = g - max(1, math.ceil(g / 4))
    before = [r for r in val if r["generation"] <= start]
    if not before or val[-1]["generation"] <= start:
        return False, "no validation on both sides of the last quarter"
    gain = val[-1]["validated"] - before[-1]["validated"]
    se = val[-1]["validated_se"]
    plateau = gain < se if math.isfinite(se) else False
    small = sigma < fraction * sigma0
    reason = (
        f"validated gain over generations {before[-1]['generation']}..{g}: {gain:+.4g} "
        f"(se {se:.3g}); sigma {sigma:.3g} vs {fraction:g} x sigma0 = {fraction * sigma0:.3g}"
    )
    return bool(plateau and small), reason


def _check_resume(state: Mapping[str, Any], cfg: ESConfig) -> None:
    old, new = {**ADDED_KEYS, **dict(state["config"])}, cfg.to_dict()
    diff = sorted(
        k for k in set(old) | set(new) if k not in RESUMABLE_KEYS and old.get(k) != new.get(k)
    )
    if diff:
        raise ConfigError(
            f"{cfg.output}/checkpoint.pkl was written with other settings ({diff}); use another "
            "output folder, or delete the checkpoint to start again"
        )


def load_state(out: Path, cfg: ESConfig) -> dict[str, Any]:
    """The checkpoint of ``out`` if any (checked against ``cfg``), else a new run."""
    path = out / "checkpoint.pkl"
    if not path.exists():
        return new_state(cfg)
    with open(path, "rb") as fh:
        state = pickle.load(fh)
    if state.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path}: not an ES checkpoint ({state.get('format')!r})")
    _check_resume(state, cfg)
    state["config"] = cfg.to_dict()
    return state


def save_state(out: Path, state: Mapping[str, Any]) -> None:
    """Pickle ``state`` to ``out/checkpoint.pkl`` atomically."""
    write_atomic(out / "checkpoint.pkl", pickle.dumps(dict(state)))


def unstable_runs(records: Sequence[Mapping[str, Any]], n: int) -> np.ndarray:
    """How many runs of each candidate ``c0 .. c{n-1}`` became unstable (``terminated``).

    A burn-in that became unstable is its run's record (``terminated`` then holds too).
    """
    out = np.zeros(n, dtype=np.int64)
    for r in records:
        if r["terminated"]:
            out[int(str(r["label"])[1:])] += 1
    return out


def _finite(r: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(r), r, BAD_FITNESS)


def run_generation(cfg: ESConfig, state: dict[str, Any], ev: Evaluator, family: Any) -> dict:
    """One generation (module docstring); returns its history row (also appended)."""
    t0 = time.perf_counter()
    g = state["generation"] + 1
    es = state["es"]
    with global_numpy_state(state):
        xs = [np.asarray(x, dtype=np.float64) for x in es.ask()]
    seeds = cfg.generation_seeds(g)
    fit, _, records = ev.evaluate([family.policy(x, ev.v0) for x in xs], seeds)
    fit = _finite(fit)
    unstable = unstable_runs(records, len(xs))
    if cfg.unstable == "fail":
        fit = np.where(unstable > 0, BAD_FITNESS, fit)
    with global_numpy_state(state):
        es.tell(xs, [float(-f) for f in fit])
    mean_x = np.asarray(es.mean, dtype=np.float64).copy()
    validated = validated_se = math.nan
    validated_unstable = 0
    if g % cfg.validate_every == 0 or g == 1 or g == cfg.max_generations:
        v, vse, vrec = ev.evaluate([family.policy(mean_x, ev.v0)], cfg.validation_seeds)
        validated, validated_se = float(v[0]), float(vse[0])
        validated_unstable = int(unstable_runs(vrec, 1)[0])
        if cfg.unstable == "fail" and validated_unstable:
            validated = validated_se = math.nan
    row = {
        "generation": g,
        "best": float(fit.max()),
        "mean": float(fit.mean()),
        "sigma": float(es.sigma),
        "validated": validated,
        "validated_se": validated_se,
        "seeds": list(seeds),
        "fitness": [float(f) for f in fit],
        "best_x": [float(v) for v in xs[int(np.argmax(fit))]],
        "mean_x": [float(v) for v in mean_x],
        "wall_s": time.perf_counter() - t0,
        "unstable": int((unstable > 0).sum()),
        "validated_unstable": validated_unstable,
    }
    state["history"].append(row)
    state["generation"] = g
    return row


def run_es(cfg: ESConfig, progress: bool = True, log: Any = print) -> dict[str, Any]:
    """Run (or resume) ``cfg`` to its stopping rule or budget; write the outputs.

    Returns:
        The summary (:func:`agents.es.report.summary`).
    """
    from agents.es import report

    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    state = load_state(out, cfg)
    if (
        state["stop"] is not None
        and not state["converged"]
        and state["generation"] < cfg.max_generations
    ):
        state["stop"] = None  # the budget was raised: go on
    family = make_family(cfg.family, cfg.family_options)
    tb = report.TensorBoard(out / "tensorboard") if cfg.tensorboard else None
    summ: dict[str, Any] | None = None
    try:
        if state["stop"] is None:
            with Evaluator(
                cfg.eval_config,
                cfg.eval_overrides,
                cfg.sizes,
                cfg.workers,
                backend=cfg.backend,
                address=cfg.address,
            ) as ev:
                while state["stop"] is None:
                    row = run_generation(cfg, state, ev, family)
                    conv, reason = stopping_rule(
                        state["history"],
                        row["sigma"],
                        cfg.sigma0,
                        cfg.sigma_stop_fraction,
                        cfg.min_generations,
                    )
                    if conv:
                        state["stop"], state["converged"] = f"converged: {reason}", True
                    elif state["generation"] >= cfg.max_generations:
                        state["stop"] = (
                            f"not converged: max_generations={cfg.max_generations} reached "
                            f"({reason})"
                        )
                    save_state(out, state)
                    report.write_history(out / "history.csv", state["history"])
                    # Every generation, not only at the end: a run stopped between
                    # generations (killed, out of time) still has a summary.json
                    # ("not finished") whose best_x flockenv evaluate/analyze can score.
                    summ = _write_outputs(out, cfg, state, family)
                    if tb is not None:
                        tb.add(row)
                    if progress:
                        log(report.format_row(row))
    finally:
        if tb is not None:
            tb.close()
    # The last generation wrote them; a run resumed after it had stopped ran none.
    return summ if summ is not None else _write_outputs(out, cfg, state, family)


def _write_outputs(out: Path, cfg: ESConfig, state: dict[str, Any], family: Any) -> dict[str, Any]:
    """Write ``summary.json`` and ``learning_curve.png`` of ``state``; return the summary."""
    from agents.es import report

    summ = report.summary(cfg, state, family)
    report.write_summary(out / "summary.json", summ)
    report.plot_learning_curve(out / "learning_curve.png", state["history"], cfg)
    return summ


__all__ = [
    "BAD_FITNESS",
    "CHECKPOINT_FORMAT",
    "load_state",
    "new_state",
    "run_es",
    "run_generation",
    "save_state",
    "stopping_rule",
]
