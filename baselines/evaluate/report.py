"""What an evaluation reports: tables, the paper's check, the markdown report and the plot.

From the run records of :func:`baselines.evaluate.run.run_all`:

* :func:`aggregate` -- the controller x size table (means over seeds, ``*_sd``: seed
  standard deviations);
* :func:`summarize` -- per controller, the means over sizes, ranked by reward, with the
  seed noise of the reward (``reward_se``; NaN when a size has fewer than 2 seeds);
* :func:`reference_checks` -- the reference controller (marginal) against every linear
  one, with the seed noise of the difference both unpaired and paired by seed (every
  controller runs the same seeds, i.e. the same noise streams); :func:`weight_window` --
  the ``w_drift`` range over which it wins;
* :func:`leaderboard` -- every controller and policy: reward with its seed noise, per
  size, and the difference against the reference on the same seeds, paired by seed;
* :func:`markdown_report`, :func:`plot` and :func:`write_reports`, which writes to the
  config's ``output`` folder:

  - ``baselines.md``: the size-averaged ranking, the leaderboard, the check "marginal
    beats linear at every g" (no verdict without a seed-noise estimate), the per-size
    tables and the
    controller x N table (mean reward and its components, ``s/v0``, ``Phi``, ``xi/L``)
    with equilibration flags;
  - ``baselines.csv``: the controller x N table (means and seed standard deviations);
  - ``runs.csv``: one row per (controller, N, seed) run;
  - ``baselines.png``: ``xi/L`` vs ``L``, ``s/v0`` vs ``N``, drift penalty vs ``N`` and
    reward vs ``N``.

Every file is replaced atomically (:func:`flockenv.io.write_atomic`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.controllers import controller_label
from baselines.evaluate.config import EvalConfig
from flockenv.env.config import FlockEnvConfig, with_task
from flockenv.env.rewards import reward_formula
from flockenv.io import save_figure, write_atomic

#: Columns of the controller x size table averaged over seeds (each with a ``*_sd``).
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

#: Columns of the per-controller summary (means over sizes).
SUMMARY_KEYS = ("reward", "corr_term", "drift_term", "drift_penalty", "s_over_v0", "xi_over_L")


# --------------------------------------------------------------------------- tables
def aggregate(
    records: Sequence[Mapping[str, Any]],
    size_order: Sequence[str] | None = None,
    label_order: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """Controller x size table: means over seeds (``*_sd``: seed standard deviation).

    Rows follow ``label_order`` (controller labels; default: their order of appearance
    in ``records``) and ``size_order`` (size labels; default: increasing ``N``). A cell
    with one seed has ``*_sd = 0.0`` (no estimate; its ``seeds`` column says 1).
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
        if "burn_in_time" in rs[0]:  # a policy's runs (baselines.evaluate.run.run_policy)
            row["kind"] = rs[0]["kind"]
            row["burn_in_time"] = float(np.mean([r["burn_in_time"] for r in rs]))
            row["burn_in_capped"] = any(r["burn_in_capped"] for r in rs)
        rows.append(row)
    labels = list(label_order) if label_order is not None else []
    labels += [r["label"] for r in records]
    order = {lab: k for k, lab in enumerate(dict.fromkeys(labels))}
    if size_order is None:
        size_order = [r["size"] for r in sorted(rows, key=lambda r: (r["N"], r["L"]))]
    sizes = {lab: k for k, lab in enumerate(dict.fromkeys(size_order))}
    return sorted(rows, key=lambda r: (order[r["label"]], sizes.get(r["size"], len(sizes))))


def summarize(rows: Sequence[Mapping[str, Any]], labels: Sequence[str]) -> list[dict[str, Any]]:
    """Per controller: means over sizes of the table columns, ranked by reward.

    ``reward_se`` is the seed noise of the size-averaged reward (sizes independent:
    ``sqrt(sum sd^2 / seeds) / n_sizes``); it is NaN, and ``noise_estimate`` False, when
    some size has fewer than 2 seeds (no standard deviation to estimate it from).
    """
    out = []
    for label in labels:
        rs = [r for r in rows if r["label"] == label]
        if not rs:
            continue
        item = {"label": label, "controller": rs[0]["controller"], "param": rs[0]["param"]}
        for key in SUMMARY_KEYS:
            item[key] = float(np.mean([r[key] for r in rs]))
        item["noise_estimate"] = all(r["seeds"] >= 2 for r in rs)
        item["reward_se"] = (
            float(math.sqrt(sum(r["reward_sd"] ** 2 / r["seeds"] for r in rs)) / len(rs))
            if item["noise_estimate"]
            else math.nan
        )
        out.append(item)
    ranked = sorted(out, key=lambda x: -x["reward"])
    for k, item in enumerate(ranked, 1):
        item["rank"] = k
    return out


def _find(summary: Sequence[Mapping[str, Any]], reference: str) -> Mapping[str, Any] | None:
    return next(
        (s for s in summary if s["label"] == reference or s["controller"] == reference), None
    )


def _paired_se(records: Sequence[Mapping[str, Any]], ref: str, other: str) -> tuple[float, int]:
    """Seed noise of the size-averaged reward difference ``ref - other``, paired by seed.

    Each seed fixes the noise stream and the warm start's seed for every controller
    (common random numbers), so the two rewards of one seed are correlated and the
    per-seed difference ``d = r_ref - r_other`` is less noisy than either. With ``n_z``
    seeds at size ``z``: ``se = sqrt(sum_z Var(d_z) / n_z) / n_sizes``. NaN (and 0
    pairs) unless both controllers ran the same seeds, at least 2 per size, at the
    same sizes.
    """
    by: dict[tuple[str, str], dict[int, float]] = {}
    for r in records:
        if r["label"] in (ref, other):
            by.setdefault((r["label"], r["size"]), {})[int(r["seed"])] = float(r["reward"])
    sizes = sorted({z for _, z in by})
    terms, pairs = [], 0
    for z in sizes:
        a, b = by.get((ref, z), {}), by.get((other, z), {})
        if set(a) != set(b) or len(a) < 2:
            return math.nan, 0
        d = np.array([a[k] - b[k] for k in sorted(a)])
        terms.append(float(np.var(d, ddof=1)) / len(d))
        pairs += len(d)
    if not terms:
        return math.nan, 0
    return float(math.sqrt(sum(terms)) / len(terms)), pairs


def paired_se(records: Sequence[Mapping[str, Any]], ref: str, other: str) -> tuple[float, int]:
    """Public name of :func:`_paired_se` (``(se, pairs)`` of ``ref - other``, paired by seed)."""
    return _paired_se(records, ref, other)


def reference_checks(
    summary: Sequence[Mapping[str, Any]],
    reference: str,
    records: Sequence[Mapping[str, Any]] = (),
) -> list[dict[str, Any]]:
    """``reference`` (a controller name or label) vs every linear controller.

    Each check: ``diff`` (reference minus other, size-averaged reward), ``se`` (its seed
    noise with the two controllers' seed noises independent; NaN without an estimate),
    ``se_paired`` and ``pairs`` (the seed noise paired by seed from the run
    ``records``, :func:`_paired_se`; NaN and 0 without records or matched seeds),
    ``noise_estimate`` and ``wins`` (``diff > 0``).
    """
    ref = _find(summary, reference)
    if ref is None:
        return []
    checks = []
    for s in summary:
        if s["controller"] != "linear":
            continue
        diff = ref["reward"] - s["reward"]
        se = math.hypot(ref["reward_se"], s["reward_se"])
        se_paired, pairs = _paired_se(records, ref["label"], s["label"])
        checks.append(
            {
                "reference": ref["label"],
                "other": s["label"],
                "diff": diff,
                "se": se,
                "se_paired": se_paired,
                "pairs": pairs,
                "noise_estimate": math.isfinite(se),
                "wins": diff > 0,
            }
        )
    return checks


def leaderboard(
    records: Sequence[Mapping[str, Any]],
    rows: Sequence[Mapping[str, Any]],
    summary: Sequence[Mapping[str, Any]],
    reference: str,
) -> list[dict[str, Any]]:
    """Every controller and policy, best first, against the reference on the same seeds.

    Each entry: ``rank, label, kind`` (``"built-in"`` or the policy's kind),
    ``is_reference``, ``reward``
    and ``reward_se`` (:func:`summarize`), ``sizes`` (per size label: ``(reward, se)``
    with ``se = sd / sqrt(seeds)``, NaN for one seed), ``diff`` (``reward`` minus the
    reference's), ``se_paired`` and ``pairs`` (the seed noise of ``diff`` paired by seed,
    :func:`_paired_se`: ``sqrt(sum_z Var(d_z) / n_z) / n_sizes`` with ``d`` the per-seed
    differences; NaN without matched seeds), ``burn_in_time`` (a policy's mean burn-in,
    time units; NaN for a built-in law, which thermalises under its engine twin),
    ``runs`` and ``unstable_runs`` (its episodes, and those that ended on an instability).

    Order: the controllers whose every run stayed stable first, by reward; then those with
    an unstable run, by reward. Why: an unstable run is scored by the reward of the steps
    it ran, which can beat a law that survives the whole episode's drift (a learned law
    that ran away within tens of time units scored +0.51 against a marginal-like law's
    +0.41 on flock_v1), so its reward is not comparable with a stable run's.
    """
    ref = _find(summary, reference)
    runs: dict[str, int] = {}
    unstable: dict[str, int] = {}
    for r in records:
        runs[r["label"]] = runs.get(r["label"], 0) + 1
        unstable[r["label"]] = unstable.get(r["label"], 0) + int(bool(r.get("terminated")))
    out = []
    for s in sorted(summary, key=lambda x: (unstable.get(x["label"], 0) > 0, -x["reward"])):
        cells = [r for r in rows if r["label"] == s["label"]]
        item: dict[str, Any] = {
            "label": s["label"],
            "kind": cells[0].get("kind", "built-in") if cells else "built-in",
            "reward": s["reward"],
            "reward_se": s["reward_se"],
            "sizes": {
                r["size"]: (
                    r["reward"],
                    r["reward_sd"] / math.sqrt(r["seeds"]) if r["seeds"] > 1 else math.nan,
                )
                for r in cells
            },
            "diff": math.nan,
            "se_paired": math.nan,
            "pairs": 0,
            "burn_in_time": (
                float(np.mean([r["burn_in_time"] for r in cells]))
                if cells and "burn_in_time" in cells[0]
                else math.nan
            ),
        }
        item["runs"] = runs.get(s["label"], 0)
        item["unstable_runs"] = unstable.get(s["label"], 0)
        item["is_reference"] = ref is not None and s["label"] == ref["label"]
        if ref is not None:
            item["diff"] = s["reward"] - ref["reward"]
            if not item["is_reference"]:
                item["se_paired"], item["pairs"] = _paired_se(records, ref["label"], s["label"])
        out.append(item)
    for k, item in enumerate(out, 1):
        item["rank"] = k
    return out


def weight_window(
    summary: Sequence[Mapping[str, Any]], reference: str, w_corr: float
) -> tuple[float, float]:
    """Range of ``w_drift`` over which ``reference`` beats every linear controller.

    The size-averaged reward is linear in the weights, ``R = w_corr c - w_drift pen``
    (with the measured correlation term ``c`` -- ``xi/L`` or ``xi/xi_ref``, the mean
    ``corr_term`` divided by the weight it was run with -- and penalty, which do not depend
    on the weights), so the window follows from the components without rerunning.
    ``(nan, nan)`` if empty.
    """
    ref = _find(summary, reference)
    lo, hi = 0.0, math.inf
    if ref is None:
        return math.nan, math.nan
    for s in summary:
        if s["controller"] != "linear":
            continue
        d_corr = ref["corr_term"] - s["corr_term"]  # already weighted by w_corr
        d_pen = ref["drift_penalty"] - s["drift_penalty"]
        # wins iff d_corr - w d_pen > 0
        if d_pen > 0:
            hi = min(hi, d_corr / d_pen)
        elif d_pen < 0:
            lo = max(lo, d_corr / d_pen)
        elif d_corr <= 0:
            return math.nan, math.nan
    return (lo, hi) if lo < hi else (math.nan, math.nan)


# ------------------------------------------------------------------------- markdown
def _fmt(x: float, digits: int = 4) -> str:
    if not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    if abs(x) < 10 ** (-digits + 1) or abs(x) >= 1e4:
        return f"{x:.2e}"
    return f"{x:.{digits}f}"


def _header(cfg: EvalConfig, env: FlockEnvConfig, wall: float) -> list[str]:
    return [
        f"# Baseline speed controllers on {cfg.task}",
        "",
        f"Reward per step: `{reward_formula(env)}`"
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
    ] + _policy_header(cfg)


def _policy_header(cfg: EvalConfig) -> list[str]:
    if not cfg.policies:
        return []
    burns = sorted(
        {p.burn_in_time if p.burn_in_time is not None else cfg.thermalize.policy_target()
         for p in cfg.policies}
    )  # fmt: skip
    return [
        "Policies ("
        + ", ".join(f"{p.label}: {p.kind}" for p in cfg.policies)
        + f") start from the warm start of the reference ({cfg.reference}), then burn in "
        f"under themselves for {', '.join(f'{b:g}' for b in burns)} time units (capped at "
        f"{cfg.thermalize.max_particle_steps:.3g} particle-steps, never below "
        f"{cfg.thermalize.min_time:g}) before the measured episode.",
    ]


def _pm(x: float, se: float, digits: int = 4) -> str:
    return _fmt(x, digits) + (f" ± {_fmt(se, digits)}" if math.isfinite(se) else "")


def leaderboard_markdown(
    board: Sequence[Mapping[str, Any]], sizes: Sequence[str], reference: str
) -> list[str]:
    """The leaderboard (:func:`leaderboard`) as markdown lines."""
    ref = next((b["label"] for b in board if b.get("is_reference")), reference)
    lines = [
        "",
        "## Leaderboard",
        "",
        "Reward: mean over sizes of the mean over seeds ± its seed noise; per size ± the "
        f"standard error over seeds; `- {ref}`: the difference from the reference on the "
        "same seeds ± its seed noise paired by seed. Built-in laws start after a warm start "
        "under their engine twin; policies from the reference's warm start, then a burn-in "
        "under themselves (`burn-in`, time units). A controller with an `unstable` run (a "
        "runaway speed ended it; it is scored on the steps it ran) ranks below every stable "
        "one.",
        "",
        "| rank | controller | kind | reward | "
        + " | ".join(sizes)
        + f" | - {ref} | burn-in | unstable |",
        "|---:|---|---|---:|" + "---:|" * len(sizes) + "---:|---:|---:|",
    ]
    for b in board:
        cells = [_pm(*b["sizes"][z]) if z in b["sizes"] else "" for z in sizes]
        if b.get("is_reference"):
            diff = "(reference)"
        elif math.isfinite(b["diff"]):
            diff = f"{b['diff']:+.4f}" + (
                f" ± {b['se_paired']:.4f}" if math.isfinite(b["se_paired"]) else ""
            )
        else:
            diff = "n/a"
        burn = f"{b['burn_in_time']:g}" if math.isfinite(b["burn_in_time"]) else ""
        bad = b.get("unstable_runs", 0)
        unstable = f"{bad} of {b.get('runs', 0)} runs" if bad else ""
        lines.append(
            f"| {b['rank']} | {b['label']} | {b['kind']} | {_pm(b['reward'], b['reward_se'])} | "
            + " | ".join(cells)
            + f" | {diff} | {burn} | {unstable} |"
        )
    return lines


def _ranking(summary: Sequence[Mapping[str, Any]]) -> list[str]:
    lines = [
        "",
        "## Ranking (mean over sizes of the mean over seeds)",
        "",
        "| rank | controller | reward | ± (seeds) | corr term | drift term | s/v0 | xi/L |",
        "|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for s in sorted(summary, key=lambda x: x["rank"]):
        lines.append(
            f"| {s['rank']} | {s['label']} | {_fmt(s['reward'])} | {_fmt(s['reward_se'], 2)} | "
            f"{_fmt(s['corr_term'])} | {_fmt(s['drift_term'])} | {s['s_over_v0']:.4f} | "
            f"{s['xi_over_L']:.4f} |"
        )
    return lines


def _conclusion(
    summary: Sequence[Mapping[str, Any]],
    checks: Sequence[Mapping[str, Any]],
    reference: str,
    env: FlockEnvConfig,
) -> list[str]:
    """The paper's check; no YES/NO verdict when the comparison has no noise estimate."""
    question = (
        f"**Paper's conclusion ({checks[0]['reference']} scores above linear control at every g): "
    )
    if all(c["noise_estimate"] for c in checks):
        verdict = f"{'YES' if all(c['wins'] for c in checks) else 'NO'}.**"
    else:
        verdict = (
            "not tested.** The comparison has no seed-noise estimate (fewer than 2 seeds "
            "for some size), so the differences below are point estimates only; rerun with "
            "at least 2 seeds per size for a verdict."
        )
    lines = ["", question + verdict, ""]
    lo, hi = weight_window(summary, reference, env.w_corr)
    if math.isfinite(lo):
        lines += [
            f"With these measurements the conclusion holds for {lo:.2f} < w_drift < "
            f"{hi:.3g} (w_corr = {env.w_corr:g}; the default is {env.w_drift:g}).",
            "",
        ]
    else:
        lines += ["No w_drift makes it hold with these measurements.", ""]
    for c in checks:
        if c["noise_estimate"]:
            z = c["diff"] / c["se"] if c["se"] > 0 else math.inf
            paired = ""
            if math.isfinite(c.get("se_paired", math.nan)):
                zp = c["diff"] / c["se_paired"] if c["se_paired"] > 0 else math.inf
                paired = f"; paired by seed ± {c['se_paired']:.4f}, {zp:.1f} sigma"
            lines.append(
                f"- vs {c['other']}: {c['diff']:+.4f} (seed noise ± {c['se']:.4f}, {z:.1f} sigma"
                f"{paired}) {'win' if c['wins'] else 'LOSS'}"
            )
        else:
            lines.append(
                f"- vs {c['other']}: {c['diff']:+.4f} (no seed-noise estimate) "
                f"{'above' if c['wins'] else 'below'}"
            )
    return lines


def _by_size(rows: Sequence[Mapping[str, Any]], summary: Sequence[Mapping[str, Any]]) -> list[str]:
    lines: list[str] = []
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
    return lines


def _controller_by_n(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    lines = [
        "",
        "## Controller x N",
        "",
        "| controller | size | N | steps | reward | corr term | drift term | s/v0 | std(s)/v0 "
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
        "averages eq. (17) over the refreshes (an episode without one scores the value in force "
        "since the reset). Mean neighbour count at the end of the episodes: "
        f"{min(nn):.1f} - {max(nn):.1f} (6 on the starting lattice; metric flocks cluster slowly).",
        "",
    ]
    return lines


def markdown_report(
    cfg: EvalConfig,
    rows: Sequence[Mapping[str, Any]],
    summary: Sequence[Mapping[str, Any]],
    checks: Sequence[Mapping[str, Any]],
    wall: float,
    board: Sequence[Mapping[str, Any]] | None = None,
) -> str:
    """The markdown report (ranking, leaderboard, check, per-size tables, flags)."""
    env = FlockEnvConfig.from_dict(with_task(cfg.task, {**cfg.env, **cfg.sizes[0].env_kwargs()}))
    lines = _header(cfg, env, wall) + _ranking(summary)
    if board is not None:
        lines += leaderboard_markdown(board, [z.label for z in cfg.sizes], cfg.reference)
    if checks:
        lines += _conclusion(summary, checks, cfg.reference, env)
    lines += _by_size(rows, summary) + _controller_by_n(rows)
    return "\n".join(lines)


# ----------------------------------------------------------------------------- plot
def plot(
    rows: Sequence[Mapping[str, Any]], labels: Sequence[str], path: Path, task: str = "flock_v0"
) -> None:
    """Four panels: xi/L vs L, s/v0 vs N, drift penalty vs N, reward vs N (PNG at ``path``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    panels = [
        ("L", "xi_over_L", "xi / L", False),
        ("N", "s_over_v0", "s / v0", True),
        ("N", "drift_penalty", "drift penalty", True),
        ("N", "reward", "mean reward", True),
    ]
    styles = {"marginal": "-o", "linear": "--s"}
    for ax, (x, y, ylabel, logx) in zip(axes.flat, panels, strict=True):
        for label in labels:
            rs = sorted((r for r in rows if r["label"] == label), key=lambda r: (r[x], r["N"]))
            if not rs:
                continue
            ax.errorbar(
                [r[x] for r in rs],
                [r[y] for r in rs],
                yerr=[r[y + "_sd"] for r in rs],
                fmt=styles.get(rs[0]["controller"], ":^"),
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
        f"Baseline speed controllers on {task} (L = longest box side; error bars: seed std)"
    )
    fig.tight_layout()
    save_figure(fig, path)


# ---------------------------------------------------------------------------- files
def _csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    # Columns: the first row's, then any a later row adds (a policy's burn-in); a row
    # without a column leaves it empty.
    names = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=names, restval="")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def write_reports(
    cfg: EvalConfig, records: Sequence[Mapping[str, Any]], wall: float
) -> dict[str, Path]:
    """Write ``baselines.md``, ``baselines.csv``, ``runs.csv`` and ``baselines.png``.

    Tables follow the config's controller and size order, whatever the order of
    ``records``.
    """
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    labels = [controller_label(s) for s in cfg.controllers] + [p.label for p in cfg.policies]
    rows = aggregate(records, [z.label for z in cfg.sizes], labels)
    summary = summarize(rows, labels)
    checks = reference_checks(summary, cfg.reference, records)
    board = leaderboard(records, rows, summary, cfg.reference)
    paths = {
        "csv": out / "baselines.csv",
        "runs": out / "runs.csv",
        "md": out / "baselines.md",
        "png": out / "baselines.png",
    }
    write_atomic(paths["csv"], _csv_text(rows))
    runs = sorted(records, key=lambda r: (labels.index(r["label"]), r["N"], r["size"], r["seed"]))
    write_atomic(paths["runs"], _csv_text(runs))
    write_atomic(paths["md"], markdown_report(cfg, rows, summary, checks, wall, board))
    plot(rows, labels, paths["png"], cfg.task)
    return paths


__all__ = [
    "paired_se",
    "SUMMARY_KEYS",
    "TABLE_KEYS",
    "aggregate",
    "leaderboard",
    "leaderboard_markdown",
    "markdown_report",
    "plot",
    "reference_checks",
    "summarize",
    "weight_window",
    "write_reports",
]
