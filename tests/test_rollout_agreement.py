"""One controller, one episode, every caller: the same numbers.

The episode statistics of the project are defined once (:mod:`flockenv.rollout`); the
baseline evaluation, the law search's workers, the analysis's evaluation jobs and the
SB3 adapter's episode summaries all compose that definition. This test runs the same
linear controller from the same seed through each of them and asserts equality (exact:
same arithmetic in the same order), including an episode in which ``xi`` is never
refreshed, where the callers used to disagree (0.0 against the reset value).
"""

import numpy as np
import pytest

from agents.analyze import eval as analyze_eval
from agents.search import eval as search_eval
from baselines.controllers import make_controller
from baselines.evaluate.run import run_one
from flockenv.env import FlockEnvConfig, FlockParallelEnv
from flockenv.rollout import HalfMeans, SpeedHistogram, run_episode
from flockenv.wrappers import FlockVecEnv

SPEC = {"name": "linear", "g": 0.1}
POLICY = "baseline:linear:g=0.1"
SEED = 5
STEPS = 40
KEYS = (
    "reward",
    "corr_term",
    "drift_term",
    "drift_penalty",
    "s_over_v0",
    "polarization",
    "s_std",
    "xi_over_L",
    "n_xi",
    "steps",
    "terminated",
)


def _env_dict(corr_every, cache):
    # A warm start (as the baseline evaluation requires), cached in the test's folder.
    return FlockEnvConfig(
        L=3,
        max_cycles=STEPS,
        corr_every=corr_every,
        T=0.05,
        warm_start="linear",
        warm_start_g=0.1,
        warm_start_time=1.0,
        snapshot_dir=str(cache),
    ).to_dict()


def _reference(env_dict):
    env = FlockParallelEnv(FlockEnvConfig.from_dict(env_dict))
    ctrl = make_controller(SPEC, v0=env.config.v0)
    return run_episode(ctrl, env, seed=SEED, accumulators=(HalfMeans(STEPS), SpeedHistogram(5)))


def _evaluate(env_dict):
    job = {
        "controller": dict(SPEC),
        "label": "linear g=0.1",
        "L": 3,
        "N": 27,
        "size": "3^3",
        "seed": SEED,
        "steps": STEPS,
        "env": env_dict,
        "therm_target": 0.0,
    }
    rec = run_one(job)
    rec["polarization"] = rec["phi"]
    return rec


def _search(env_dict):
    search_eval.init_worker([env_dict])
    try:
        _, reward, terminated, _ = search_eval.run_task(
            ("episode", (0, 0, 0), {"spec": POLICY}, 0, SEED, None)
        )
    finally:
        search_eval._WORKER.clear()
    return {"reward": reward, "terminated": terminated}


def _analyze(env_dict):
    job = {
        "group": "eval",
        "spec": POLICY,
        "label": POLICY,
        "size": "3^3",
        "L": 3,
        "N": 27,
        "seed": SEED,
        "v0": 1.0,
        "env": env_dict,
        "burn_steps": 0,
        "measure_steps": STEPS,
        "speed_every": 5,
    }
    return analyze_eval.episode_job(job)


def _sb3(env_dict):
    venv = FlockVecEnv([env_dict])
    venv.seed(SEED)
    obs = venv.reset()
    ctrl = make_controller(SPEC, v0=1.0)
    env = venv.envs[0]
    for _ in range(STEPS):
        # The controller sees the env's own observation array (the adapter's copy has
        # the same dtype and values).
        obs, _, dones, _ = venv.step(ctrl(obs))
    assert dones.all()
    (rec,) = venv.pop_finished_episodes()
    venv.close()
    assert env.n_birds == 27
    return rec


@pytest.mark.parametrize("corr_every", [7, 1000], ids=["xi refreshed", "xi never refreshed"])
def test_every_caller_gives_the_reference_numbers(corr_every, tmp_path):
    env_dict = _env_dict(corr_every, tmp_path)
    ref = _reference(env_dict)
    if corr_every > STEPS:
        assert ref["n_xi"] == 0  # the case the callers used to disagree on
        assert ref["xi_over_L"] > 0  # the reset value, never 0.0
    else:
        assert ref["n_xi"] == len(range(corr_every - 1, STEPS, corr_every))
    callers = {
        "evaluate": (_evaluate(env_dict), KEYS),
        "search": (_search(env_dict), ("reward", "terminated")),
        "analyze": (_analyze(env_dict), KEYS),
        "sb3": (_sb3(env_dict), KEYS),
    }
    for name, (rec, keys) in callers.items():
        got = {k: rec[k] for k in keys}
        want = {k: ref[k] for k in keys}
        assert got == want, name
    ev = callers["evaluate"][0]
    for k in ("s_first_half", "s_second_half", "xi_first_half", "xi_second_half"):
        assert ev[k] == ref[k], k
    np.testing.assert_array_equal(callers["analyze"][0]["speed_hist"], ref["speed_hist"])
