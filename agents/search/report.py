"""What a law search writes: history, laws, the final comparison and the text report.

Every file is replaced atomically (:func:`flockenv.io.write_atomic`), so a killed
search leaves the previous version of each, never a torn one.

Outputs (in ``output``)
-----------------------
* ``best_law.json``: the incumbent (:func:`agents.laws.save_law`; loadable by
  :func:`agents.laws.load_law` and :func:`agents.policies.load_policy`), ``meta``:
  config, ``generation`` (when it became best), ``objective`` (on that generation's
  episodes) and ``objective_se`` (its episode-noise standard error),
  ``objective_later_mean`` / ``objective_later_generations``, ``evaluations``,
  ``episodes``, ``code_version`` (:func:`flockenv.provenance.code_id`: the git commit,
  ``+dirty`` if modified, else the package version) and, at the end,
  ``final_objective`` / ``final_objective_se``;
* ``mean_law.json``: the final CMA-ES mean (the search distribution's centre, less
  biased by selection noise than the best candidate);
* ``history.csv`` / ``history.jsonl``: one row per generation: ``gen``, ``evals``
  (candidates so far), ``episodes`` (so far, incumbent included), ``best_objective``
  (the best law so far, on this generation's episodes), ``best_generation``,
  ``gen_best, gen_mean, gen_std`` (over the candidates), ``sigma``, ``n_terminated``
  (unstable episodes), ``wall_s`` (cumulative), ``busy_s`` (CPU seconds in episodes),
  ``best_params``, ``mean_params`` (the CMA-ES mean);
* ``summary.json``: the final re-evaluation of ``best``, ``cma_mean`` and the
  ``references`` on common fresh episodes (objective, standard error, per-size means,
  paired difference to ``best`` with its standard error), the ranking, stop reason,
  budget and wall times;
* ``checkpoint.pkl``: the search state (:mod:`agents.search.cma`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.laws import save_law
from agents.search.config import SearchConfig, objective, objective_se
from flockenv.io import json_safe, write_atomic

HISTORY_FIELDS = (
    "gen",
    "evals",
    "episodes",
    "best_objective",
    "best_generation",
    "gen_best",
    "gen_mean",
    "gen_std",
    "sigma",
    "n_terminated",
    "wall_s",
    "busy_s",
    "best_params",
    "mean_params",
)
#: Every file a search writes (``--restart`` deletes them).
OUTPUT_FILES = (
    "checkpoint.pkl",
    "history.csv",
    "history.jsonl",
    "best_law.json",
    "mean_law.json",
    "summary.json",
)


# ----------------------------------------------------------------------- history
def write_history(out: Path, history: Sequence[Mapping[str, Any]]) -> None:
    """Write ``history.jsonl`` and ``history.csv`` (one row per generation)."""
    lines = [json.dumps(json_safe(row)) for row in history]
    write_atomic(out / "history.jsonl", "\n".join(lines) + ("\n" if lines else ""))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(HISTORY_FIELDS))
    w.writeheader()
    for row in history:
        w.writerow(
            {
                **row,
                "best_params": json.dumps(row["best_params"]),
                "mean_params": json.dumps(row["mean_params"]),
            }
        )
    write_atomic(out / "history.csv", buf.getvalue(), fsync=False)


# -------------------------------------------------------------------------- laws
def best_meta(cfg: SearchConfig, state: Mapping[str, Any], version: str) -> dict[str, Any]:
    """The ``meta`` of ``best_law.json`` during the search (module docstring)."""
    best = state["best"]
    return {
        "source": "flockenv search-law",
        "config": cfg.to_dict(),
        "generation": best["generation"],
        "objective": best["objective"],
        "objective_se": best["objective_se"],
        "objective_later_mean": (best["later_sum"] / best["later_n"] if best["later_n"] else None),
        "objective_later_generations": best["later_n"],
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "code_version": version,
    }


def write_best_law(
    cfg: SearchConfig, state: Mapping[str, Any], out: Path, meta: Mapping[str, Any]
) -> Path:
    """Write the incumbent of ``state`` to ``out/best_law.json`` with ``meta``."""
    return save_law(cfg.make_law(state["best"]["params"]), out / "best_law.json", json_safe(meta))


def write_mean_law(
    cfg: SearchConfig,
    state: Mapping[str, Any],
    out: Path,
    version: str,
    final: Mapping[str, Any] | None,
) -> Path:
    """Write the final CMA-ES mean to ``out/mean_law.json`` (with its final objective)."""
    es = state["es"]
    meta: dict[str, Any] = {
        "source": "flockenv search-law (final CMA-ES mean)",
        "config": cfg.to_dict(),
        "generation": state["generation"],
        "sigma": float(es.sigma),
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "code_version": version,
    }
    if final is not None:
        meta["final_objective"] = final["results"]["cma_mean"]["objective"]
        meta["final_objective_se"] = final["results"]["cma_mean"]["objective_se"]
        meta["final_episodes_per_size"] = cfg.final_seeds_per_size
    law = cfg.make_law([float(v) for v in es.mean])
    return save_law(law, out / "mean_law.json", json_safe(meta))


# ---------------------------------------------------------------------- summary
def final_results(
    cfg: SearchConfig,
    labels: Sequence[str],
    rewards: np.ndarray,
    terminated: np.ndarray,
    plan: Sequence[Sequence[tuple[int, int | None]]],
    wall_s: float,
) -> dict[str, Any]:
    """The ``final`` section of ``summary.json`` from the final re-evaluation.

    Args:
        cfg: the search.
        labels: the policies, ``"best"`` first.
        rewards, terminated: :meth:`agents.search.eval.Evaluator.run`'s arrays.
        plan: the common episodes.
        wall_s: seconds the re-evaluation took.
    """
    results = {}
    for label, r, term in zip(labels, rewards, terminated, strict=True):
        paired = r - rewards[0]  # common episodes: the difference is much less noisy
        results[label] = {
            "objective": objective(r),
            "objective_se": objective_se(r),
            "minus_best": objective(paired),
            "minus_best_se": objective_se(paired),
            "per_size": {s.label: float(np.mean(row)) for s, row in zip(cfg.sizes, r, strict=True)},
            "n_terminated": int(term.sum()),
        }
    return {
        "episodes_per_size": cfg.final_seeds_per_size,
        "plan": [[list(e) for e in eps] for eps in plan],
        "results": results,
        "ranking": sorted(results, key=lambda k: -results[k]["objective"]),
        "wall_s": round(wall_s, 3),
    }


def summary_of(
    cfg: SearchConfig, state: Mapping[str, Any], version: str, final: Mapping[str, Any] | None
) -> dict[str, Any]:
    """The content of ``summary.json`` (before the caller's timings)."""
    es = state["es"]
    mean = [float(v) for v in es.mean]
    return {
        "config": cfg.to_dict(),
        "generations": state["generation"],
        "evaluations": state["evals"],
        "episodes": state["episodes"],
        "stop": state["stop"],
        "search_wall_s": round(state["wall_s"], 3),
        "code_version": version,
        "best": {**state["best"], "law": repr(cfg.make_law(state["best"]["params"]))},
        "cma_mean": {"params": mean, "sigma": float(es.sigma), "law": repr(cfg.make_law(mean))},
        "final": final,
    }


def write_summary(path: Path, summary: Mapping[str, Any]) -> dict[str, Any]:
    """Write ``summary.json`` (strict JSON: non-finite numbers as ``null``); returns it."""
    summary = json_safe(summary)
    write_atomic(path, json.dumps(summary, indent=2) + "\n")
    return summary


# -------------------------------------------------------------------------- text
def _f(x: Any, spec: str = ".5f") -> str:
    return format(x, spec) if isinstance(x, int | float) and math.isfinite(x) else "n/a"


def format_report(summary: Mapping[str, Any], out: Path) -> str:
    """The text report of a finished search (what ``flockenv search-law`` prints)."""
    best = summary["best"]
    lines = [
        f"search-law: {summary['generations']} generations, {summary['evaluations']} "
        f"candidates, {summary['episodes']} episodes"
        + (f" (CMA-ES stopped: {summary['stop']})" if summary.get("stop") else ""),
        f"best law: {best['law']} (best since generation {best['generation']}, objective "
        f"{_f(best['objective'])} +- {_f(best['objective_se'])} there"
        + (
            f", {best['later_sum'] / best['later_n']:.5f} mean of {best['later_n']} later "
            "generations)"
            if best.get("later_n")
            else ")"
        ),
        f"CMA mean: {summary['cma_mean']['law']} (sigma {summary['cma_mean']['sigma']:.3g})",
    ]
    final = summary.get("final")
    if final:
        lines.append(f"final re-evaluation ({final['episodes_per_size']} fresh episodes per size):")
        for label in final["ranking"]:
            r = final["results"][label]
            sizes = ", ".join(f"{k}: {v:.4f}" for k, v in r["per_size"].items())
            diff = (
                f"  best {_f(-r['minus_best'], '+.5f')} +- {_f(r['minus_best_se'])}"
                if label != "best"
                else " " * 27
            )
            obj = f"{_f(r['objective'], '+.5f')} +- {_f(r['objective_se'])}"
            lines.append(
                f"  {label:26s} {obj}{diff}  ({sizes})"
                + (f"  [{r['n_terminated']} unstable]" if r["n_terminated"] else "")
            )
    lines.append(f"outputs in {out}")
    return "\n".join(lines)


__all__ = [
    "HISTORY_FIELDS",
    "OUTPUT_FILES",
    "best_meta",
    "final_results",
    "format_report",
    "summary_of",
    "write_best_law",
    "write_history",
    "write_mean_law",
    "write_summary",
]
