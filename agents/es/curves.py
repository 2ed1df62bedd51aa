r"""Learning curves of several ES runs: one panel per registration, its optimiser seeds as a band.

    python -m agents.es.curves RUN_DIR [RUN_DIR ...] --out FIG.png [--reference SPEC ...]

Every run folder's ``checkpoint.pkl`` (a finished run or one still going) gives its config
and history. Runs are grouped by **registration**: the folder name without its trailing
``_s<seed>`` (``flock_v1_mlp_s0`` and ``flock_v1_mlp_s1`` are ``flock_v1_mlp``); the runs
of a group must have the same config but for the seed and the keys that may change on
resume (:data:`PER_RUN_KEYS`), else :class:`ValueError` names the key. Each group gets a
panel: the validated fitness of every seed's incumbent (± its se) against the generation,
and, where at least two seeds were validated at a generation, the band between the lowest
and the highest of them.

``--reference SPEC`` (repeatable, e.g. ``baseline:linear:g=0.1``) scores a policy on the
runs' validation seeds through the same :class:`agents.es.fitness.Evaluator` the runs
validate with (so its value is comparable with the curves: same seeds, sizes, protocol),
and draws it across every panel as a line with its ± se band. The runs must then share
``eval_config``, ``eval_overrides``, ``sizes`` and ``validation_seeds``.

Beside ``FIG.png`` it writes ``FIG.json`` (the curves and references plotted) and prints a
markdown table per run (:func:`runs_table`).
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flockenv.io import json_safe, save_figure, write_atomic

#: Config keys that may differ between the runs of one registration.
PER_RUN_KEYS = ("seed", "output", "workers", "tensorboard", "max_generations")
#: The config keys a validation reference depends on: the runs must agree on them.
VALIDATION_KEYS = ("eval_config", "eval_overrides", "sizes", "validation_seeds")
_SEED_SUFFIX = re.compile(r"_s\d+$")


@dataclass
class RunCurve:
    """One run's validated learning curve.

    Attributes:
        path: the run folder.
        group: its registration (the folder name without ``_s<seed>``).
        config: the run's ESConfig as a dict (``checkpoint.pkl``'s ``config``).
        generation, validated, validated_se: the validated generations (finite values
            only: an unstable incumbent under ``unstable: fail`` has none).
        generations: generations run so far.
        stop: the stopping reason (empty while the run is going).
    """

    path: Path
    group: str
    config: dict[str, Any]
    generation: list[int] = field(default_factory=list)
    validated: list[float] = field(default_factory=list)
    validated_se: list[float] = field(default_factory=list)
    generations: int = 0
    stop: str = ""

    @property
    def seed(self) -> int:
        """The optimiser seed."""
        return int(self.config["seed"])


def read_run(path: str | Path) -> RunCurve:
    """A run folder's :class:`RunCurve`, from its ``checkpoint.pkl``.

    Raises:
        ValueError: the folder has no readable checkpoint.
    """
    path = Path(path)
    try:
        with open(path / "checkpoint.pkl", "rb") as f:
            state = pickle.load(f)  # noqa: S301 - the run's own checkpoint
    except (OSError, pickle.UnpicklingError, EOFError) as exc:
        raise ValueError(f"{path}: no readable ES checkpoint.pkl ({exc})") from exc
    run = RunCurve(
        path=path,
        group=_SEED_SUFFIX.sub("", path.resolve().name),
        config=dict(state["config"]),
        generations=int(state["generation"]),
        stop=str(state.get("stop") or ""),
    )
    for r in state["history"]:
        if math.isfinite(r["validated"]):
            run.generation.append(int(r["generation"]))
            run.validated.append(float(r["validated"]))
            run.validated_se.append(float(r["validated_se"]))
    return run


def group_runs(runs: Sequence[RunCurve]) -> dict[str, list[RunCurve]]:
    """The runs by registration, in first-seen order, each group sorted by seed.

    Raises:
        ValueError: two runs of a group differ in a config key other than
            :data:`PER_RUN_KEYS`, or share a seed.
    """
    groups: dict[str, list[RunCurve]] = {}
    for run in runs:
        groups.setdefault(run.group, []).append(run)
    for name, members in groups.items():
        members.sort(key=lambda r: r.seed)
        first = members[0]
        for other in members[1:]:
            for key in sorted(set(first.config) | set(other.config)):
                if key in PER_RUN_KEYS:
                    continue
                if first.config.get(key) != other.config.get(key):
                    raise ValueError(
                        f"{name}: {other.path} and {first.path} differ in {key!r} "
                        f"({other.config.get(key)!r} vs {first.config.get(key)!r}); the runs of "
                        "one registration differ only in the seed (rename the folders to "
                        "group them apart)"
                    )
            if other.seed == first.seed:
                raise ValueError(f"{name}: {other.path} and {first.path} have the same seed")
            first = other
    return groups


def seed_band(
    members: Sequence[RunCurve],
) -> tuple[list[int], list[float], list[float]]:
    """``(generations, low, high)``: the lowest and highest validated fitness over seeds.

    Only generations validated in at least two of ``members`` are kept.
    """
    by_gen: dict[int, list[float]] = {}
    for run in members:
        for g, v in zip(run.generation, run.validated, strict=True):
            by_gen.setdefault(g, []).append(v)
    gens = sorted(g for g, vs in by_gen.items() if len(vs) >= 2)
    return gens, [min(by_gen[g]) for g in gens], [max(by_gen[g]) for g in gens]


def shared_validation(runs: Sequence[RunCurve]) -> dict[str, Any]:
    """The :data:`VALIDATION_KEYS` the runs share.

    Raises:
        ValueError: two runs differ in one of them (a reference would fit one only).
    """
    first = runs[0]
    out = {k: first.config.get(k) for k in VALIDATION_KEYS}
    for run in runs[1:]:
        for k in VALIDATION_KEYS:
            if run.config.get(k) != out[k]:
                raise ValueError(
                    f"--reference: {run.path} and {first.path} differ in {k!r}, so no one "
                    "reference is on their validation seeds; plot them separately"
                )
    return out


def validation_references(
    runs: Sequence[RunCurve], specs: Sequence[str], workers: int = 1
) -> dict[str, dict[str, float]]:
    """Each policy ``spec`` scored on the runs' validation seeds: ``{spec: {value, se}}``.

    The same :class:`agents.es.fitness.Evaluator` as the runs' validations (their
    ``eval_config``, ``eval_overrides``, ``sizes``), so a reference is comparable with the
    validated fitness of the curves. Also ``unstable``: the spec's runs that became
    unstable.
    """
    from agents.es.fitness import Evaluator
    from agents.es.run import unstable_runs

    if not specs:
        return {}
    val = shared_validation(runs)
    ev = Evaluator(
        val["eval_config"], list(val["eval_overrides"] or []), val["sizes"], workers=workers
    )
    reward, se, records = ev.evaluate(list(specs), list(val["validation_seeds"]))
    bad = unstable_runs(records, len(specs))
    return {
        s: {"value": float(r), "se": float(e), "unstable": int(b)}
        for s, r, e, b in zip(specs, reward, se, bad, strict=True)
    }


def plot_curves(
    path: str | Path,
    groups: Mapping[str, Sequence[RunCurve]],
    references: Mapping[str, Mapping[str, float]] | None = None,
    ylim: tuple[float, float] | None = None,
) -> Path:
    """The figure: one panel per group (:mod:`agents.es.curves`), shared y axis.

    ``ylim``: the y range (default: matplotlib's, which the first generations' low values
    of a zero-force start can stretch).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(groups)
    fig, axes = plt.subplots(
        1, len(names), figsize=(4.2 * len(names), 3.6), sharey=True, squeeze=False
    )
    ref_colors = ("tab:red", "tab:green", "tab:purple", "tab:brown")
    for ax, name in zip(axes[0], names, strict=True):
        members = groups[name]
        gens, lo, hi = seed_band(members)
        if gens:
            ax.fill_between(gens, lo, hi, color="tab:blue", alpha=0.18, label="seed range")
        for run in members:
            done = "" if run.stop else f", running ({run.generations} gen.)"
            ax.errorbar(
                run.generation,
                run.validated,
                yerr=run.validated_se,
                fmt=".-",
                lw=1,
                ms=3,
                capsize=1.5,
                label=f"seed {run.seed}{done}",
            )
        for k, (spec, ref) in enumerate((references or {}).items()):
            col = ref_colors[k % len(ref_colors)]
            ax.axhline(ref["value"], color=col, ls="--", lw=1, label=spec)
            ax.axhspan(ref["value"] - ref["se"], ref["value"] + ref["se"], color=col, alpha=0.1)
        cfg = members[0].config
        ax.set_title(f"{name}\n{cfg['family']}, {cfg['start']} start", fontsize=9)
        ax.set_xlabel("generation")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("validated fitness (reward per step)")
    if ylim is not None:
        axes[0][0].set_ylim(*ylim)
    fig.tight_layout()
    return save_figure(fig, path)


def runs_table(groups: Mapping[str, Sequence[RunCurve]]) -> str:
    """A markdown row per run: generations, best and last validated fitness, stop.

    The stop column is the stopping reason up to its parenthesis (``converged`` or ``not
    converged: max_generations=40 reached``), ``running`` for a run still going.
    """
    head = ("registration", "seed", "generations", "best validated ± se (gen.)")
    head += ("last validated ± se", "stop")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, members in groups.items():
        for run in members:
            if run.validated:
                i = max(range(len(run.validated)), key=run.validated.__getitem__)
                best = f"{run.validated[i]:.3f} ± {run.validated_se[i]:.3f} ({run.generation[i]})"
                last = f"{run.validated[-1]:.3f} ± {run.validated_se[-1]:.3f}"
            else:
                best = last = "–"
            lines.append(
                f"| {name} | {run.seed} | {run.generations} | {best} | {last} | "
                f"{run.stop.split(' (')[0] if run.stop else 'running'} |"
            )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m agents.es.curves``."""
    p = argparse.ArgumentParser(
        prog="python -m agents.es.curves", description=__doc__.splitlines()[0]
    )
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="ES run folders")
    p.add_argument("--out", required=True, help="the figure (PNG); FIG.json is written beside it")
    p.add_argument(
        "--reference",
        action="append",
        default=[],
        metavar="SPEC",
        help="a policy scored on the runs' validation seeds and drawn across the panels "
        "(repeatable; e.g. baseline:linear:g=0.1)",
    )
    p.add_argument("--workers", type=int, default=1, help="processes for --reference (1)")
    p.add_argument(
        "--ylim", nargs=2, type=float, metavar=("LO", "HI"), help="the y range of the panels"
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring)."""
    args = build_parser().parse_args(argv)
    try:
        runs = [read_run(p) for p in args.runs]
        groups = group_runs(runs)
        refs = validation_references(runs, args.reference, workers=args.workers)
    except ValueError as exc:
        print(f"agents.es.curves: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    plot_curves(out, groups, refs, ylim=tuple(args.ylim) if args.ylim else None)
    data = {
        "runs": [
            {
                "path": str(r.path),
                "group": r.group,
                "seed": r.seed,
                "generations": r.generations,
                "stop": r.stop,
                "generation": r.generation,
                "validated": r.validated,
                "validated_se": r.validated_se,
            }
            for members in groups.values()
            for r in members
        ],
        "references": refs,
        "validation_seeds": list(runs[0].config.get("validation_seeds") or []),
    }
    write_atomic(
        out.with_suffix(".json"), json.dumps(json_safe(data), indent=1, allow_nan=False) + "\n"
    )
    print(runs_table(groups))
    for spec, ref in refs.items():
        print(
            f"reference {spec}: {ref['value']:.4f} ± {ref['se']:.4f} "
            f"(unstable runs: {ref['unstable']})"
        )
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
