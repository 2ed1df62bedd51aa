"""The baseline evaluation: config validation and a seconds-long end-to-end run."""

import csv
from pathlib import Path

import pytest

from baselines import evaluate
from flockenv.sim import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_every_eval_yaml_loads():
    for path in sorted((ROOT / "configs" / "eval").glob("*.yaml")):
        cfg = evaluate.load_config(path)
        assert cfg.controllers and cfg.workers <= 2


def test_bad_eval_config_names_the_key():
    with pytest.raises(ConfigError, match="wrkers"):
        evaluate.load_config(ROOT / "tests/configs/eval/quick.yaml", ["wrkers=2"])
    with pytest.raises(ConfigError, match="min_step"):
        evaluate.load_config(ROOT / "tests/configs/eval/quick.yaml", ["episode.min_step=3"])
    with pytest.raises(ConfigError, match="controller"):
        evaluate.load_config(ROOT / "tests/configs/eval/quick.yaml", ["controllers=[{name: pid}]"])
    with pytest.raises(ConfigError, match="T"):
        evaluate.load_config(ROOT / "tests/configs/eval/quick.yaml", ["env.T=-1"])


def test_episode_and_warm_start_lengths():
    cfg = evaluate.load_config(ROOT / "configs/eval/baselines.yaml")
    assert cfg.episode.steps(27) == 50_000 and cfg.episode.steps(4096) == 3000
    assert cfg.thermalize.target({"name": "linear", "g": 0.01}) == pytest.approx(150.0)
    env = cfg.env_config(8, {"name": "linear", "g": 1e-3}, 0, 10)
    assert env.warm_start == "linear" and env.warm_start_steps == 19531  # capped at 1e7 / 512
    assert env.warm_start_g == 1e-3 and env.max_cycles == 10
    # The cap never cuts below min_time (40 time units).
    assert cfg.env_config(16, {"name": "linear", "g": 1e-3}, 0, 10).warm_start_steps == 4000
    assert cfg.env_config(3, {"name": "linear", "g": 1e-3}, 0, 10).warm_start_steps == 150_000


def test_quick_evaluation_end_to_end(tmp_path):
    out = tmp_path / "eval"
    rc = evaluate.main(
        [
            str(ROOT / "tests/configs/eval/quick.yaml"),
            f"output={out}",
            "--quiet",
            f"cache_dir={tmp_path / 'cache'}",
        ]
    )
    assert rc == 0
    for name in ("baselines.md", "baselines.csv", "runs.csv", "baselines.png", "runs.jsonl"):
        assert (out / name).stat().st_size > 0
    rows = list(csv.DictReader(open(out / "baselines.csv")))
    assert len(rows) == 7 * 2
    assert {r["size"] for r in rows} == {"3^3", "6x3x3"}
    assert {"reward", "corr_term", "drift_term", "s_over_v0", "phi", "xi_over_L"} <= set(rows[0])
    text = (out / "baselines.md").read_text()
    assert "Paper's conclusion" in text and "| controller | size | N |" in text
    assert evaluate.main(["configs/eval/nope.yaml", "--quiet"]) == 2


TINY = [
    "controllers=[{name: marginal, lam: 0.1}, {name: linear, g: 0.1}]",
    "sizes=[3]",
    "episode.min_steps=20",
    "episode.max_steps=20",
]


def test_out_flag_names_the_output_folder(tmp_path, recwarn):
    out = tmp_path / "eval"
    argv = [str(ROOT / "tests/configs/eval/quick.yaml"), *TINY, f"cache_dir={tmp_path / 'c'}"]
    assert evaluate.main([*argv, "--out", str(out), "--quiet"]) == 0
    assert not [w for w in recwarn if issubclass(w.category, FutureWarning)]
    for name in ("baselines.md", "baselines.csv", "runs.csv", "baselines.png", "runs.jsonl"):
        assert (out / name).stat().st_size > 0
    # One seed: no noise estimate, so no verdict.
    text = (out / "baselines.md").read_text(encoding="utf-8")
    assert "no seed-noise estimate" in text and "YES" not in text


def test_output_flag_is_a_deprecated_alias_of_out(tmp_path):
    out = tmp_path / "old"
    argv = [str(ROOT / "tests/configs/eval/quick.yaml"), *TINY, f"cache_dir={tmp_path / 'c'}"]
    with pytest.warns(DeprecationWarning, match="--output is deprecated, use --out"):
        assert evaluate.main([*argv, "--output", str(out), "--quiet"]) == 0
    assert (out / "baselines.md").stat().st_size > 0


def test_every_public_name_is_reexported():
    from baselines.evaluate import config as eval_config
    from baselines.evaluate import report as eval_report
    from baselines.evaluate import run as eval_run

    for mod in (eval_config, eval_run, eval_report):
        for name in mod.__all__:
            assert getattr(evaluate, name) is getattr(mod, name), name
    for name in ("SizeSpec", "EvalConfig", "load_config", "run_one", "run_all", "aggregate"):
        assert name in evaluate.__all__
