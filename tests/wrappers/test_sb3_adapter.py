"""FlockVecEnv: slot layout, per-flock auto-reset, seeds, SB3 PPO integration, errors."""

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from flockenv.env import FlockEnvConfig, FlockParallelEnv
from flockenv.sim import ConfigError
from flockenv.wrappers import FlockVecEnv
from flockenv.wrappers.sb3 import NO_INFO

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parents[2]

# r_c < L/2 is required (minimum image), hence r_c = 0.9 in the 2-wide boxes.
CUBE8 = {"L": 2, "r_c": 0.9, "max_cycles": 5}
BOX12 = {"box": [3, 2, 2], "r_c": 0.9, "max_cycles": 7}
PPO_KW = {"n_steps": 16, "batch_size": 80, "n_epochs": 2, "verbose": 0}


def mixed(seed=0, **kw):
    return FlockVecEnv([{**CUBE8, **kw}, {**BOX12, **kw}], seed=seed)


class Recorder:
    """Wraps one flock env's array methods and keeps what they returned."""

    def __init__(self, env):
        self.steps, self.resets = [], []
        step, reset = env.step_array, env.reset_array

        def step_array(actions):
            out = step(actions)
            self.steps.append(out)
            return out

        def reset_array(seed=None, options=None):
            out = reset(seed=seed, options=options)
            self.resets.append((seed, options, out))
            return out

        env.step_array, env.reset_array = step_array, reset_array


def test_slot_layout_and_rows_match_standalone_envs():
    venv = mixed(seed=1)
    assert venv.num_envs == 20
    assert venv.flock_sizes == (8, 12)
    assert venv.slices == (slice(0, 8), slice(8, 20))
    assert [venv.flock_of(i) for i in (0, 7, 8, 19)] == [0, 0, 1, 1]
    assert venv.slot_flocks.tolist() == [venv.flock_of(i) for i in range(venv.num_envs)]
    with pytest.raises(ValueError):  # read-only: a caller cannot remap the slots
        venv.slot_flocks[0] = 1
    assert venv.observation_space.shape == (5,)
    assert venv.action_space.shape == (1,)
    obs = venv.reset()
    assert obs.shape == (20, 5) and obs.dtype == np.float32
    refs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in (CUBE8, BOX12)]
    for j, ref in enumerate(refs):
        ref_obs, _ = ref.reset_array(seed=venv.episode_stats[j]["seed"])
        np.testing.assert_array_equal(obs[venv.slices[j]], ref_obs)
    # Slot-dependent forces make the birds' speeds differ: any mix-up of rows shows.
    actions = np.linspace(-2.0, 2.0, 20, dtype=np.float32)[:, None]
    for _ in range(3):
        obs, rew, dones, infos = venv.step(actions)
        assert rew.dtype == np.float32 and dones.dtype == bool and len(infos) == 20
        for j, ref in enumerate(refs):
            sl = venv.slices[j]
            ref_obs, ref_rew, *_ = ref.step_array(actions[sl])
            np.testing.assert_array_equal(obs[sl], ref_obs)
            np.testing.assert_array_equal(rew[sl], ref_rew.astype(np.float32))
    assert len(set(obs[:, 0])) > 15  # the rows really differ


def test_flocks_auto_reset_independently_with_terminal_observation():
    venv = mixed(seed=2)
    recs = [Recorder(e) for e in venv.envs]
    venv.reset()
    zero = np.zeros((20, 1), np.float32)
    done_steps = {0: [], 1: []}
    for t in range(1, 16):
        obs, _, dones, infos = venv.step(zero)
        # A new dict per slot of a finished episode, the shared NO_INFO elsewhere.
        assert len({id(d) for d in infos}) == int(dones.sum()) + int(not dones.all())
        for j, rec in enumerate(recs):
            sl = venv.slices[j]
            assert dones[sl].all() or not dones[sl].any()
            last_obs, _, term, trunc, _ = rec.steps[-1]
            if dones[sl][0]:
                done_steps[j].append(t)
                assert trunc and not term
                for i in range(sl.start, sl.stop):
                    assert set(infos[i]) == {"terminal_observation", "TimeLimit.truncated"}
                    assert infos[i]["TimeLimit.truncated"] is True
                    term_obs = infos[i]["terminal_observation"]
                    np.testing.assert_array_equal(term_obs, last_obs[i - sl.start])
                    assert not np.shares_memory(term_obs, obs)
                # The returned rows are the new episode's first observation.
                np.testing.assert_array_equal(obs[sl], rec.resets[-1][2][0])
                assert venv.envs[j].episode.cycle == 0
            else:
                assert all(infos[i] is NO_INFO for i in range(sl.start, sl.stop))
                np.testing.assert_array_equal(obs[sl], last_obs)
    assert done_steps == {0: [5, 10, 15], 1: [7, 14]}
    # Auto-resets draw fresh seeds: every episode of a flock starts differently.
    seeds = [s for s, _, _ in recs[0].resets]
    assert len(set(seeds)) == len(seeds) == 4


def test_unstable_step_terminates_without_time_limit_flag():
    venv = mixed(seed=3, a_max=1000.0, max_speed_factor=2.0)
    venv.reset()
    actions = np.zeros(20, np.float32)
    actions[:8] = 1000.0  # dv = a dt = 10 > 2 v0: flock 0 blows up, flock 1 is calm
    _, rew, dones, infos = venv.step(actions)
    assert dones[:8].all() and not dones[8:].any()
    assert all(infos[i]["TimeLimit.truncated"] is False for i in range(8))
    assert venv.last_infos[0]["unstable"] is True
    assert np.all(rew[:8] <= -1.0)  # unstable_penalty
    (ep,) = venv.pop_finished_episodes()
    assert ep["flock"] == 0 and ep["terminated"] is True and ep["truncated"] is False
    assert ep["length"] == 1


def _rollout(venv, steps, seed=0):
    rng = np.random.default_rng(seed)
    out = [venv.reset()]
    for _ in range(steps):
        obs, rew, dones, _ = venv.step(rng.uniform(-1, 1, (venv.num_envs, 1)))
        out += [obs, rew, dones]
    return out


def test_same_seed_same_trajectories_over_several_episodes():
    a, b, c = _rollout(mixed(seed=7), 16), _rollout(mixed(seed=7), 16), _rollout(mixed(8), 16)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def _digest(arrays):
    h = hashlib.sha256()
    for x in arrays:
        h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


def test_same_seed_same_trajectories_in_a_fresh_process():
    code = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT / "tests" / "wrappers")!r})
        from test_sb3_adapter import _digest, _rollout, mixed
        print(_digest(_rollout(mixed(seed=7), 12)))
        """
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert res.stdout.strip().splitlines()[-1] == _digest(_rollout(mixed(seed=7), 12))


def test_seed_applies_to_next_reset_only_and_fixes_auto_resets():
    venv = mixed(seed=None)
    seeds = venv.seed(10)
    assert list(seeds) == list(range(10, 30))
    venv.reset()
    assert [st["seed"] for st in venv.episode_stats] == [10, 18]
    assert venv._seeds == [None] * 20
    venv.reset()
    assert [st["seed"] for st in venv.episode_stats] != [10, 18]
    # seed() also re-seeds the generator of the auto-reset seeds.
    x, y = mixed(seed=1), mixed(seed=2)
    x.seed(5)
    y.seed(5)
    for p, q in zip(_rollout(x, 12), _rollout(y, 12), strict=True):
        np.testing.assert_array_equal(p, q)


def test_reset_options_of_first_slot_are_forwarded_once():
    venv = mixed(seed=0)
    recs = [Recorder(e) for e in venv.envs]
    venv.set_options([{"snapshot_index": i} for i in range(20)])
    venv.reset()
    assert recs[0].resets[-1][1] == {"snapshot_index": 0}
    assert recs[1].resets[-1][1] == {"snapshot_index": 8}
    venv.reset()
    assert recs[0].resets[-1][1] is None and recs[1].resets[-1][1] is None
    assert len(venv.reset_infos) == 20 and "polarization" in venv.reset_infos[19]


def _params(model):
    return [p.detach().clone() for p in model.policy.parameters()]


def test_ppo_seed_reproducible_and_save_load_roundtrip(tmp_path):
    models = []
    for _ in range(2):
        model = PPO("MlpPolicy", mixed(seed=None), seed=0, **PPO_KW)
        model.learn(2 * 16 * 20)
        models.append(model)
    for p, q in zip(_params(models[0]), _params(models[1]), strict=True):
        assert torch.equal(p, q)
    assert not all(
        torch.equal(p, q)
        for p, q in zip(_params(models[0]), _params(PPO("MlpPolicy", mixed(), seed=0)), strict=True)
    )
    path = tmp_path / "ppo_flock.zip"
    models[0].save(path)
    venv = mixed(seed=4)
    loaded = PPO.load(path, env=venv)
    obs = venv.reset()
    a0, _ = models[0].predict(obs, deterministic=True)
    a1, _ = loaded.predict(obs, deterministic=True)
    assert a0.shape == (20, 1)
    np.testing.assert_array_equal(a0, a1)
    loaded.learn(16 * 20)  # the loaded model trains on the adapter


def test_mixed_sizes_learn_under_vecmonitor():
    venv = mixed(seed=5)
    mon = VecMonitor(venv)
    assert mon.num_envs == 20
    model = PPO("MlpPolicy", mon, seed=1, **PPO_KW)
    model.learn(2 * 16 * 20)
    assert model.num_timesteps == 2 * 16 * 20
    # 32 steps: flock 0 (5 steps) and flock 1 (7 steps) both finished episodes.
    lengths = {int(e["l"]) for e in model.ep_info_buffer}
    assert lengths == {5, 7}
    assert {e["flock"] for e in venv.pop_finished_episodes()} == {0, 1}


def test_float64_observations():
    venv = FlockVecEnv([{**CUBE8, "obs_dtype": "float64"}], seed=0)
    obs = venv.reset()
    obs, rew, _, _ = venv.step(np.zeros(8))
    assert obs.dtype == np.float64 and rew.dtype == np.float32
    assert venv.observation_space.dtype == np.float64


def test_bad_actions_raise_and_do_not_step():
    venv = mixed(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(20))
    venv.reset()
    for shape in [(19,), (20, 2), (1, 20), ()]:
        with pytest.raises(ValueError, match=r"expected shape \(20,\) or \(20, 1\)"):
            venv.step(np.zeros(shape))
    bad = np.zeros((20, 1))
    bad[10, 0] = np.nan
    with pytest.raises(ValueError, match=r"slot 10 \(flock 1, bird_2\) is not finite"):
        venv.step(bad)
    bad[10, 0] = 0.0
    bad[3, 0] = -np.inf
    with pytest.raises(ValueError, match=r"slot 3 \(flock 0, bird_3\)"):
        venv.step(bad)
    assert [e.episode.cycle for e in venv.envs] == [0, 0]
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()
    venv.step(np.zeros(20))  # still usable
    assert [e.episode.cycle for e in venv.envs] == [1, 1]


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ({"features": []}, "features"),
        ({"a_max": 2.0}, "a_max"),
        ({"obs_dtype": "float64"}, "obs_dtype"),
        ({"speed_obs_max": 3.0}, "speed_obs_max"),
    ],
)
def test_flocks_must_share_spaces(override, field):
    with pytest.raises(ValueError, match=rf"configs\[1\]\.{field}="):
        FlockVecEnv([CUBE8, {**BOX12, **override}])


def test_bad_configs():
    with pytest.raises(ConfigError, match="nonsense"):
        FlockVecEnv([CUBE8, {**BOX12, "nonsense": 1}])
    with pytest.raises(TypeError, match="sequence"):
        FlockVecEnv(CUBE8)
    with pytest.raises(TypeError, match="sequence"):
        FlockVecEnv(FlockEnvConfig.from_dict(CUBE8))
    with pytest.raises(TypeError, match=r"configs\[1\]"):
        FlockVecEnv([CUBE8, 3])
    with pytest.raises(ValueError, match="at least one"):
        FlockVecEnv([])
    # Flocks may differ in everything else (size, physics, episode length).
    venv = FlockVecEnv([FlockEnvConfig.from_dict(CUBE8), {**BOX12, "T": 0.05, "substeps": 2}])
    assert venv.num_envs == 20


def test_pop_finished_episodes_contents():
    venv = mixed(seed=6, corr_every=2)
    recs = [Recorder(e) for e in venv.envs]
    venv.reset()
    assert venv.pop_finished_episodes() == []
    for _ in range(7):
        venv.step(np.full(20, 0.5, np.float32))
    eps = venv.pop_finished_episodes()
    assert [(e["flock"], e["length"]) for e in eps] == [(0, 5), (1, 7)]
    assert venv.pop_finished_episodes() == []
    for e, rec in zip(eps, recs, strict=True):
        steps = rec.steps[: e["length"]]
        infos = [s[4] for s in steps]
        j = e["flock"]
        assert e["N"] == venv.flock_sizes[j]
        assert e["L"] == (3.0 if j else 2.0)
        assert e["return"] == pytest.approx(sum(float(s[1].mean()) for s in steps))
        for key in ("s_over_v0", "polarization", "drift_penalty", "corr_term"):
            assert e[key] == pytest.approx(np.mean([i[key] for i in infos]))
        refreshed = [i["xi_over_L"] for i in infos if i["xi_age"] == 0]
        assert len(refreshed) == e["length"] // 2
        assert e["xi_over_L"] == pytest.approx(np.mean(refreshed))
        assert e["terminated"] is False and e["truncated"] is True
        assert e["seed"] == rec.resets[0][0]
    # The running sums of flock 0 restarted at its auto-reset (2 steps into episode 2).
    assert venv.episode_stats[0]["length"] == 2
    assert venv.last_infos[1]["cycle"] == 7  # the final step's info, not the reset's


def test_attr_plumbing_maps_slots_to_flocks():
    venv = mixed(seed=0)
    assert venv.get_attr("n_birds") == [8] * 8 + [12] * 12
    assert venv.get_attr("n_birds", indices=[7, 8]) == [8, 12]
    venv.set_attr("max_cycles", 3, indices=[9, 10])
    assert [e.max_cycles for e in venv.envs] == [5, 3]
    calls = []
    venv.envs[1].close = lambda: calls.append(1)
    assert venv.env_method("close", indices=[8, 9, 10]) == [None] * 3
    assert calls == [1]  # once per flock, not per slot
    spaces = venv.env_method("action_space", "bird_0", indices=[0, 19])
    assert [s.shape for s in spaces] == [(1,), (1,)]
    assert venv.env_is_wrapped(VecMonitor) == [False] * 20
    assert venv.env_is_wrapped(VecMonitor, indices=3) == [False]
    with pytest.raises(IndexError):
        venv.flock_of(20)
    assert venv.render() is None
    venv.close()
    venv.close()


def test_no_info_is_a_read_only_empty_dict_that_sb3_wrappers_accept():
    import copy
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    assert isinstance(NO_INFO, dict) and NO_INFO == {} and NO_INFO.get("episode") is None
    for change in (
        lambda d: d.__setitem__("k", 1),
        lambda d: d.update(k=1),
        lambda d: d.setdefault("k", 1),
        lambda d: d.pop("k", None),
        lambda d: d.clear(),
    ):
        with pytest.raises(TypeError, match=r"NO_INFO.*copy it \(dict\(info\)\)"):
            change(NO_INFO)
    assert NO_INFO == {}
    mine = NO_INFO.copy()
    mine["k"] = 1  # a copy is an ordinary dict
    assert type(mine) is dict and NO_INFO == {}
    assert copy.deepcopy(NO_INFO) is NO_INFO and pickle.loads(pickle.dumps(NO_INFO)) is NO_INFO
    # SB3's monitor and normaliser read the shared info and rewrite the fresh ones.
    venv = VecNormalize(VecMonitor(mixed(seed=0)))
    venv.reset()
    seen_end = False
    for _ in range(12):
        _, _, dones, infos = venv.step(np.zeros((20, 1), np.float32))
        for i, info in enumerate(infos):
            if dones[i]:
                seen_end = True
                assert "episode" in info and "terminal_observation" in info
            else:
                assert info is NO_INFO
    assert seen_end
