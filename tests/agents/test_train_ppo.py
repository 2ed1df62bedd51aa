"""PPO training: config validation, seeded reproducibility, resume, outputs, and a CLI smoke run."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents import train_ppo
from agents.policies import load_policy
from flockenv.sim import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "configs" / "train" / "smoke.yaml"


def _cfg(tmp_path, name="run", extra=()):
    return train_ppo.load_config(SMOKE, [f"output={tmp_path / name}", *extra])


def test_every_train_yaml_loads():
    for path in sorted((ROOT / "configs" / "train").glob("*.yaml")):
        cfg = train_ppo.load_config(path)
        assert cfg.torch_threads == 1 and len(cfg.env_configs()) == len(cfg.sizes)


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match="total_timestep"):
        train_ppo.load_config(SMOKE, ["total_timestep=3"])
    with pytest.raises(ConfigError, match="n_step"):
        train_ppo.load_config(SMOKE, ["ppo.n_step=3"])
    with pytest.raises(ConfigError, match="seed"):  # reserved: set by the trainer
        train_ppo.load_config(SMOKE, ["ppo.seed=3"])
    with pytest.raises(ConfigError, match="T"):
        train_ppo.load_config(SMOKE, ["env.T=-1"])
    with pytest.raises(ConfigError, match="sizes"):
        train_ppo.load_config(SMOKE, ["sizes=[]"])


def _params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def test_same_seed_same_model_and_outputs(tmp_path):
    a = train_ppo.train(_cfg(tmp_path, "a"), progress=False)
    b = train_ppo.train(_cfg(tmp_path, "b"), progress=False)
    pa, pb = _params(a), _params(b)
    assert pa.keys() == pb.keys()
    for k in pa:
        np.testing.assert_array_equal(pa[k], pb[k])
    c = train_ppo.train(_cfg(tmp_path, "c", ["seed=1"]), progress=False)
    assert any(not np.array_equal(pa[k], v) for k, v in _params(c).items())

    meta = json.loads((a.parent / "run.json").read_text())
    assert meta["timesteps_done"] >= 1260 and meta["flock_sizes"] == [27, 36]
    assert meta["env"]["features"] == ["nbr_speed", "speed_diff", "alignment", "nbr_count"]
    assert meta["config"]["seed"] == 0 and "flockenv" in meta["code_version"]
    rows = list(csv.DictReader(open(a.parent / "episodes.csv")))
    assert rows and {r["N"] for r in rows} == {"27", "36"}
    assert all(r["length"] == "10" for r in rows)  # max_cycles = 10, no instability
    assert list((a.parent / "checkpoints").glob("ckpt_*.zip"))
    assert list((a.parent / "tb").rglob("events.out.tfevents*"))

    # The saved model is a policy for the analysis tools, with its env arguments.
    pol = load_policy(a.parent)
    assert pol.kind == "ppo" and pol.features == tuple(meta["env"]["features"])
    obs = np.tile(np.array([[1.0, 1.0, 1.0, 0.0, 1.0, 0.1]], dtype=np.float32), (3, 1))
    f = pol(obs)
    assert f.shape == (3, 1) and np.all(np.abs(f) <= 0.5)


def test_resume_continues_and_finished_run_is_a_noop(tmp_path):
    cfg = _cfg(tmp_path, "r", ["total_timesteps=600"])
    train_ppo.train(cfg, progress=False)
    first = json.loads((tmp_path / "r" / "run.json").read_text())["timesteps_done"]
    # Asking for more continues from the checkpoint (does not start over).
    longer = _cfg(tmp_path, "r", ["total_timesteps=1260"])
    train_ppo.train(longer, progress=False)
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["timesteps_done"] >= 1260 > first
    steps = sorted(int(p.stem.split("_")[1]) for p in (tmp_path / "r/checkpoints").glob("*.zip"))
    assert steps[0] == first
    mtime = (tmp_path / "r" / "model.zip").stat().st_mtime_ns
    train_ppo.train(longer, progress=False)  # finished: returns at once
    assert (tmp_path / "r" / "model.zip").stat().st_mtime_ns == mtime
    with pytest.raises(ConfigError, match="env.T"):
        train_ppo.train(_cfg(tmp_path, "r", ["total_timesteps=1260", "env.T=0.02"]))


def test_cli_smoke_subprocess(tmp_path):
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    out = tmp_path / "cli"
    proc = subprocess.run(
        [sys.executable, "-m", "flockenv", "train", str(SMOKE), "--out", str(out), "--quiet"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "model.zip").exists() and "agent-steps" in proc.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "flockenv", "train", str(SMOKE), "ppo.bogus=1", "--quiet"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "bogus" in bad.stderr


def test_report_reads_run_json(tmp_path):
    meta = {"timesteps_done": 1260, "wall_time": 12.4, "flock_sizes": [27, 36]}
    (tmp_path / "run.json").write_text(json.dumps(meta))
    line = train_ppo.report(tmp_path / "model.zip")
    assert line == f"wrote {tmp_path / 'model.zip'} (1260 agent-steps, 12 s; sizes N = [27, 36])"
