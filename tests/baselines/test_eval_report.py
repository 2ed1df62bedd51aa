"""The evaluation's reports, from synthetic run records (no simulation)."""

import csv
import math
from pathlib import Path

from baselines.evaluate import report as eval_report
from baselines.evaluate.config import load_config

ROOT = Path(__file__).resolve().parents[2]

#: (label, controller, param, size reward offset): marginal above both linear controllers.
CONTROLLERS = [
    ("linear g=0.01", "linear", 0.01, 0.00),
    ("linear g=0.1", "linear", 0.1, 0.02),
    ("marginal lam=0.1", "marginal", 0.1, 0.05),
]
SIZES = [("3^3", 3, 27), ("6x3x3", 6, 54)]


def record(label, controller, param, size, L, N, seed, reward):
    return {
        "label": label,
        "controller": controller,
        "param": param,
        "L": L,
        "N": N,
        "size": size,
        "seed": seed,
        "steps": 400,
        "episode_time": 4.0,
        "therm_time": 2.0,
        "therm_target": 2.0,
        "therm_capped": False,
        "reward": reward,
        "corr_term": reward + 0.01,
        "drift_term": -0.01,
        "drift_penalty": 0.01,
        "s_over_v0": 1.0,
        "s_std": 0.01,
        "phi": 0.99,
        "xi_over_L": (reward + 0.01) / 1.0,
        "n_xi": 20,
        "s_first_half": 1.0,
        "s_second_half": 1.0,
        "xi_first_half": 0.1,
        "xi_second_half": 0.1,
        "nn_mean_end": 6.0,
        "terminated": False,
    }


def records(seeds_of_size):
    out = []
    for label, name, param, offset in CONTROLLERS:
        for (size, L, N), seeds in zip(SIZES, seeds_of_size, strict=True):
            for seed in range(seeds):
                out.append(record(label, name, param, size, L, N, seed, 0.1 + offset + 1e-3 * seed))
    return out


def report(recs, cfg=None):
    cfg = cfg or load_config(ROOT / "tests/configs/eval/quick.yaml")
    labels = [c[0] for c in CONTROLLERS]
    rows = eval_report.aggregate(recs, [s[0] for s in SIZES], labels)
    summary = eval_report.summarize(rows, labels)
    checks = eval_report.reference_checks(summary, "marginal")
    return summary, checks, eval_report.markdown_report(cfg, rows, summary, checks, 1.0)


def test_one_seed_per_size_gives_no_verdict():
    summary, checks, text = report(records([1, 1]))
    assert all(math.isnan(s["reward_se"]) and not s["noise_estimate"] for s in summary)
    assert len(checks) == 2 and all(c["wins"] and not c["noise_estimate"] for c in checks)
    assert "Paper's conclusion" in text and "no seed-noise estimate" in text
    assert "YES" not in text and "inf sigma" not in text and "± 0.0000" not in text
    assert "| n/a |" in text  # the ranking's seed-noise column


def test_one_size_with_one_seed_is_enough_to_withhold_the_verdict():
    summary, checks, text = report(records([2, 1]))
    assert not any(c["noise_estimate"] for c in checks)
    assert "YES" not in text and "no seed-noise estimate" in text


def test_two_seeds_per_size_give_a_verdict_with_its_noise():
    summary, checks, text = report(records([2, 2]))
    assert all(s["noise_estimate"] and s["reward_se"] > 0 for s in summary)
    assert all(c["noise_estimate"] and c["wins"] for c in checks)
    assert "scores above linear control at every g): YES.**" in text
    assert "sigma) win" in text and "no seed-noise estimate" not in text


def test_write_reports_follows_the_config_order_and_leaves_no_temp_files(tmp_path):
    cfg = load_config(
        ROOT / "tests/configs/eval/quick.yaml",
        [
            f"output={tmp_path}",
            "controllers=[{name: linear, g: 0.01}, {name: linear, g: 0.1},"
            " {name: marginal, lam: 0.1}]",
            "sizes=[3, [6, 3, 3]]",
        ],
    )
    recs = records([2, 2])[::-1]  # completion order is not the config's order
    paths = eval_report.write_reports(cfg, recs, 1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths.values())
    rows = list(csv.DictReader(open(paths["csv"])))
    assert [(r["label"], r["size"]) for r in rows] == [
        (c[0], s[0]) for c in CONTROLLERS for s in SIZES
    ]
    runs = list(csv.DictReader(open(paths["runs"])))
    assert len(runs) == len(recs) and runs[0]["label"] == "linear g=0.01"
    assert "YES" in paths["md"].read_text(encoding="utf-8")
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _paired_records(shared, own_ref, own_lin, seeds=(0, 1, 2, 3)):
    # reward = offset + shared[seed] + own[seed]: the shared part cancels in the pairs.
    out = []
    for label, name, param, off, own in (
        ("linear g=0.1", "linear", 0.1, 0.0, own_lin),
        ("marginal lam=0.1", "marginal", 0.1, 0.05, own_ref),
    ):
        for size, L, N in SIZES:
            for k in seeds:
                r = off + shared[k] + own[k]
                out.append(record(label, name, param, size, L, N, k, r))
    return out


def test_paired_seed_noise_is_the_noise_of_the_per_seed_differences():
    shared = [0.3, -0.2, 0.1, -0.4]  # a common-random-number part, large
    own_ref = [0.01, -0.02, 0.0, 0.03]
    own_lin = [0.0, 0.01, -0.01, 0.02]
    recs = _paired_records(shared, own_ref, own_lin)
    labels = ["linear g=0.1", "marginal lam=0.1"]
    rows = eval_report.aggregate(recs, [s[0] for s in SIZES], labels)
    summary = eval_report.summarize(rows, labels)
    (check,) = eval_report.reference_checks(summary, "marginal", recs)
    d = [a - b for a, b in zip(own_ref, own_lin, strict=True)]
    mean = sum(d) / 4
    var = sum((x - mean) ** 2 for x in d) / 3
    # Two sizes with the same differences: sqrt(2 var / 4) / 2.
    assert math.isclose(check["se_paired"], math.sqrt(2 * var / 4) / 2, rel_tol=1e-12)
    assert check["pairs"] == 8
    assert check["se_paired"] < check["se"] / 5  # the shared part is gone
    assert math.isclose(check["diff"], 0.05 + mean, rel_tol=1e-12)
    text = eval_report.markdown_report(
        load_config(ROOT / "tests/configs/eval/quick.yaml"), rows, summary, [check], 1.0
    )
    assert f"paired by seed ± {check['se_paired']:.4f}" in text


def test_no_paired_noise_without_matched_seeds():
    recs = _paired_records([0.0] * 4, [0.01, 0.0, 0.02, 0.0], [0.0] * 4)
    labels = ["linear g=0.1", "marginal lam=0.1"]
    # Drop one linear seed at one size: the seeds no longer match.
    recs = [r for r in recs if not (r["label"] == labels[0] and r["seed"] == 3 and r["L"] == 3)]
    rows = eval_report.aggregate(recs, [s[0] for s in SIZES], labels)
    summary = eval_report.summarize(rows, labels)
    (check,) = eval_report.reference_checks(summary, "marginal", recs)
    assert math.isnan(check["se_paired"]) and check["pairs"] == 0
    (bare,) = eval_report.reference_checks(summary, "marginal")
    assert math.isnan(bare["se_paired"])
    text = eval_report.markdown_report(
        load_config(ROOT / "tests/configs/eval/quick.yaml"), rows, summary, [check], 1.0
    )
    assert "paired" not in text


def test_a_controller_with_an_unstable_run_ranks_below_every_stable_one():
    # linear g=0.01 scores highest here, but one of its runs ended on an instability
    # (scored on the steps it ran): the leaderboard puts it last and says how many.
    recs = records([2, 2])
    for r in recs:
        if r["label"] == "linear g=0.01":
            r["reward"] += 1.0
    bad = next(r for r in recs if r["label"] == "linear g=0.01" and r["seed"] == 1)
    bad["terminated"] = True
    labels = [c[0] for c in CONTROLLERS]
    rows = eval_report.aggregate(recs, [s[0] for s in SIZES], labels)
    summary = eval_report.summarize(rows, labels)
    assert max(summary, key=lambda s: s["reward"])["label"] == "linear g=0.01"
    board = eval_report.leaderboard(recs, rows, summary, "marginal lam=0.1")
    assert [b["label"] for b in board] == ["marginal lam=0.1", "linear g=0.1", "linear g=0.01"]
    assert [b["rank"] for b in board] == [1, 2, 3]
    assert [(b["unstable_runs"], b["runs"]) for b in board] == [(0, 4), (0, 4), (1, 4)]
    text = "\n".join(eval_report.leaderboard_markdown(board, [s[0] for s in SIZES], "x"))
    row = next(line for line in text.splitlines() if "| linear g=0.01 |" in line)
    assert row.startswith("| 3 |") and row.endswith("| 1 of 4 runs |")
    # Without the unstable run the order is by reward alone.
    bad["terminated"] = False
    board = eval_report.leaderboard(recs, rows, summary, "marginal lam=0.1")
    assert board[0]["label"] == "linear g=0.01"
