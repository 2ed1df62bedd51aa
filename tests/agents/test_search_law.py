"""Tests of the CMA-ES law search (agents/search/) on tiny configs."""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from agents import search as sl
from agents.laws import PolynomialLaw, load_law
from agents.policies import load_policy
from flockenv.env.flock import FlockParallelEnv
from flockenv.rollout import run_episode
from flockenv.sim import ConfigError
from flockenv.sim.config import load_yaml_mapping

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "search" / "smoke.yaml"
VOLATILE = ("wall_s", "busy_s")


@pytest.fixture(scope="module")
def snapdir(tmp_path_factory):
    return tmp_path_factory.mktemp("snapshots")


def smoke(out, snapdir, *overrides):
    return sl.load_config(SMOKE, [f"output={out}", f"env.snapshot_dir={snapdir}", *overrides])


def stable(history):
    return [{k: v for k, v in row.items() if k not in VOLATILE} for row in history]


def read_history(out):
    return [json.loads(line) for line in (Path(out) / "history.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def fresh4(tmp_path_factory, snapdir):
    """An uninterrupted 4-generation smoke search, 1 worker (the reference)."""
    out = tmp_path_factory.mktemp("fresh4")
    summary = sl.run_search(smoke(out, snapdir, "cma.generations=4"), progress=False)
    return out, summary


# ------------------------------------------------------------------------ config
def test_config_validation_names_the_key():
    with pytest.raises(ConfigError, match="bogus"):
        sl.SearchConfig.from_dict({"bogus": 1})
    with pytest.raises(ConfigError, match="popsiz"):
        sl.SearchConfig.from_dict({"cma": {"popsiz": 4}})
    with pytest.raises(ConfigError, match="Tee"):
        sl.SearchConfig.from_dict({"env": {"Tee": 0.1}})
    with pytest.raises(ConfigError, match="family"):
        sl.SearchConfig.from_dict({"family": "spline"})
    with pytest.raises(ConfigError, match="popsize"):
        sl.SearchConfig.from_dict({"cma": {"popsize": 1}})
    with pytest.raises(ConfigError, match="generations"):
        sl.SearchConfig.from_dict({"cma": {"generations": 0}})
    with pytest.raises(ConfigError, match="sigma0"):
        sl.SearchConfig.from_dict({"cma": {"sigma0": -1.0}})
    with pytest.raises(ConfigError, match="x0"):
        sl.SearchConfig.from_dict({"degree": 3, "cma": {"x0": [0.0, 0.0]}})
    with pytest.raises(ConfigError, match="env.L"):
        sl.SearchConfig.from_dict({"env": {"L": 5}})
    with pytest.raises(ConfigError, match="sizes"):
        sl.SearchConfig.from_dict({"sizes": []})
    with pytest.raises(ConfigError, match="sizes"):
        sl.SearchConfig.from_dict({"sizes": [2]})
    with pytest.raises(ConfigError, match="seeds_per_size"):
        sl.SearchConfig.from_dict({"seeds_per_size": 0})
    with pytest.raises(ConfigError, match="workers"):
        sl.SearchConfig.from_dict({"workers": 0})
    with pytest.raises(ConfigError, match="references"):
        sl.SearchConfig.from_dict({"references": ["baseline:nonsense"]})
    with pytest.raises(ConfigError, match="set by the search"):
        sl.SearchConfig.from_dict({"cma": {"options": {"seed": 3}}})
    mlp = sl.SearchConfig.from_dict({"family": "mlp", "hidden": 3})
    assert mlp.n_params == 10 and mlp.x0.shape == (10,)


def test_overrides_and_round_trip(tmp_path):
    cfg = sl.load_config(SMOKE, ["cma.popsize=8", "env.T=0.02", "sizes=[3, 4]", "seed=7"])
    assert cfg.cma.popsize == 8 and cfg.env["T"] == 0.02 and cfg.seed == 7
    assert [s.label for s in cfg.sizes] == ["3^3", "4^3"]
    assert sl.SearchConfig.from_dict(cfg.to_dict()) == cfg
    json.dumps(cfg.to_dict())  # serialisable
    with pytest.raises(ConfigError, match="not a section"):
        sl.load_config(SMOKE, ["seed.x=1"])


def test_configs_load_and_default_env_is_the_training_env():
    for path in sorted((REPO / "configs" / "search").glob("*.yaml")):
        sl.load_config(path)
    # default.yaml spells out the dataclass defaults.
    assert sl.load_config(REPO / "configs" / "search" / "default.yaml") == sl.SearchConfig()
    # ... whose task is PPO's (configs/train/default.yaml): same env (features aside) and sizes.
    train_cfg = load_yaml_mapping(REPO / "configs" / "train" / "default.yaml")
    train = dict(train_cfg["env"])
    train.pop("features")
    env = dict(sl.DEFAULT_ENV)
    assert env.pop("features") == []
    assert env == train
    assert sl.SearchConfig().sizes == sl.load_config(None, {"sizes": train_cfg["sizes"]}).sizes


def test_cli_config_error_exit_code(tmp_path, capsys):
    assert sl.main([str(SMOKE), "bogus=1", f"output={tmp_path}"]) == 2
    assert "bogus" in capsys.readouterr().err


# --------------------------------------------------------------------- objective
def test_objective_equals_direct_rollouts(tmp_path, snapdir):
    cfg = smoke(tmp_path, snapdir, "seeds_per_size=2")
    coeffs = [0.1, 0.0, 0.8, 0.0]
    got = sl.evaluate_candidates(cfg, [coeffs], generation=3, workers=1)[0]
    per_size = []
    for size, episodes in zip(cfg.sizes, sl.episode_plan(cfg, 3), strict=True):
        env = FlockParallelEnv(cfg.env_config(size))
        per_size.append(
            [
                run_episode(PolynomialLaw(coeffs), env, seed=s, options={"snapshot_index": k})[
                    "reward"
                ]
                for s, k in episodes
            ]
        )
    assert got == float(np.mean([np.mean(r) for r in per_size]))


def test_crn_identical_candidates_identical_objectives(tmp_path, snapdir):
    cfg = smoke(tmp_path, snapdir, "seeds_per_size=2")
    x, y = [0.3, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0]
    objs = sl.evaluate_candidates(cfg, [x, y, x], generation=1, workers=1)
    assert objs[0] == objs[2]
    assert objs[0] != objs[1]
    # New episodes every generation, the same ones for a given generation.
    assert sl.episode_plan(cfg, 0) == sl.episode_plan(cfg, 0)
    assert sl.episode_plan(cfg, 0) != sl.episode_plan(cfg, 1)
    assert sl.episode_plan(cfg, None) != sl.episode_plan(cfg, 0)


def test_non_finite_objective_is_bad():
    assert sl.objective([[np.nan, 0.1], [0.2, 0.2]]) == sl.BAD_OBJECTIVE
    assert sl.objective([[0.1, 0.3], [0.2]]) == pytest.approx(0.2)
    assert np.isnan(sl.objective_se([[0.1], [0.2]]))


def test_marginal_beats_no_control_on_a_small_flock(tmp_path):
    """Physics with a known sign: after a warm start without speed control the group
    speed of a small flock (N = 27) has drifted away from v0 (eq. 7); keeping no
    control keeps paying the drift penalty, the marginal law (c_3 = 8 lam = 0.8)
    brings s back. Measured paired difference over 16 common episodes: 0.09 - 0.14 for
    seeds 0-5 (mean), with rare small losses; the threshold 0.03 leaves a 3x margin."""
    cfg = sl.load_config(
        REPO / "configs" / "search" / "default.yaml",
        [
            "sizes=[3]",
            "workers=1",
            "env.n_snapshots=4",
            "env.warm_start=zero",
            "env.warm_start_time=50",
            "env.max_cycles=200",
            f"env.snapshot_dir={tmp_path}",
            f"output={tmp_path}",
        ],
    )
    with sl.Evaluator(cfg) as ev:
        ev.prepare_snapshots()
        policies = [sl.law_policy(cfg, [0, 0, 0, 0]), sl.law_policy(cfg, [0, 0, 0.8, 0])]
        rewards, terminated = ev.run(policies, sl.episode_plan(cfg, None, 16))
    diff = (rewards[1] - rewards[0]).ravel()
    assert not terminated.any()
    assert diff.mean() > 0.03
    assert (diff > 0).sum() >= 11


# ------------------------------------------------------------- search behaviour
def test_search_outputs(fresh4):
    out, summary = fresh4
    hist = read_history(out)
    assert [r["gen"] for r in hist] == [1, 2, 3, 4]
    assert hist[-1]["evals"] == 16 and summary["evaluations"] == 16
    assert (out / "history.csv").read_text().count("\n") == 5
    law = load_law(out / "best_law.json")
    assert list(law.params) == summary["best"]["params"] == hist[-1]["best_params"]
    meta = law.meta
    for key in ("config", "generation", "objective", "objective_se", "evaluations"):
        assert key in meta
    assert meta["code_version"]
    final = json.loads((out / "summary.json").read_text())["final"]
    assert set(final["ranking"]) == set(final["results"])
    assert {"best", "cma_mean", "baseline:zero"} <= set(final["results"])
    assert final["episodes_per_size"] == 2
    load_law(out / "mean_law.json")
    with open(out / "checkpoint.pkl", "rb") as fh:
        assert pickle.load(fh)["generation"] == 4


def test_same_seed_same_result_one_or_two_workers(fresh4, tmp_path, snapdir):
    out, summary = fresh4
    ref = stable(read_history(out))
    again = sl.run_search(smoke(tmp_path / "a", snapdir, "cma.generations=4"), progress=False)
    two = sl.run_search(
        smoke(tmp_path / "b", snapdir, "cma.generations=4", "workers=2"), progress=False
    )
    assert stable(read_history(tmp_path / "a")) == ref
    assert stable(read_history(tmp_path / "b")) == ref
    assert again["best"]["params"] == two["best"]["params"] == summary["best"]["params"]
    assert again["final"]["results"] == two["final"]["results"] == summary["final"]["results"]
    other = sl.run_search(
        smoke(tmp_path / "c", snapdir, "cma.generations=4", "seed=1"), progress=False
    )
    assert other["best"]["params"] != summary["best"]["params"]


def test_resume_equals_uninterrupted_and_finished_is_noop(fresh4, tmp_path, snapdir):
    out, summary = fresh4
    run = tmp_path / "r"
    first = sl.run_search(smoke(run, snapdir, "cma.generations=2"), progress=False)
    assert first["generations"] == 2
    resumed = sl.run_search(smoke(run, snapdir, "cma.generations=4"), progress=False)
    assert resumed["new_generations"] == 2
    assert resumed["best"]["params"] == summary["best"]["params"]
    assert stable(read_history(run)) == stable(read_history(out))
    assert load_law(run / "best_law.json").params.tolist() == summary["best"]["params"]
    # A finished run returns at once, touching nothing.
    mtime = (run / "summary.json").stat().st_mtime_ns
    t = time.perf_counter()
    again = sl.run_search(smoke(run, snapdir, "cma.generations=4"), progress=False)
    assert time.perf_counter() - t < 2.0
    assert again["new_generations"] == 0
    assert (run / "summary.json").stat().st_mtime_ns == mtime
    # A different search in the same folder is refused (or restarted on request).
    with pytest.raises(ConfigError, match="cma.popsize"):
        sl.run_search(smoke(run, snapdir, "cma.generations=4", "cma.popsize=5"), progress=False)
    with pytest.raises(ConfigError, match="more than"):
        sl.run_search(smoke(run, snapdir, "cma.generations=3"), progress=False)
    restarted = sl.run_search(
        smoke(run, snapdir, "cma.generations=1", "cma.popsize=5"), progress=False, restart=True
    )
    assert restarted["generations"] == 1 and restarted["evaluations"] == 5


def test_crash_mid_generation_loses_only_that_generation(fresh4, tmp_path, snapdir, monkeypatch):
    out, summary = fresh4
    run = tmp_path / "crash"
    real_run = sl.Evaluator.run
    calls = {"n": 0}

    def flaky(self, policies, plan, callback=None):
        if len(policies) > 3:  # a generation
            calls["n"] += 1
            if calls["n"] == 3:
                raise KeyboardInterrupt("simulated crash in generation 3")
        return real_run(self, policies, plan, callback)

    monkeypatch.setattr(sl.Evaluator, "run", flaky)
    with pytest.raises(KeyboardInterrupt):
        sl.run_search(smoke(run, snapdir, "cma.generations=4"), progress=False)
    with open(run / "checkpoint.pkl", "rb") as fh:
        assert pickle.load(fh)["generation"] == 2
    monkeypatch.setattr(sl.Evaluator, "run", real_run)
    resumed = sl.run_search(smoke(run, snapdir, "cma.generations=4"), progress=False)
    assert resumed["new_generations"] == 2
    assert stable(read_history(run)) == stable(read_history(out))


def _cli(*args):
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return [sys.executable, "-m", "agents.search", *map(str, args)], env


def test_sigkill_then_resume(fresh4, tmp_path, snapdir):
    out, _ = fresh4
    run = tmp_path / "killed"
    cmd, env = _cli(SMOKE, f"output={run}", f"env.snapshot_dir={snapdir}", "cma.generations=4")
    proc = subprocess.Popen(
        [*cmd, "--quiet"], cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    deadline = time.monotonic() + 60
    while not (run / "checkpoint.pkl").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    resumed = sl.run_search(smoke(run, snapdir, "cma.generations=4"), progress=False)
    assert resumed["generations"] == 4
    assert stable(read_history(run)) == stable(read_history(out))


def test_cli_smoke(tmp_path, snapdir):
    cmd, env = _cli(SMOKE, f"output={tmp_path}", f"env.snapshot_dir={snapdir}", "--quiet")
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "best law" in res.stdout
    law = load_law(tmp_path / "best_law.json")
    assert law.family == "poly" and len(law.params) == 4
    pol = load_policy(tmp_path / "best_law.json")
    assert pol.kind == "law"
    obs = np.array([[0.9, 1.0], [1.1, 1.0]], dtype=np.float32)
    np.testing.assert_array_equal(pol(obs), law(obs))
    assert len(read_history(tmp_path)) == 2


def test_mlp_family_search(tmp_path, snapdir):
    cfg = smoke(tmp_path, snapdir, "family=mlp", "hidden=3", "cma.generations=1")
    summary = sl.run_search(cfg, progress=False)
    law = load_law(tmp_path / "best_law.json")
    assert law.family == "mlp" and law.hidden == 3 and len(law.params) == 10
    assert summary["best"]["params"] == list(law.params)


# ------------------------------------------------------------------ module layout
def test_search_law_reexports_the_split_modules():
    from agents.search import cma as search_cma
    from agents.search import config as search_config
    from agents.search import eval as search_eval
    from agents.search import report as search_report

    for name in sl.__all__:
        assert hasattr(sl, name), name
    assert sl.SearchConfig is search_config.SearchConfig
    assert sl.episode_plan is search_config.episode_plan
    assert sl.Evaluator is search_eval.Evaluator
    assert sl.run_search is search_cma.run_search
    assert sl.OUTPUT_FILES is search_report.OUTPUT_FILES


def test_evaluator_in_process_pool_sets_and_restores_numba_threads(tmp_path, snapdir):
    import numba

    from agents.search import eval as search_eval

    cfg = smoke(tmp_path, snapdir)
    ev = sl.Evaluator(cfg, workers=1)
    with pytest.raises(RuntimeError, match="context manager"):
        ev.run([sl.law_policy(cfg, [0, 0, 0, 0])], sl.episode_plan(cfg, 0))
    before = numba.get_num_threads()
    with sl.Evaluator(cfg, workers=1) as ev:
        assert numba.get_num_threads() == 1 == cfg.threads_per_worker
        ev.prepare_snapshots()
        rewards, terminated = ev.run([sl.law_policy(cfg, [0, 0, 0, 0])], sl.episode_plan(cfg, 0))
        assert search_eval._WORKER["envs"]  # the envs live in this process
    assert numba.get_num_threads() == before
    assert not search_eval._WORKER  # and are dropped with the pool
    assert rewards.shape == (1, 2, 1) and np.isfinite(rewards).all() and not terminated.any()


@pytest.mark.parametrize("workers", [1, 2])
def test_evaluator_job_error_reaches_the_caller(tmp_path, snapdir, workers):
    cfg = smoke(tmp_path, snapdir)
    with pytest.raises(ValueError, match="nonsense"), sl.Evaluator(cfg, workers=workers) as ev:
        ev.run([{"spec": "baseline:nonsense"}], sl.episode_plan(cfg, 0))
