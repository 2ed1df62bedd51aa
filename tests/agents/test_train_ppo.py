"""PPO training: config validation, seeded reproducibility, resume, outputs, and a CLI smoke run."""

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from agents import train
from agents.policies import load_policy
from agents.train import run as train_run
from flockenv.sim import ConfigError

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "configs" / "train" / "smoke.yaml"


def _cfg(tmp_path, name="run", extra=()):
    return train_run.load_config(SMOKE, [f"output={tmp_path / name}", *extra])


def test_every_train_yaml_loads():
    for path in sorted((ROOT / "configs" / "train").glob("*.yaml")):
        cfg = train_run.load_config(path)
        assert cfg.torch_threads == 1 and len(cfg.env_configs()) == len(cfg.sizes)


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match="total_timestep"):
        train_run.load_config(SMOKE, ["total_timestep=3"])
    with pytest.raises(ConfigError, match="n_step"):
        train_run.load_config(SMOKE, ["ppo.n_step=3"])
    with pytest.raises(ConfigError, match="seed"):  # reserved: set by the trainer
        train_run.load_config(SMOKE, ["ppo.seed=3"])
    with pytest.raises(ConfigError, match="T"):
        train_run.load_config(SMOKE, ["env.T=-1"])
    with pytest.raises(ConfigError, match="sizes"):
        train_run.load_config(SMOKE, ["sizes=[]"])


def _params(path):
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def test_same_seed_same_model_and_outputs(tmp_path):
    a = train_run.train(_cfg(tmp_path, "a"), progress=False)
    b = train_run.train(_cfg(tmp_path, "b"), progress=False)
    pa, pb = _params(a), _params(b)
    assert pa.keys() == pb.keys()
    for k in pa:
        np.testing.assert_array_equal(pa[k], pb[k])
    c = train_run.train(_cfg(tmp_path, "c", ["seed=1"]), progress=False)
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
    train_run.train(cfg, progress=False)
    first = json.loads((tmp_path / "r" / "run.json").read_text())["timesteps_done"]
    # Asking for more continues from the checkpoint (does not start over).
    longer = _cfg(tmp_path, "r", ["total_timesteps=1260"])
    train_run.train(longer, progress=False)
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["timesteps_done"] >= 1260 > first
    steps = sorted(int(p.stem.split("_")[1]) for p in (tmp_path / "r/checkpoints").glob("*.zip"))
    assert steps[0] == first
    mtime = (tmp_path / "r" / "model.zip").stat().st_mtime_ns
    train_run.train(longer, progress=False)  # finished: returns at once
    assert (tmp_path / "r" / "model.zip").stat().st_mtime_ns == mtime
    with pytest.raises(ConfigError, match="env.T"):
        train_run.train(_cfg(tmp_path, "r", ["total_timesteps=1260", "env.T=0.02"]))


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
    line = train_run.report(tmp_path / "model.zip")
    assert line == f"wrote {tmp_path / 'model.zip'} (1260 agent-steps, 12 s; sizes N = [27, 36])"


# ------------------------------------------------ ppo values (newcomer's path, item 1)
def test_ppo_numbers_are_typed_and_converted():
    # YAML 1.1 reads 3e-4 as a string; as a string or a float it reaches PPO as a float.
    for value in ("3e-4", 3e-4):
        cfg = train_run.load_config(SMOKE, {"ppo.learning_rate": value})
        assert cfg.ppo["learning_rate"] == 3e-4 and type(cfg.ppo["learning_rate"]) is float
        assert cfg.ppo_kwargs["learning_rate"] == 3e-4
    cfg = train_run.load_config(SMOKE, ["ppo.ent_coef=1e-3", "ppo.gamma=1", "ppo.n_epochs=2.0"])
    assert cfg.ppo["ent_coef"] == 1e-3 and type(cfg.ppo["ent_coef"]) is float
    assert cfg.ppo["gamma"] == 1.0 and type(cfg.ppo["gamma"]) is float
    assert cfg.ppo["n_epochs"] == 2 and type(cfg.ppo["n_epochs"]) is int
    cfg = train_run.load_config(
        SMOKE,
        {"ppo.target_kl": None, "ppo.clip_range_vf": "0.1", "ppo.policy_kwargs.log_std_init": "-1"},
    )
    assert cfg.ppo["target_kl"] is None and cfg.ppo["clip_range_vf"] == 0.1
    assert cfg.ppo_kwargs["policy_kwargs"] == {"net_arch": [8], "log_std_init": -1.0}
    assert cfg.to_dict()["ppo"]["clip_range_vf"] == 0.1  # what run.json records


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("ppo.n_steps=abc", "ppo.n_steps='abc': must be an integer > 0"),
        ("ppo.n_steps=0", "ppo.n_steps=0: must be an integer > 0"),
        ("ppo.n_steps=2.5", "ppo.n_steps=2.5: must be an integer > 0"),
        ("ppo.batch_size=1", "ppo.batch_size=1: must be an integer > 1"),
        ("ppo.learning_rate=fast", "ppo.learning_rate='fast': must be a number > 0"),
        ("ppo.learning_rate=-1e-3", "ppo.learning_rate=.*: must be a number > 0"),
        ("ppo.learning_rate=true", "ppo.learning_rate=True: must be a number > 0"),
        ("ppo.gamma=0", "ppo.gamma=0: must be a number in \\(0, 1\\]"),
        ("ppo.gae_lambda=1.5", "ppo.gae_lambda=1.5: must be a number in \\(0, 1\\]"),
        ("ppo.clip_range=inf", "ppo.clip_range='inf': must be a number > 0"),
        ("ppo.ent_coef=-0.1", "ppo.ent_coef=-0.1: must be a number >= 0"),
        ("ppo.vf_coef=[1]", "ppo.vf_coef=\\[1\\]: must be a number >= 0"),
        ("ppo.max_grad_norm=0", "ppo.max_grad_norm=0: must be a number > 0"),
        ("ppo.target_kl=none", "ppo.target_kl='none': must be a number > 0 or null"),
        ("ppo.normalize_advantage=1", "ppo.normalize_advantage=1: must be true or false"),
        ("ppo.stats_window_size=x", "ppo.stats_window_size='x': must be an integer > 0"),
        ("ppo.policy_kwargs=3", "ppo.policy_kwargs=3: must be a mapping or null"),
        (
            "ppo.policy_kwargs.net_arch=[8,a]",
            "ppo.policy_kwargs.net_arch\\[1\\]='a': must be an integer > 0",
        ),
        (
            "ppo.policy_kwargs.log_std_init=low",
            "ppo.policy_kwargs.log_std_init='low': must be a number",
        ),
    ],
)
def test_bad_ppo_value_names_key_and_type(override, message):
    with pytest.raises(ConfigError, match=f"^{message}$"):
        train_run.load_config(SMOKE, [override])


def test_bad_ppo_value_writes_nothing(tmp_path, capsys):
    out = tmp_path / "bad"
    assert train.main([str(SMOKE), "ppo.n_steps=abc", "--out", str(out), "--quiet"]) == 2
    assert "ppo.n_steps='abc': must be an integer > 0" in capsys.readouterr().err
    assert not out.exists()  # nothing written before validation


def test_string_ppo_values_train_and_corrected_rerun_is_not_refused(tmp_path):
    # ent_coef as the string YAML 1.1 makes of 1e-3: used to fail inside PPO.train().
    cfg = train_run.load_config(SMOKE, {"output": str(tmp_path / "s"), "ppo.ent_coef": "1e-3"})
    path = train_run.train(cfg, progress=False)
    meta = json.loads((path.parent / "run.json").read_text())
    assert meta["config"]["ppo"]["ent_coef"] == 1e-3 and meta["ppo"]["ent_coef"] == 1e-3
    # The same run spelt with a float: the same config, so a finished no-op.
    mtime = path.stat().st_mtime_ns
    fixed = train_run.load_config(SMOKE, {"output": str(tmp_path / "s"), "ppo.ent_coef": 1e-3})
    assert train_run.train(fixed, progress=False) == path
    assert path.stat().st_mtime_ns == mtime


def test_run_without_checkpoint_starts_over_despite_stale_run_json(tmp_path):
    # What a failed run left before validation existed: run.json with the string value,
    # a partial episodes.csv, no checkpoint.
    out = tmp_path / "stale"
    out.mkdir()
    stale = _cfg(tmp_path, "stale").to_dict()
    stale["ppo"]["ent_coef"] = "1e-3"
    (out / "run.json").write_text(json.dumps({"config": stale, "timesteps_done": 0}))
    (out / "episodes.csv").write_text("timesteps,flock\n630,0\n")
    cfg = _cfg(tmp_path, "stale", ["ppo.ent_coef=1e-3", "total_timesteps=600"])
    train_run.train(cfg, progress=False)
    meta = json.loads((out / "run.json").read_text())
    assert meta["config"]["ppo"]["ent_coef"] == 1e-3
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert rows and "N" in rows[0] and all(r["N"] in ("27", "36") for r in rows)


# ------------------------------------------- tensorboard stream (newcomer's path, item 2)
def _promised_scalars(sizes):
    """The tensorboard tags the module docstring promises (``size_N`` for each size)."""
    doc = train_run.__doc__
    section = doc[doc.index("* ``tb/``") : doc.index("**Resume.**")]
    tags = set(re.findall(r"``((?:train|time|rollout|size_N)/\w+)``", section))
    tags.discard("train/clip_range_vf")  # only with ppo.clip_range_vf
    return {t for t in tags if not t.startswith("size_N/")} | {
        t.replace("size_N", f"size_{n}") for t in tags if t.startswith("size_N/") for n in sizes
    }


def _scalars(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    # In the order they were written (file names of two runs started within one second
    # do not sort in time order).
    events: dict[str, list[tuple[float, int]]] = {}
    for path in Path(folder).glob("events.out.tfevents*"):
        acc = EventAccumulator(str(path), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            events.setdefault(tag, []).extend((e.wall_time, e.step) for e in acc.Scalars(tag))
    return {tag: [step for _, step in sorted(ev)] for tag, ev in events.items()}


def test_tensorboard_one_events_file_with_every_promised_scalar(tmp_path):
    path = train_run.train(_cfg(tmp_path, "tb"), progress=False)  # 2 chunks of 630
    assert len(list((path.parent / "checkpoints").glob("ckpt_*.zip"))) == 2
    files = list((path.parent / "tb").rglob("*"))
    assert len(files) == 1 and files[0].name.startswith("events.out.tfevents"), files
    steps = _scalars(path.parent / "tb")
    promised = _promised_scalars([27, 36])
    assert {"train/value_loss", "size_27/return", "rollout/ep_rew_mean"} <= promised
    assert set(steps) == promised  # exactly what the docstring promises
    # train/* of the last update of every chunk is there, once, at its rollout's step.
    for tag in promised:
        assert steps[tag] == [630, 1260], tag


def test_resumed_run_appends_to_the_same_tensorboard_folder(tmp_path):
    train_run.train(_cfg(tmp_path, "rs", ["total_timesteps=600"]), progress=False)
    train_run.train(_cfg(tmp_path, "rs", ["total_timesteps=1260"]), progress=False)
    tb = tmp_path / "rs" / "tb"
    assert all(p.is_file() for p in tb.iterdir()) and len(list(tb.iterdir())) == 2
    assert _scalars(tb)["train/loss"] == [630, 1260]
    train_run.train(_cfg(tmp_path, "rs", ["total_timesteps=600"]), progress=False, resume=False)
    assert len(list(tb.iterdir())) == 1 and _scalars(tb)["train/loss"] == [630]


def test_obs_norm_snapshots_standardises_with_constants_from_the_reset_states(tmp_path):
    warm = [
        "env.warm_start=marginal",
        "env.warm_start_lam=0.1",
        "env.warm_start_time=2.0",
        "env.n_snapshots=2",
        f"env.snapshot_dir={tmp_path / 'snaps'}",
    ]
    cfg = _cfg(tmp_path, "norm", ["obs_norm=snapshots", *warm])
    center, scale = train_run.observation_standardisation(cfg)
    assert center == train_run.observation_standardisation(cfg)[0]  # deterministic
    path = train_run.train(cfg, progress=False)
    meta = json.loads((path.parent / "run.json").read_text())
    assert meta["config"]["obs_norm"] == "snapshots"
    assert meta["obs_center"] == center and meta["obs_scale"] == scale
    from stable_baselines3 import PPO

    model = PPO.load(path, device="cpu")
    assert model.policy.obs_center == center and model.policy.pi_features_extractor.standardise
    # speed / v0 of thermalised birds: centred near 1 with a spread well below 1.
    assert center[0] == pytest.approx(1.0, abs=0.2) and 0 < scale[0] < 0.5
    assert center[1] == 1.0 and scale[1] == 1.0  # ref_speed: constant
    pol = load_policy(path.parent)  # the analysis loader needs nothing new
    obs = np.tile(np.array([[1.0, 1.0, 1.0, 0.0, 1.0, 7.0]], dtype=np.float32), (2, 1))
    assert pol(obs).shape == (2, 1)
    # The default stays out of run.json, so older runs resume.
    plain = _cfg(tmp_path, "plain")
    assert "obs_norm" not in plain.to_dict()
    with pytest.raises(ConfigError, match="obs_norm"):
        _cfg(tmp_path, "bad", ["obs_norm=running"])


def test_init_policy_starts_from_a_trained_runs_weights(tmp_path):
    from stable_baselines3 import PPO

    a = train_run.train(_cfg(tmp_path, "a", ["total_timesteps=600"]), progress=False)
    fresh = train_run.train(_cfg(tmp_path, "fresh", ["total_timesteps=600", "seed=5"]), False)
    model = PPO.load(fresh, device="cpu")
    train_run.load_policy_weights(model, tmp_path / "a")  # a run folder
    pa = _params(a)
    for k, v in model.policy.state_dict().items():
        np.testing.assert_array_equal(v.detach().numpy(), pa[k])
    # Through the trainer: one rollout and one epoch of 5 minibatch steps (smoke.yaml) at
    # learning rate 1e-5 move each weight by at most ~5 Adam steps of ~lr from the source,
    # while a fresh initialisation differs from it by O(0.1).
    lr = ["total_timesteps=600", "ppo.learning_rate=1e-5"]
    b = train_run.train(_cfg(tmp_path, "b", [*lr, f"init_policy={a}"]), progress=False)
    pb, pf = _params(b), _params(fresh)
    assert max(np.abs(pb[k] - pa[k]).max() for k in pa) < 5 * 1e-5 * 3
    assert max(np.abs(pf[k] - pa[k]).max() for k in pa) > 0.05
    meta = json.loads((b.parent / "run.json").read_text())
    assert meta["config"]["init_policy"] == str(a)
    assert "init_policy" not in _cfg(tmp_path, "plain").to_dict()  # older runs resume


def test_init_policy_mismatch_or_missing_names_the_option(tmp_path):
    train_run.train(_cfg(tmp_path, "a", ["total_timesteps=600"]), progress=False)
    other_net = ["total_timesteps=600", "ppo.policy_kwargs.net_arch=[4]"]
    with pytest.raises(ConfigError, match="init_policy.*networks differ"):
        train_run.train(
            _cfg(tmp_path, "b", [*other_net, f"init_policy={tmp_path / 'a'}"]), progress=False
        )
    with pytest.raises(ConfigError, match="init_policy.*no model.zip"):
        train_run.train(
            _cfg(tmp_path, "c", ["total_timesteps=600", f"init_policy={tmp_path / 'nope'}"]),
            progress=False,
        )


def test_flock_exploration_trains_with_one_noise_matrix_per_flock(tmp_path, monkeypatch):
    from agents.ctde import MaskedActorPolicy

    seen = []
    reset = MaskedActorPolicy.reset_noise

    def spy(self, n_envs=1):
        reset(self, n_envs)
        seen.append((n_envs, self.action_dist.exploration_matrices.clone()))

    monkeypatch.setattr(MaskedActorPolicy, "reset_noise", spy)
    flock = ["exploration=flock", "ppo.use_sde=true"]
    a = train_run.train(_cfg(tmp_path, "a", flock), progress=False)
    rollout = [m for n, m in seen if n == 27 + 36]  # the rollouts' resets (smoke: N = 27, 36)
    assert rollout
    for m in rollout:
        assert all(torch.equal(m[0], m[k]) for k in range(27))
        assert all(torch.equal(m[27], m[k]) for k in range(27, 63))
        assert not torch.equal(m[0], m[27])
    meta = json.loads((a.parent / "run.json").read_text())
    assert meta["config"]["exploration"] == "flock"
    # A resumed run shares the noise too (the policy is rebuilt from its checkpoint).
    train_run.train(_cfg(tmp_path, "r", [*flock, "total_timesteps=600"]), progress=False)
    seen.clear()
    train_run.train(_cfg(tmp_path, "r", [*flock, "total_timesteps=1260"]), progress=False)
    resumed = [m for n, m in seen if n == 63]
    assert resumed and all(
        torch.equal(m[0], m[26]) and not torch.equal(m[0], m[27]) for m in resumed
    )
    assert "exploration" not in _cfg(tmp_path, "plain").to_dict()  # older runs resume
    b = train_run.train(_cfg(tmp_path, "b", flock), progress=False)
    pa, pb = _params(a), _params(b)
    for k in pa:
        np.testing.assert_array_equal(pa[k], pb[k])
    # A policy trained without gSDE starts a gSDE run: its networks, a fresh log_std.
    masked = ["critic_features=[nbr_speed, alignment]"]  # both runs: MaskedActorPolicy
    plain = train_run.train(_cfg(tmp_path, "plain_run", masked), progress=False)
    c = train_run.train(
        _cfg(tmp_path, "c", [*flock, *masked, "total_timesteps=600", "ppo.learning_rate=1e-6",
                             f"init_policy={plain}"]),
        progress=False,
    )  # fmt: skip
    pp, pc = _params(plain), _params(c)
    assert pc["log_std"].shape != pp["log_std"].shape
    np.testing.assert_allclose(pc["log_std"], -3.0, atol=1e-4)  # smoke.yaml's log_std_init
    shared = [k for k in pp if k != "log_std"]
    assert max(np.abs(pc[k] - pp[k]).max() for k in shared) < 5 * 1e-6 * 3


@pytest.mark.parametrize(
    "extra, match",
    [
        (["exploration=flocks"], "exploration='flocks': must be one of"),
        (["exploration=flock"], "exploration='flock'.*ppo.use_sde: true"),
        (["exploration=flock", "ppo.use_sde=false"], "ppo.use_sde: true"),
    ],
)
def test_bad_exploration_names_the_option_and_the_fix(tmp_path, extra, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(tmp_path, "x", extra)
