"""The one-command experiment: config validation and an end-to-end smoke run (CLI)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agents import experiment
from flockenv.sim import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "tests" / "configs" / "experiment" / "smoke.yaml"


def test_experiment_configs_load():
    for path in sorted((ROOT / "configs" / "experiment").glob("*.yaml")):
        cfg = experiment.load_config(path)
        assert cfg.train.config and cfg.search and cfg.analyze.config
        for spec in (cfg.train, *cfg.search, cfg.analyze):
            assert (ROOT / spec.config).exists(), spec.config


def test_bad_experiment_config_names_the_key():
    with pytest.raises(ConfigError, match="trian"):
        experiment.load_config(SMOKE, ["trian={}"])
    with pytest.raises(ConfigError, match="distinct name"):
        experiment.ExperimentConfig.from_dict({"search": [{"config": "a"}, {"config": "b"}]})
    with pytest.raises(ConfigError, match=r"search\[0\].*confg"):
        experiment.ExperimentConfig.from_dict({"search": [{"name": "p", "confg": "a"}]})
    assert experiment.main([str(SMOKE), "--stages", "train,bogus"]) == 2


def test_experiment_smoke_end_to_end(tmp_path):
    out = tmp_path / "exp"
    env = {
        **os.environ,
        "NUMBA_NUM_THREADS": "1",
        "FLOCKENV_CACHE": str(tmp_path / "cache"),  # warm starts of the smoke sizes
    }
    cmd = [sys.executable, "-m", "flockenv", "experiment", str(SMOKE), f"output={out}", "--quiet"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((out / "analysis" / "analysis.json").read_text())
    kinds = sorted(c["kind"] for c in result["controllers"])
    assert kinds == ["law", "ppo"]
    for c in result["controllers"]:
        for key in ("marginality_index", "slope_at_v0", "cubic_coefficient", "asymmetry"):
            assert key in c
        assert c["best_model"] in ("linear", "quartic", "marginal")
    assert (out / "train" / "model.zip").exists()
    assert (out / "search" / "poly" / "best_law.json").exists()
    assert (out / "analysis" / "force.png").stat().st_size > 0
    log = json.loads((out / "experiment.json").read_text())
    assert {"train", "search:poly", "analyze"} <= set(log["stages"])
    # A rerun resumes: training and search are finished and return at once.
    stamps = [
        (out / p).stat().st_mtime_ns for p in ("train/model.zip", "search/poly/best_law.json")
    ]
    proc = subprocess.run(
        [*cmd, "--stages", "train,search"], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    again = [(out / p).stat().st_mtime_ns for p in ("train/model.zip", "search/poly/best_law.json")]
    assert again == stamps


def _experiment_yaml(tmp_path, search_overrides=(), train_overrides=()):
    cfg = {
        "output": str(tmp_path / "exp"),
        "train": {"config": "configs/train/smoke.yaml", "overrides": list(train_overrides)},
        "search": [
            {
                "name": "poly",
                "config": "configs/search/smoke.yaml",
                "overrides": list(search_overrides),
            }
        ],
        "analyze": {"config": "tests/configs/analyze/smoke.yaml"},
    }
    path = tmp_path / "experiment.yaml"
    path.write_text(json.dumps(cfg))  # JSON is YAML
    return path


def test_stage_config_error_exits_1_naming_the_stage(tmp_path, capsys):
    path = _experiment_yaml(tmp_path, search_overrides=["bogus=1"])
    assert experiment.main([str(path), "--stages", "search", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "search:poly" in err and "bogus" in err
    path = _experiment_yaml(tmp_path, train_overrides=["ppo.n_step=3"])
    assert experiment.main([str(path), "--stages", "train", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "'train'" in err and "n_step" in err


def test_search_stage_calls_run_search_in_process(tmp_path, monkeypatch, capsys):
    """The stage runs agents.search.run_search (not its CLI) and writes what it writes."""
    from agents import search as sl

    def no_cli(argv=None):
        raise AssertionError("experiment must not call agents.search.main")

    monkeypatch.setattr(sl, "main", no_cli)
    snap = f"env.snapshot_dir={tmp_path / 'snapshots'}"
    path = _experiment_yaml(tmp_path, search_overrides=[snap])
    experiment.run(experiment.load_config(path), stages=["search"], quiet=False)
    sdir = tmp_path / "exp" / "search" / "poly"
    assert "best law" in capsys.readouterr().out  # the search's report, as the CLI prints it
    experiment.run(experiment.load_config(path), stages=["search"], quiet=True)  # finished
    quiet = capsys.readouterr().out.strip().splitlines()
    assert len(quiet) == 1 and quiet[0].startswith("experiment: search:poly done in")
    log = json.loads((tmp_path / "exp" / "experiment.json").read_text())
    assert set(log["stages"]) == {"search:poly"} and "flockenv" in log["code_version"]
    direct = sl.run_search(
        sl.load_config(ROOT / "configs/search/smoke.yaml", [snap, f"output={tmp_path / 'd'}"]),
        progress=False,
    )
    got = json.loads((sdir / "summary.json").read_text())
    assert got["best"]["params"] == direct["best"]["params"]
    assert got["final"]["results"] == direct["final"]["results"]
