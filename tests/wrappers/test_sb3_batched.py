"""FlockVecEnv with batched physics: every output bitwise that of the per-env path."""

import numpy as np
import pytest

from flockenv.env.batch import LockstepFlock
from flockenv.env.spaces import OPTIONAL_FEATURES
from flockenv.sim import SimState
from flockenv.wrappers import FlockVecEnv

# Sizes 27, 36, 64, 27, 64 (the last topological); substeps, xi refreshes and
# episode lengths differ per flock so that resets fall on different steps; flock 3
# blows up under a strong push.
CONFIGS = [
    {"L": 3, "max_cycles": 7, "corr_every": 3},
    {"box": [4, 3, 3], "max_cycles": 11, "substeps": 2, "T": 0.1},
    {"L": 4, "max_cycles": 5, "init": "random", "T": 0.3, "corr_every": 2, "v0_spread": 0.1},
    {"L": 3, "max_cycles": 50, "max_speed_factor": 1.3, "dt": 0.02},
    {"L": 4, "max_cycles": 6, "interaction": "topological", "n_c": 5, "T": 0.2, "corr_every": 4},
]


def actions_for(venv, rng, push_flock=3):
    a = rng.normal(0.0, 0.5, (venv.num_envs, 1)).astype(np.float32)
    a[venv.slices[push_flock]] = 5.0  # speeds run past max_speed_factor * v0
    return a


def assert_infos_equal(x, y):
    assert len(x) == len(y)
    for a, b in zip(x, y, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            assert np.array_equal(a[k], b[k]), k


def test_batched_collection_is_bitwise_the_per_env_path():
    ref = FlockVecEnv(CONFIGS, seed=0, batched=False)
    fast = FlockVecEnv(CONFIGS, seed=0, batched=True)
    assert ref.physics is None and fast.physics is not None
    assert np.array_equal(ref.reset(), fast.reset())
    assert_infos_equal(ref.reset_infos, fast.reset_infos)
    assert all(isinstance(e.sim, LockstepFlock) for e in fast.envs)
    rng = np.random.default_rng(1)
    ends = 0
    for k in range(40):
        act = actions_for(ref, rng)
        o1, r1, d1, i1 = ref.step(act)
        o2, r2, d2, i2 = fast.step(act)
        assert np.array_equal(o1, o2), f"step {k}: observations differ"
        assert np.array_equal(r1, r2), f"step {k}: rewards differ"
        assert np.array_equal(d1, d2)
        assert_infos_equal(i1, i2)
        assert_infos_equal(ref.last_infos, fast.last_infos)
        ends += int(d1.any())
    assert ends > 5
    assert ref.episode_stats == fast.episode_stats
    done_ref, done_fast = ref.pop_finished_episodes(), fast.pop_finished_episodes()
    assert done_ref == done_fast
    assert any(e["terminated"] for e in done_ref)  # flock 3's instability was exercised
    assert {e["flock"] for e in done_ref} == {0, 1, 2, 3, 4}
    for e1, e2 in zip(ref.envs, fast.envs, strict=True):
        s1, s2 = e1.sim.get_state(), e2.sim.get_state()
        assert np.array_equal(s1.pos, s2.pos) and np.array_equal(s1.vel, s2.vel)
        assert s1.step == s2.step


def test_seed_and_reset_options_batched():
    ref = FlockVecEnv(CONFIGS[:3], seed=3, batched=False)
    fast = FlockVecEnv(CONFIGS[:3], seed=3, batched=True)
    start = FlockVecEnv(CONFIGS[1:2], batched=False)
    start.reset()
    start.step(np.zeros((36, 1)))
    state = start.envs[0].sim.get_state()
    for venv in (ref, fast):
        venv.seed(11)
        options = [{} for _ in range(venv.num_envs)]
        options[27] = {"state": state}  # flock 1's first slot
        venv.set_options(options)
    assert np.array_equal(ref.reset(), fast.reset())
    assert isinstance(state, SimState)
    rng = np.random.default_rng(2)
    for _ in range(12):
        act = rng.normal(0.0, 0.5, (ref.num_envs, 1))
        o1, r1, *_ = ref.step(act)
        o2, r2, *_ = fast.step(act)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)


def test_env_stepped_alone_through_its_view():
    # An env stepped outside the vector step advances its own flock only, as a
    # Simulation would (the other flocks do not move).
    venv = FlockVecEnv(CONFIGS[:2], seed=0, batched=True)
    venv.reset()
    other = venv.envs[1].sim.get_state()
    ref = FlockVecEnv(CONFIGS[:2], seed=0, batched=False)
    ref.reset()
    o1, r1, *_ = venv.envs[0].step_array(np.full(27, 0.1))
    o2, r2, *_ = ref.envs[0].step_array(np.full(27, 0.1))
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert np.array_equal(venv.envs[1].sim.get_state().vel, other.vel)


def test_batched_selection():
    assert FlockVecEnv(CONFIGS[:2]).physics is not None  # several small flocks: batched
    assert FlockVecEnv(CONFIGS[:1]).physics is None  # one flock: its own Simulation
    assert FlockVecEnv([{"L": 10}, {"L": 3}]).physics is None  # N = 1000: per flock
    assert FlockVecEnv([{"L": 10}, {"L": 3}], batched=True).physics is not None
    assert "batched=True" in repr(FlockVecEnv(CONFIGS[:2]))


def test_env_forces_other_than_the_batch_clip_raise(monkeypatch):
    # Should the env's step_array derive its forces otherwise than the vector env's
    # clip, the batch would have stepped the wrong forces: an error, never silence.
    import flockenv.env.flock as flockmod

    # The per-env step (vectorised=False): the vectorised step takes the forces from
    # the vector env's clip only.
    venv = FlockVecEnv(CONFIGS[:2], seed=0, batched=True, vectorised=False)
    venv.reset()
    real = flockmod.clip_actions

    def halved(actions, a_max, out):
        bad = real(actions, a_max, out)
        out *= 0.5
        return bad

    monkeypatch.setattr(flockmod, "clip_actions", halved)
    with pytest.raises(RuntimeError, match="flock 0: the env set speed force 0.1 for bird 0"):
        venv.step(np.full((venv.num_envs, 1), 0.2))


def test_flock_whose_physics_changes_at_a_reset_rebuilds_the_batch():
    # A flock reset under another physics (here a hotter T) cannot reuse its slot: the
    # batch is rebuilt around the other flocks' current states, outputs unchanged.
    ref = FlockVecEnv(CONFIGS[:3], seed=5, batched=False)
    fast = FlockVecEnv(CONFIGS[:3], seed=5, batched=True)
    for venv in (ref, fast):
        venv.reset()
        env = venv.envs[2]
        env._sim_config = env._sim_config.replace(T=0.05)  # used from its next reset on
    old = fast.physics.batch
    rng = np.random.default_rng(4)
    for _ in range(12):  # flock 2 ends its 5-step episode twice
        act = rng.normal(0.0, 0.5, (ref.num_envs, 1))
        o1, r1, *_ = ref.step(act)
        o2, r2, *_ = fast.step(act)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    assert fast.physics.batch is not old
    assert fast.physics.batch.configs[2].T == 0.05


# ------------------------------------------------------------- vectorised step
# Reward, feature and episode options across flocks (sizes 27, 64, 27, 64, 36, 27):
# moving averages, |drift| penalty, xi / xi_ref, individual term, a topological flock,
# a blow-up, short episodes and frequent xi refreshes (resets on different steps).
ALL_FEATURES = OPTIONAL_FEATURES
VEC_CONFIGS = [
    {"L": 3, "max_cycles": 9, "corr_every": 4, "drift_tau": 0.5, "drift_power": 1},
    {"L": 4, "max_cycles": 13, "corr_every": 5, "corr_norm": "reference", "T": 0.2},
    {"L": 3, "max_cycles": 40, "max_speed_factor": 1.3, "dt": 0.02, "w_ind": 0.5},
    {
        "L": 4,
        "max_cycles": 7,
        "interaction": "topological",
        "n_c": 5,
        "T": 0.3,
        "init": "random",
        "corr_every": 3,
        "substeps": 2,
    },
    {"box": [4, 3, 3], "max_cycles": 6, "v0_spread": 0.1, "v0": 1.2, "corr_every": 2},
    {"L": 3, "max_cycles": 11, "init": "random", "T": 0.4, "drift_tau": 2.0},
]


def run_pair(ref, fast, steps, seed, push_flock=None):
    """Step both vector envs with the same actions; assert every output bitwise equal."""
    assert np.array_equal(ref.reset(), fast.reset())
    assert_infos_equal(ref.reset_infos, fast.reset_infos)
    rng = np.random.default_rng(seed)
    ends = 0
    for k in range(steps):
        act = rng.normal(0.0, 0.5, (ref.num_envs, 1)).astype(np.float32)
        if push_flock is not None:
            act[ref.slices[push_flock]] = 5.0
        o1, r1, d1, i1 = ref.step(act)
        o2, r2, d2, i2 = fast.step(act)
        assert o1.dtype == o2.dtype and r1.dtype == r2.dtype
        assert np.array_equal(o1, o2), f"step {k}: observations differ"
        assert np.array_equal(r1, r2), f"step {k}: rewards differ"
        assert np.array_equal(d1, d2), f"step {k}: dones differ"
        assert_infos_equal(i1, i2)
        for a, b in zip(ref.last_infos, fast.last_infos, strict=True):
            assert list(a) == list(b)  # same keys in the same order
            for key in a:
                assert type(a[key]) is type(b[key]), key
                x, y = a[key], b[key]
                if isinstance(x, np.ndarray):  # difference credit's per-bird terms
                    assert np.array_equal(x, y), key
                else:
                    assert x == y or (x != x and y != y), key  # NaN equals NaN here
        ends += int(d1.any())
    assert ref.episode_stats == fast.episode_stats
    done_ref, done_fast = ref.pop_finished_episodes(), fast.pop_finished_episodes()
    assert done_ref == done_fast
    for e1, e2 in zip(ref.envs, fast.envs, strict=True):
        s1, s2 = e1.sim.get_state(), e2.sim.get_state()
        assert np.array_equal(s1.pos, s2.pos) and np.array_equal(s1.vel, s2.vel)
        ep1, ep2 = e1.episode, e2.episode
        assert (ep1.cycle, ep1.xi, ep1.xi_age) == (ep2.cycle, ep2.xi, ep2.xi_age)
        assert np.array_equal(e1._speed_avg, e2._speed_avg)
    return ends, done_ref


@pytest.mark.parametrize(
    "case",
    ["N27", "N64", "mixed", "mixed-float64"],
)
def test_vectorised_step_is_bitwise_the_per_env_path(case):
    if case == "N27":
        cfgs = [{"L": 3, "max_cycles": 8 + j, "corr_every": 3, "T": 0.05} for j in range(6)]
        for c in cfgs:  # speeds above 1.02 v0 clip: the observation bounds are hit
            c["speed_obs_max"] = 1.02
    elif case == "N64":
        cfgs = [{"L": 4, "max_cycles": 6 + j, "corr_every": 4, "T": 0.2} for j in range(4)]
    else:
        cfgs = [dict(c) for c in VEC_CONFIGS]
    if case in ("N27", "mixed-float64"):
        for c in cfgs:
            c["features"] = ALL_FEATURES
    if case == "mixed-float64":
        for c in cfgs:
            c["obs_dtype"] = "float64"
    ref = FlockVecEnv(cfgs, seed=7, batched=False)
    fast = FlockVecEnv(cfgs, seed=7, batched=True, vectorised=True)
    assert fast.bookkeeping is not None and fast.per_env_flocks == {}
    push = 2 if case.startswith("mixed") else None
    ends, done = run_pair(ref, fast, 45, seed=3, push_flock=push)
    # The observation pass hands its neighbour sums to the next physics step (the
    # fused path these bitwise checks cover): valid for every flock it observed and
    # did not reset.
    d = fast.step(np.zeros((fast.num_envs, 1)))[2]
    batch = fast.physics.batch
    kept = [j for j in range(len(cfgs)) if not d[fast.slices[j]].any()]
    assert kept and all(batch._nsum_step[j] == batch.step_counts[j] for j in kept)
    if case == "N27":  # the clip was exercised
        assert (fast.step(np.zeros((fast.num_envs, 1)))[0][:, 0] == np.float32(1.02)).any()
    assert ends >= 5
    assert {e["flock"] for e in done} == set(range(len(cfgs)))  # auto-resets everywhere
    assert sum(e["n_xi"] for e in done) > len(done)  # xi refreshed within episodes
    if push is not None:
        assert any(e["terminated"] for e in done)  # an instability ended an episode


def test_unserved_flocks_take_their_step_array_in_the_vectorised_step():
    # A difference-credit flock is not vectorised: it runs its env's own step_array on
    # its view, the others are vectorised, and every output is still the per-env one.
    cfgs = [dict(c) for c in VEC_CONFIGS[:3]]
    cfgs.insert(1, {"L": 3, "max_cycles": 5, "credit": "difference", "corr_every": 2})
    ref = FlockVecEnv(cfgs, seed=1, batched=False)
    fast = FlockVecEnv(cfgs, seed=1, batched=True)
    assert set(fast.per_env_flocks) == {1}
    assert fast.per_env_flocks[1][0] == "credit"
    run_pair(ref, fast, 25, seed=5, push_flock=3)


def test_vectorised_true_names_the_flock_and_field_it_cannot_serve():
    cfgs = [{"L": 3}, {"L": 3, "credit": "difference"}]
    with pytest.raises(ValueError, match=r"configs\[1\]\.credit: the vectorised step"):
        FlockVecEnv(cfgs, batched=True, vectorised=True)
    with pytest.raises(ValueError, match="vectorised=True needs batched physics"):
        FlockVecEnv(cfgs[:1], vectorised=True)
    assert FlockVecEnv(cfgs, batched=True, vectorised=False).bookkeeping is None
    assert FlockVecEnv(cfgs, batched=False).bookkeeping is None


def test_vectorised_step_follows_config_changes_and_outside_steps():
    # set_attr replaces a flock's config mid-episode (max_cycles), and an env stepped
    # through its own step_array between vector steps: the vectorised step re-reads both.
    cfgs = [dict(c) for c in VEC_CONFIGS[:2]]
    ref = FlockVecEnv(cfgs, seed=2, batched=False)
    fast = FlockVecEnv(cfgs, seed=2, batched=True)
    rng = np.random.default_rng(0)
    for venv in (ref, fast):
        venv.reset()
    for k in range(20):
        if k == 3:
            for venv in (ref, fast):
                venv.set_attr("max_cycles", 4, indices=[0])
        if k == 6:
            for venv in (ref, fast):
                venv.envs[1].step_array(np.full(64, 0.05))
        act = rng.normal(0.0, 0.3, (ref.num_envs, 1))
        o1, r1, d1, _ = ref.step(act)
        o2, r2, d2, _ = fast.step(act)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
    assert ref.pop_finished_episodes() == fast.pop_finished_episodes()
    assert ref.episode_stats == fast.episode_stats


def test_step_array_wrapped_on_the_instance_is_still_called():
    # A user's wrapper around one env's step_array (to record or alter its outputs)
    # keeps being called: that flock leaves the vectorised step.
    venv = FlockVecEnv([dict(c) for c in VEC_CONFIGS[:2]], seed=0)
    env = venv.envs[1]
    real, calls = env.step_array, []

    def spy(actions):
        calls.append(len(actions))
        return real(actions)

    env.step_array = spy
    venv.reset()
    venv.step(np.zeros((venv.num_envs, 1)))
    assert calls == [64]
    assert venv.per_env_flocks == {1: venv.per_env_flocks[1]}
    assert venv.per_env_flocks[1][0] == "step_array"
