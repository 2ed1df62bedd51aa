"""baselines.score: any policy on a task's protocol, beside the baselines, on the same seeds."""

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from baselines.controllers import LinearController
from baselines.policy_spec import PolicyError
from baselines.score import TASK_EVAL_CONFIGS, Leaderboard, score
from flockenv.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "tests/configs/eval/quick.yaml"
LINEAR = "tests.baselines.policy_helpers:linear"
#: Two-sided test level of the consistency checks: a false alarm in 1 run of 1000.
ALPHA = 1e-3


def test_a_user_callable_of_the_linear_law_scores_as_the_builtin_row():
    # The user's linear law g = 1 (module:callable) against the built-in linear g = 1 row.
    # Both start elsewhere on purpose: the reference is the zero law (after 300 time units
    # its N = 27 flock flies at s/v0 ~ 1.15-1.3), so the user's law is scored only after
    # its own burn-in (5 time units = 10 relaxation times 1/(2g)), the built-in after its
    # warm start under its engine twin. w_corr = 0: the reward is the drift penalty alone,
    # which the start state moves most (xi/L would only add seed noise).
    board = score(
        [LINEAR, {"policy": LINEAR, "label": "no burn-in", "burn_in_time": 0}],
        config=QUICK,
        seeds=range(12),
        sizes=[3],
        baselines=[{"name": "zero"}, {"name": "linear", "g": 1.0}],
        reference="zero",
        overrides=[
            "env.w_corr=0",
            "env.corr_every=1000",
            "episode.min_steps=200",
            "episode.max_steps=200",
            "thermalize.min_time=300",
            "thermalize.marginal_time=300",
            "thermalize.max_particle_steps=1e7",
            "thermalize.policy_time=5",
        ],
    )
    rec = {}
    for r in board.records:
        rec.setdefault(r["label"], {})[r["seed"]] = r["reward"]
    seeds = sorted(rec["linear g=1"])
    assert len(seeds) == 12 and all(
        r["burn_in_steps"] == 500 for r in board.records if r["label"] == LINEAR
    )

    def paired(label):
        d = np.array([rec[label][s] - rec["linear g=1"][s] for s in seeds])
        return d.mean(), d.std(ddof=1) / np.sqrt(len(d)), d

    t_crit = stats.t.ppf(1 - ALPHA / 2, df=len(seeds) - 1)  # 4.44 for 11 degrees of freedom
    diff, se, _ = paired(LINEAR)
    print(f"user linear - built-in linear: {diff:+.3e} +- {se:.3e} (t = {diff / se:+.2f})")
    assert abs(diff) <= t_crit * se, (diff, se)
    # Its leaderboard row is the same comparison (against the reference, zero).
    row, ref_row = board.row(LINEAR), board.row("linear g=1")
    assert row["diff"] - ref_row["diff"] == pytest.approx(diff, abs=1e-15)
    # The check has power: scored from the reference's state without a burn-in, the same
    # law loses by far more than the tolerance, on every seed.
    diff0, se0, d0 = paired("no burn-in")
    print(f"no burn-in - built-in linear: {diff0:+.3e} +- {se0:.3e}")
    assert diff0 < -10 * t_crit * se and np.all(d0 < 0)


def test_score_a_python_function_and_its_table(tmp_path):
    def mine(obs):
        return LinearController(g=1.0)(obs)

    board = score(
        mine,
        config=QUICK,
        seeds=[0, 1],
        sizes=[3, [6, 3, 3]],
        baselines=[{"name": "linear", "g": 1.0}, {"name": "zero"}],
        overrides=["episode.min_steps=30", "episode.max_steps=30", "thermalize.policy_time=0.2"],
        label="my law",
        output=tmp_path / "out",
    )
    assert isinstance(board, Leaderboard)
    assert board.config.reference == "linear g=1"  # the first baseline: the config's is absent
    assert [r["rank"] for r in board.rows] == [1, 2, 3]
    assert sorted(r["label"] for r in board.rows) == ["linear g=1", "my law", "zero"]
    row = board.row("my law")
    assert row["kind"] == "object" and row["burn_in_time"] == pytest.approx(0.2)
    assert set(row["sizes"]) == {"3^3", "6x3x3"} and row["pairs"] == 4
    assert np.isfinite(row["se_paired"]) and np.isfinite(row["reward_se"])
    ref = board.row("linear g=1")
    assert ref["is_reference"] and ref["diff"] == 0.0
    assert row["diff"] == pytest.approx(row["reward"] - ref["reward"])
    text = str(board)
    assert text.startswith("## Leaderboard") and "| my law | object |" in text
    assert "| 3^3 | 6x3x3 | - linear g=1 | burn-in |" in text
    assert len([r for r in board.records if r["label"] == "my law"]) == 4
    assert (tmp_path / "out" / "baselines.md").read_text().count("my law") >= 2
    with pytest.raises(KeyError, match="not on the leaderboard"):
        board.row("nobody")


def test_the_docstring_example_law_is_the_linear_law_on_flock_v2():
    from flockenv import flock_v2

    def ctrl(obs):  # the example of score's docstring
        return 0.02 * obs[:, 1:2] * (1.0 - obs[:, 0:1])

    env = flock_v2.parallel_env(L=3)
    obs = np.random.default_rng(0).uniform(0.5, 1.5, (27, 2))
    law = LinearController(g=0.1, v0=env.config.v0)
    np.testing.assert_allclose(ctrl(obs), law(obs), rtol=1e-12)


def test_the_docstring_example_runs_on_a_short_flock_v2_protocol():
    def ctrl(obs):
        return 0.02 * obs[:, 1:2] * (1.0 - obs[:, 0:1])

    board = score(
        ctrl,
        "flock_v2",
        seeds=[0, 1],
        sizes=[3],
        baselines=[{"name": "marginal", "lam": 0.01}],
        overrides=[
            "episode.max_steps=20",
            "thermalize.marginal_time=2",
            "thermalize.min_time=1",
            "thermalize.policy_time=1",
        ],
    )
    rec = next(r for r in board.records if r["label"] == "ctrl")
    assert rec["substeps"] == 10 and rec["burn_in_steps"] == 10 and rec["steps"] == 20
    assert rec["start"] == "marginal lam=0.01" and rec["therm_time"] == pytest.approx(2.0)
    assert np.isfinite(board.row("ctrl")["se_paired"])


def test_score_errors_name_the_argument():
    with pytest.raises(ConfigError, match=r"task='flock_v9': must be one of"):
        score(LINEAR, "flock_v9")
    with pytest.raises(ConfigError, match=r"task='flock_v1' but .*quick.yaml evaluates"):
        score(LINEAR, "flock_v1", config=QUICK)
    with pytest.raises(ConfigError, match=r"label, env and burn_in_time apply to one policy"):
        score([LINEAR, LINEAR], config=QUICK, label="x")
    with pytest.raises(ConfigError, match=r"policies\[0\]: policy 'nope'"):
        score("nope", config=QUICK)
    with pytest.raises(PolicyError, match=r"cannot be sent to worker processes"):
        score(lambda obs: obs[:, :1] * 0, config=QUICK, sizes=[3], seeds=[0], workers=2)
    assert set(TASK_EVAL_CONFIGS) == {"flock_v0", "flock_v1", "flock_v2"}
    assert all(p.is_file() for p in TASK_EVAL_CONFIGS.values())
