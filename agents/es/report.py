"""Outputs of an ES run: ``history.csv``, ``summary.json``, TensorBoard, ``learning_curve.png``.

``python -m agents.es.report RUN_DIR`` prints the run's generations as the markdown table the
learning study shows (:func:`history_table`, read from the run's ``checkpoint.pkl``);
``python -m agents.es.report --compare EVAL_DIR`` the final evaluation's statistic
(:func:`final_table`: every law against the baselines, paired by seed).
"""

from __future__ import annotations

import csv
import io
import json
import math
import pickle
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from flockenv.io import json_safe, save_figure, write_atomic
from flockenv.provenance import code_version

HISTORY_COLUMNS = (
    "generation",
    "best",
    "mean",
    "sigma",
    "validated",
    "validated_se",
    "wall_s",
    "unstable",
    "validated_unstable",
)


def compare(
    records: Sequence[Mapping[str, Any]], base: str, labels: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """The final evaluation's statistic: each law's reward minus ``base``'s, paired by seed.

    ``docs/studies/learning/configs/eval/flock_v1_es_final.yaml`` pre-registers it: every ES
    run's best incumbent against ``linear g=0.1 (policy)`` and ``marginal lam=0.01 (policy)``
    on the same seeds.
    ``records`` are an evaluation's run records (``runs.jsonl``). Each row: ``label``,
    ``diff`` (the size-averaged reward difference, :func:`baselines.evaluate.report.summarize`'s
    ``reward``), ``se_paired`` and ``pairs`` (:func:`baselines.evaluate.report.paired_se`),
    ``se`` (the two rewards' seed noises independent) and ``z_paired = diff / se_paired``.

    Args:
        records: run records.
        base: the label every other law is compared with.
        labels: the laws (default: every label but ``base``, in first-seen order).

    Raises:
        ValueError: ``base`` or a label has no records.
    """
    from baselines.evaluate.report import aggregate, paired_se, summarize

    seen = list(dict.fromkeys(r["label"] for r in records))
    labels = [x for x in seen if x != base] if labels is None else list(labels)
    missing = [x for x in [base, *labels] if x not in seen]
    if missing:
        raise ValueError(f"compare: no records of {missing} (labels: {seen})")
    sizes = list(dict.fromkeys(r["size"] for r in records))
    rows = aggregate(records, sizes, [base, *labels])
    summ = {s["label"]: s for s in summarize(rows, [base, *labels])}
    out = []
    for lab in labels:
        a, b = summ[lab], summ[base]
        se_p, pairs = paired_se(records, lab, base)
        diff = a["reward"] - b["reward"]
        out.append(
            {
                "label": lab,
                "base": base,
                "diff": diff,
                "se_paired": se_p,
                "pairs": pairs,
                "se": math.hypot(a["reward_se"], b["reward_se"]),
                "z_paired": diff / se_p if se_p > 0 else math.nan,
            }
        )
    return out


#: The final evaluation's two baselines, scored through the policy path (its registration).
FINAL_BASES = ("linear g=0.1 (policy)", "marginal lam=0.01 (policy)")


def read_runs(path: str | Path) -> list[dict[str, Any]]:
    """An evaluation's ``runs.jsonl`` records, the last of each job key (as ``--resume`` keeps).

    NaN comes back for ``null``; a line cut short by a kill is skipped
    (:func:`baselines.evaluate.run.logged_runs`).
    """
    from baselines.evaluate.run import logged_runs

    return list(logged_runs(Path(path)).values())


def final_table(records: Sequence[Mapping[str, Any]], bases: Sequence[str] = FINAL_BASES) -> str:
    """The final evaluation's statistic as a markdown table, one row per law.

    Columns: the law, its runs and how many became unstable (``terminated``), its
    size-averaged reward ± seed noise, and for each of ``bases`` the difference
    (:func:`compare`: law minus base, paired by seed) ± its paired se, with ``z`` and the
    number of seed pairs. A law with an unstable run is marked: by the registration it
    does not count as beating a baseline.

    Raises:
        ValueError: a base has no records.
    """
    from baselines.evaluate.report import aggregate, summarize

    labels = list(dict.fromkeys(r["label"] for r in records))
    sizes = list(dict.fromkeys(r["size"] for r in records))
    summ = {s["label"]: s for s in summarize(aggregate(records, sizes, labels), labels)}
    diffs = {b: {c["label"]: c for c in compare(records, b, labels)} for b in bases}
    head = ["law", "runs", "unstable runs", "reward ± se"]
    head += [f"− {b} (paired se, z, pairs)" for b in bases]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lab in sorted(labels, key=lambda x: -summ[x]["reward"]):
        runs = [r for r in records if r["label"] == lab]
        bad = sum(bool(r["terminated"]) for r in runs)
        cells = [lab, str(len(runs)), f"{bad} ⚠" if bad else "0"]
        cells.append(f"{summ[lab]['reward']:.4f} ± {summ[lab]['reward_se']:.4f}")
        for b in bases:
            c = diffs[b].get(lab)
            cells.append(
                "–"
                if c is None or lab == b
                else f"{c['diff']:+.4f} ± {c['se_paired']:.4f} ({c['z_paired']:+.1f}σ, "
                f"{c['pairs']})"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_history(path: Path, history: Sequence[Mapping[str, Any]]) -> None:
    """``history.csv``: one row per generation (:data:`HISTORY_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HISTORY_COLUMNS)
    for r in history:
        # Rows of runs checkpointed before the unstable counts were kept leave them empty.
        w.writerow([r.get(k, "") if k != "wall_s" else f"{r[k]:.3f}" for k in HISTORY_COLUMNS])
    write_atomic(path, buf.getvalue())


def format_row(r: Mapping[str, Any]) -> str:
    """One log line per generation."""
    val = (
        ""
        if not math.isfinite(r["validated"])
        else (f" validated {r['validated']:+.4f} ± {r['validated_se']:.4f}")
    )
    bad = ""
    if r.get("unstable"):
        bad += f" unstable {r['unstable']}"
    if r.get("validated_unstable"):
        bad += f" (incumbent unstable in {r['validated_unstable']} runs)"
    return (
        f"gen {r['generation']}: best {r['best']:+.4f} mean {r['mean']:+.4f} "
        f"sigma {r['sigma']:.4g}{val}{bad} ({r['wall_s']:.1f} s)"
    )


def history_table(history: Sequence[Mapping[str, Any]], max_params: int = 4) -> str:
    """The generations as a markdown table: validated fitness ± se, sigma, the CMA mean, wall s.

    The CMA mean's coordinates are shown when there are at most ``max_params`` of them
    (the poly family's coefficients); larger families show none. A generation without a
    validation shows ``–``; unstable candidates, when any generation had some, get a column.
    """
    dims = {len(r["mean_x"]) for r in history}
    show_x = bool(dims) and max(dims) <= max_params
    bad = any(r.get("unstable") for r in history)
    head = ["generation", "validated fitness ± se", "σ"]
    if show_x:
        head.append("CMA mean")
    if bad:
        head.append("unstable candidates")
    head.append("wall s")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in history:
        v = r["validated"]
        cells = [
            str(r["generation"]),
            f"{v:.3f} ± {r['validated_se']:.3f}" if math.isfinite(v) else "–",
            f"{r['sigma']:.3f}",
        ]
        if show_x:
            cells.append(", ".join(f"{x:+.3f}" for x in r["mean_x"]))
        if bad:
            cells.append(str(r.get("unstable", "")))
        cells.append(f"{r['wall_s']:.0f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.es.report RUN_DIR``: print :func:`history_table` of the run.

    ``python -m agents.es.report --compare EVAL_DIR [BASE ...]``: print :func:`final_table`
    of an evaluation's ``runs.jsonl`` against the labels ``BASE`` (default
    :data:`FINAL_BASES`: the final evaluation's statistic).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    usage = "usage: python -m agents.es.report RUN_DIR | --compare EVAL_DIR [BASE ...]"
    if len(args) >= 2 and args[0] == "--compare":
        bases = args[2:] or list(FINAL_BASES)
        try:
            print(final_table(read_runs(Path(args[1]) / "runs.jsonl"), bases))
        except (OSError, ValueError) as exc:
            print(f"agents.es.report: {exc}", file=sys.stderr)
            return 2
        return 0
    if len(args) != 1 or args[0].startswith("-"):
        print(usage, file=sys.stderr)
        return 2
    path = Path(args[0]) / "checkpoint.pkl"
    try:
        with open(path, "rb") as f:
            state = pickle.load(f)  # noqa: S301 - the run's own checkpoint
    except OSError as exc:
        print(f"agents.es.report: cannot read {path}: {exc}", file=sys.stderr)
        return 2
    print(history_table(state["history"]))
    return 0


def summary(cfg: Any, state: Mapping[str, Any], family: Any) -> dict[str, Any]:
    """``summary.json``: the incumbent, the best validated incumbent, stop and provenance.

    ``best_x`` is the incumbent (CMA mean) with the highest validated fitness: chosen on
    the validation seeds, so its validated fitness is biased upwards; only an
    evaluation on the task's own seeds (``flockenv evaluate``) scores it.
    """
    hist = list(state["history"])
    val = [r for r in hist if math.isfinite(r["validated"])]
    best = max(val, key=lambda r: r["validated"]) if val else None
    final_x = list(hist[-1]["mean_x"]) if hist else list(map(float, family.x0(cfg.start)))
    return {
        "family": cfg.family,
        "start": cfg.start,
        "generations": int(state["generation"]),
        "converged": bool(state["converged"]),
        "stopping_reason": state["stop"] or "not finished",
        "best_x": list(best["mean_x"]) if best else final_x,
        "best_generation": int(best["generation"]) if best else None,
        "best_validated": float(best["validated"]) if best else math.nan,
        "best_validated_se": float(best["validated_se"]) if best else math.nan,
        "best_describe": family.describe(best["mean_x"] if best else final_x),
        "final_x": final_x,
        "final_validated": float(val[-1]["validated"]) if val else math.nan,
        "evaluations": sum(len(r["fitness"]) for r in hist),
        "wall_s": float(sum(r["wall_s"] for r in hist)),
        "config": cfg.to_dict(),
        "code_version": code_version(),
    }


def write_summary(path: Path, summ: Mapping[str, Any]) -> None:
    """``summary.json`` (strict JSON, NaN as null)."""
    write_atomic(path, json.dumps(json_safe(dict(summ)), indent=2, allow_nan=False) + "\n")


def plot_learning_curve(path: Path, history: Sequence[Mapping[str, Any]], cfg: Any) -> None:
    """``learning_curve.png``: population best/mean and validated incumbent ± se."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    g = [r["generation"] for r in history]
    ax.plot(g, [r["best"] for r in history], ".-", label="population best", alpha=0.6)
    ax.plot(g, [r["mean"] for r in history], ".-", label="population mean", alpha=0.6)
    val = [r for r in history if math.isfinite(r["validated"])]
    if val:
        ax.errorbar(
            [r["generation"] for r in val],
            [r["validated"] for r in val],
            yerr=[0.0 if not math.isfinite(r["validated_se"]) else r["validated_se"] for r in val],
            fmt="o-",
            color="k",
            label="incumbent, validation seeds",
        )
    ax.set_xlabel("generation")
    ax.set_ylabel("reward per step")
    ax.set_title(f"ES {cfg.family} ({cfg.start} start)")
    ax.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


class TensorBoard:
    """TensorBoard scalars per generation when ``tensorboard`` imports (else nothing)."""

    def __init__(self, logdir: Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self.writer = None
            return
        self.writer = SummaryWriter(str(logdir))

    def add(self, r: Mapping[str, Any]) -> None:
        """The scalars of one history row."""
        if self.writer is None:
            return
        g = int(r["generation"])
        for key, tag in (
            ("best", "es/best"),
            ("mean", "es/mean"),
            ("sigma", "es/sigma"),
            ("wall_s", "es/seconds_per_generation"),
            ("validated", "es/validated"),
        ):
            if math.isfinite(r[key]):
                self.writer.add_scalar(tag, r[key], g)
        self.writer.flush()

    def close(self) -> None:
        """Flush and close."""
        if self.writer is not None:
            self.writer.close()


if __name__ == "__main__":
    raise SystemExit(main())
