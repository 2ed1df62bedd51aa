"""The CMA-ES loop of the law search: state, generations, checkpoint/resume, final re-run.

:func:`run_search` runs (or resumes, or just reports) a search: one
:class:`agents.search.eval.Evaluator` for all generations, one :func:`run_generation`
per CMA-ES ask/tell, a checkpoint every ``checkpoint_every`` generations, the outputs
of :mod:`agents.search.report`, and at the end :func:`final_evaluation` of the best
law, the CMA-ES mean and the references on common fresh episodes.

**The best law (incumbent).** Episodes differ between generations, so objectives of
different generations are not comparable (an easy set of episodes lifts every
candidate). The best law so far is therefore re-run in every generation on that
generation's episodes, beside the ``popsize`` candidates (one extra policy per
generation, not told to CMA-ES), and a candidate replaces it only by beating it on
those same episodes. The incumbent's objectives in the generations after the one it
won are kept (``objective_later_mean``: an estimate free of the selection bias).

**Determinism.** CMA-ES samples from its own ``numpy.random.RandomState(seed)``
(option ``randn``; the global NumPy generator is also isolated around every CMA call,
:func:`global_numpy_state`), episode rewards are gathered by index, not completion
order, so the same config gives the same history with 1 or 2 workers, and resuming
gives the same result as not stopping.

Resume
------
Rerunning the same command resumes from ``checkpoint.pkl`` (the pickled search state:
CMA-ES object, history, incumbent and RNG states, written atomically): a run killed
(even by SIGKILL) loses at most the generations since the last checkpoint (with the
default ``checkpoint_every: 1``, only the one in progress), and the resumed run ends
exactly where an uninterrupted one would. ``cma.generations`` may be raised to
continue a finished run; the other :data:`RESUMABLE_KEYS` (``workers``,
``threads_per_worker``, ``output``, ``checkpoint_every``, ``final_seeds_per_size``,
``references`` and ``env.snapshot_dir``) may change too. Any other difference from
the checkpoint's config raises ``ConfigError`` naming the keys (``restart=True`` /
``--restart`` discards the old outputs instead). A finished run (its generations done,
or CMA-ES stopped, and ``summary.json`` written) returns at once; delete
``summary.json`` to redo only the final re-evaluation (e.g. with other ``references``).
"""

from __future__ import annotations

import contextlib
import json
import pickle
import sys
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.search.config import SearchConfig, episode_plan, objective, objective_se
from agents.search.eval import Evaluator, law_policy
from agents.search.report import (
    OUTPUT_FILES,
    best_meta,
    final_results,
    summary_of,
    write_best_law,
    write_history,
    write_mean_law,
    write_summary,
)
from flockenv.config import ConfigError
from flockenv.io import progress_enabled, write_atomic
from flockenv.provenance import code_id

CHECKPOINT_FORMAT = 1
#: Keys whose change does not change the search (allowed when resuming).
RESUMABLE_KEYS = (
    "workers",
    "threads_per_worker",
    "output",
    "checkpoint_every",
    "final_seeds_per_size",
    "references",
    "cma.generations",
    "env.snapshot_dir",
)


# ------------------------------------------------------------------------ state
@contextlib.contextmanager
def global_numpy_state(holder: dict) -> Iterator[None]:
    """Run a block with NumPy's global generator set to ``holder["np_state"]`` (and save it)."""
    # cma draws from the legacy global generator unless told otherwise: isolate it.
    saved = np.random.get_state()  # noqa: NPY002
    np.random.set_state(holder["np_state"])  # noqa: NPY002
    try:
        yield
    finally:
        holder["np_state"] = np.random.get_state()  # noqa: NPY002
        np.random.set_state(saved)  # noqa: NPY002


def new_state(cfg: SearchConfig) -> dict[str, Any]:
    """The state of a search before its first generation (a fresh CMA-ES at ``cfg.x0``).

    Raises:
        ConfigError: ``cma`` rejected the options.
    """
    import cma

    holder: dict[str, Any] = {"np_state": np.random.RandomState(cfg.seed).get_state()}
    opts: dict[str, Any] = {
        "popsize": cfg.cma.popsize,
        "seed": np.nan,  # sampling uses our own generator (randn below)
        "randn": np.random.RandomState(cfg.seed).randn,
        "maxiter": np.inf,  # the generation budget is ours (it may grow on resume)
        "maxfevals": np.inf,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        **cfg.cma.options,
    }
    if cfg.cma.bound is not None:
        opts["bounds"] = [-cfg.cma.bound, cfg.cma.bound]
    if cfg.cma.stds is not None:
        opts["CMA_stds"] = list(cfg.cma.stds)
    try:
        with global_numpy_state(holder):
            es = cma.CMAEvolutionStrategy(cfg.x0.tolist(), cfg.cma.sigma0, opts)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"cma: {exc}") from exc
    return {
        "format": CHECKPOINT_FORMAT,
        "es": es,
        "np_state": holder["np_state"],
        "generation": 0,
        "evals": 0,
        "episodes": 0,
        "history": [],
        "best": None,
        "stop": None,
        "wall_s": 0.0,
    }


# ------------------------------------------------------------------- checkpoint
def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and k in ("env", "cma"):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def fingerprint(cfg: SearchConfig) -> dict[str, Any]:
    """The flattened config keys that must match to resume (all but :data:`RESUMABLE_KEYS`)."""
    flat = _flatten(cfg.to_dict())
    return {k: v for k, v in flat.items() if k not in RESUMABLE_KEYS}


def load_checkpoint(path: Path, cfg: SearchConfig) -> dict[str, Any]:
    """Read ``checkpoint.pkl`` for ``cfg``.

    Raises:
        ConfigError: not a checkpoint, written by a different search, or with more
            generations than ``cfg.cma.generations``.
    """
    with open(path, "rb") as fh:
        state = pickle.load(fh)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path}: not a search checkpoint of format {CHECKPOINT_FORMAT}")
    old, new = state["fingerprint"], fingerprint(cfg)
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if diff:
        detail = "; ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in diff[:6])
        raise ConfigError(
            f"{path}: the checkpoint was written by a different search config ({detail}); "
            "rerun with --restart to discard it, or choose another output folder"
        )
    if state["generation"] > cfg.cma.generations and not state["stop"]:
        raise ConfigError(
            f"{path}: the checkpoint already has {state['generation']} generations, more "
            f"than cma.generations={cfg.cma.generations}; use --restart or "
            f"cma.generations>={state['generation']}"
        )
    return state


def save_checkpoint(out: Path, cfg: SearchConfig, state: dict[str, Any]) -> None:
    """Write ``state`` (with the config's fingerprint) to ``out/checkpoint.pkl`` atomically."""
    state["fingerprint"] = fingerprint(cfg)
    state["config"] = cfg.to_dict()
    write_atomic(out / "checkpoint.pkl", pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))


# ------------------------------------------------------------------- generations
def run_generation(cfg: SearchConfig, state: dict[str, Any], ev: Evaluator) -> bool:
    """One generation: ask, evaluate (with the incumbent), tell; returns "new best"."""
    gen = state["generation"]
    es = state["es"]
    with global_numpy_state(state):
        xs = es.ask()
    policies = [law_policy(cfg, x) for x in xs]
    best = state["best"]
    if best is not None:  # the incumbent runs on the same episodes as the candidates
        policies.append(law_policy(cfg, best["params"]))
    busy0 = ev.busy_s
    rewards, terminated = ev.run(policies, episode_plan(cfg, gen))
    objs = [objective(r) for r in rewards]
    cand = objs[: len(xs)]
    with global_numpy_state(state):
        es.tell(xs, [-f for f in cand])
        stop = {k: str(v) for k, v in dict(es.stop()).items()}
    i_best = int(np.argmax(cand))
    improved = best is None or cand[i_best] > objs[-1]
    if best is not None and not improved:
        best["later_sum"] += objs[-1]
        best["later_n"] += 1
    if improved:
        state["best"] = best = {
            "params": [float(v) for v in xs[i_best]],
            "objective": cand[i_best],
            "objective_se": objective_se(rewards[i_best]),
            "generation": gen + 1,
            "later_sum": 0.0,
            "later_n": 0,
        }
    state["generation"] = gen + 1
    state["stop"] = stop or None
    state["evals"] += len(xs)
    state["episodes"] += rewards.size
    state["history"].append(
        {
            "gen": gen + 1,
            "evals": state["evals"],
            "episodes": state["episodes"],
            "best_objective": cand[i_best] if improved else objs[-1],
            "best_generation": best["generation"],
            "gen_best": cand[i_best],
            "gen_mean": float(np.mean(cand)),
            "gen_std": float(np.std(cand)),
            "sigma": float(es.sigma),
            "n_terminated": int(terminated.sum()),
            "wall_s": 0.0,
            "busy_s": round(ev.busy_s - busy0, 3),
            "best_params": list(best["params"]),
            "mean_params": [float(v) for v in es.mean],
        }
    )
    return improved


def final_evaluation(
    cfg: SearchConfig, state: Mapping[str, Any], ev: Evaluator
) -> dict[str, Any] | None:
    """Re-run ``best``, ``cma_mean`` and the references on common fresh episodes.

    Returns:
        The ``final`` section of ``summary.json``
        (:func:`agents.search.report.final_results`), or ``None`` when
        ``final_seeds_per_size`` is 0.
    """
    if cfg.final_seeds_per_size <= 0:
        return None
    policies = {
        "best": law_policy(cfg, state["best"]["params"]),
        "cma_mean": law_policy(cfg, [float(v) for v in state["es"].mean]),
    }
    for spec in cfg.references:
        policies[spec] = {"spec": spec}
    t = time.perf_counter()
    plan = episode_plan(cfg, None)
    rewards, terminated = ev.run(list(policies.values()), plan)
    return final_results(cfg, list(policies), rewards, terminated, plan, time.perf_counter() - t)


# ------------------------------------------------------------------------ search
def run_search(cfg: SearchConfig, progress: bool = True, restart: bool = False) -> dict[str, Any]:
    """Run (or resume, or just report) the search of ``cfg``; returns the summary.

    Args:
        cfg: the search.
        progress: show a progress bar (one tick per generation).
        restart: discard the outputs of an earlier run in ``cfg.output`` first.

    Returns:
        The content of ``summary.json`` plus ``"new_generations"`` (generations run by
        this call; 0 for a finished run).

    Raises:
        ConfigError: a checkpoint from a different config (see the module docstring).
    """
    from tqdm import tqdm

    out = Path(cfg.output)
    if restart:
        for name in OUTPUT_FILES:
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoint.pkl"
    state = load_checkpoint(ckpt, cfg) if ckpt.exists() else new_state(cfg)
    summary_path = out / "summary.json"

    def finished() -> bool:
        return bool(state["stop"]) or state["generation"] >= cfg.cma.generations

    if finished() and summary_path.exists():
        summary = json.loads(summary_path.read_text())
        if summary.get("generations") == state["generation"]:
            summary["new_generations"] = 0
            return summary
    version = code_id()
    write_history(out, state["history"])
    if state["best"] is not None:
        write_best_law(cfg, state, out, best_meta(cfg, state, version))
    new_gens = 0
    t_start = time.perf_counter()
    wall0 = state["wall_s"]
    with Evaluator(cfg) as ev:
        t = time.perf_counter()
        ev.prepare_snapshots()
        t_snap = time.perf_counter() - t
        bar = tqdm(
            total=cfg.cma.generations,
            initial=min(state["generation"], cfg.cma.generations),
            desc="search-law",
            unit="gen",
            disable=not progress_enabled(progress),
            file=sys.stderr,
        )
        try:
            while not finished():
                improved = run_generation(cfg, state, ev)
                state["wall_s"] = wall0 + time.perf_counter() - t_start
                state["history"][-1]["wall_s"] = round(state["wall_s"], 3)
                new_gens += 1
                if state["generation"] % cfg.checkpoint_every == 0 or finished():
                    save_checkpoint(out, cfg, state)
                write_history(out, state["history"])
                if improved:
                    write_best_law(cfg, state, out, best_meta(cfg, state, version))
                row = state["history"][-1]
                bar.set_postfix_str(
                    f"best {row['best_objective']:.4f} mean {row['gen_mean']:.4f} "
                    f"sigma {row['sigma']:.3g}"
                )
                bar.update(1)
        finally:
            bar.close()
        t_search = time.perf_counter() - t_start
        save_checkpoint(out, cfg, state)
        final = final_evaluation(cfg, state, ev)
    meta = best_meta(cfg, state, version)
    if final is not None:
        meta["final_objective"] = final["results"]["best"]["objective"]
        meta["final_objective_se"] = final["results"]["best"]["objective_se"]
        meta["final_episodes_per_size"] = cfg.final_seeds_per_size
    write_best_law(cfg, state, out, meta)
    write_mean_law(cfg, state, out, version, final)
    summary = summary_of(cfg, state, version, final)
    summary.update(
        {
            "snapshot_s": round(t_snap, 3),
            "this_call_s": round(time.perf_counter() - t_start, 3),
            "this_call_search_s": round(t_search, 3),
        }
    )
    summary = write_summary(summary_path, summary)
    summary["new_generations"] = new_gens
    return summary


__all__ = [
    "CHECKPOINT_FORMAT",
    "RESUMABLE_KEYS",
    "final_evaluation",
    "fingerprint",
    "global_numpy_state",
    "load_checkpoint",
    "new_state",
    "run_generation",
    "run_search",
    "save_checkpoint",
]
