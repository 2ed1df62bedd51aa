"""Behaviour of flock_v0 beyond the API: inputs, episodes, rewards, warm starts, features."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from flockenv.env import FlockEnvConfig, parallel_env
from flockenv.env.features import BRUTE_MAX_N, NeighbourFeatures
from flockenv.env.render import record_episode, render_frame, write_gif
from flockenv.env.snapshots import thermalised_state
from flockenv.observables.correlation import correlation_length, speed_correlation
from flockenv.observables.order import adjacency, polarization
from flockenv.sim import ConfigError, SimConfig, Simulation

ROOT = Path(__file__).resolve().parents[2]


def zeros(env):
    return {a: np.zeros(1, np.float32) for a in env.agents}


# ------------------------------------------------------------------ bad inputs
def test_bad_actions_name_the_agent():
    env = parallel_env(L=3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zeros(env))
    env.reset(seed=0)
    acts = zeros(env)
    acts["bird_4"] = np.array([np.nan], np.float32)
    with pytest.raises(ValueError, match="bird_4"):
        env.step(acts)
    acts["bird_4"] = np.array([np.inf])
    with pytest.raises(ValueError, match="bird_4"):
        env.step(acts)
    acts = zeros(env)
    acts["bird_7"] = np.zeros(2)
    with pytest.raises(ValueError, match="bird_7.*shape"):
        env.step(acts)
    acts = zeros(env)
    del acts["bird_3"]
    with pytest.raises(ValueError, match="missing.*bird_3"):
        env.step(acts)
    acts = zeros(env)
    acts["bird_99"] = np.zeros(1)
    with pytest.raises(ValueError, match="unknown.*bird_99"):
        env.step(acts)
    acts = zeros(env)
    acts["bird_2"] = "fast"
    with pytest.raises(ValueError, match="bird_2"):
        env.step(acts)
    with pytest.raises(ValueError, match="shape"):
        env.step_array(np.zeros(5))
    bad = np.zeros(27)
    bad[11] = np.nan
    with pytest.raises(ValueError, match="bird_11"):
        env.step_array(bad)
    # Scalars are accepted as (1,) actions; the env is still usable after the errors.
    env.step({a: 0.0 for a in env.agents})


def test_actions_are_clipped():
    env = parallel_env(L=3, a_max=0.5, T=0.0, J=0.0)
    env.reset(seed=0)
    env.step_array(np.full(27, 100.0))
    # One step of F = 0.5 v_hat from |v| = 1: |v| = 1 + 0.5 dt.
    np.testing.assert_allclose(np.linalg.norm(env.sim.vel, axis=1), 1.0 + 0.5 * 0.01)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"substeps": 0}, "substeps"),
        ({"max_cycles": -1}, "max_cycles"),
        ({"a_max": 0.0}, "a_max"),
        ({"w_drift": -1.0}, "w_drift"),
        ({"features": ["speed", "bogus"]}, "features"),
        ({"features": "alignment"}, "features"),
        ({"T": -0.1}, "T"),
        ({"L": 2}, "L"),
        ({"warm_start": "magic"}, "warm_start"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"obs_dtype": "int8"}, "obs_dtype"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field):
        parallel_env(**kwargs)


def test_every_env_yaml_loads_and_default_matches_dataclass():
    files = sorted((ROOT / "configs" / "env").glob("*.yaml"))
    assert files
    for f in files:
        cfg = FlockEnvConfig.from_yaml(f)
        assert cfg.N >= 27
    with open(ROOT / "configs" / "env" / "default.yaml") as fh:
        data = yaml.safe_load(fh)["env"]
    assert FlockEnvConfig.from_dict(data) == FlockEnvConfig()
    assert set(data) == set(FlockEnvConfig().to_dict())


# -------------------------------------------------------------- episode / reward
def test_truncation_and_instability_termination():
    env = parallel_env(L=3, max_cycles=5)
    env.reset(seed=0)
    for _k in range(5):
        _, _, term, trunc, _ = env.step(zeros(env))
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    with pytest.raises(RuntimeError):
        env.step_array(np.zeros(27))

    env = parallel_env(L=3, a_max=1e6, unstable_penalty=2.5)
    env.reset(seed=0)
    _, rew, term, trunc, info = env.step({a: np.array([1e6]) for a in env.agents})
    assert all(term.values()) and not any(trunc.values())
    assert info["bird_0"]["unstable"] is True
    assert rew["bird_0"] == pytest.approx(info["bird_0"]["team_reward"])
    assert info["bird_0"]["team_reward"] < -2.5 + 1.0
    assert np.all(np.isfinite(env.sim.vel))


def test_reward_components_match_their_definitions():
    env = parallel_env(
        L=4, corr_every=3, w_corr=2.0, w_drift=5.0, w_ind=0.7, T=0.05, corr_min_pairs=0.0
    )
    env.reset(seed=1)
    force = np.linspace(-1, 1, 64)
    for k in range(1, 10):
        obs, rew, term, trunc, info = env.step_array(force)
        v = np.asarray(env.sim.vel)
        s = np.linalg.norm(v, axis=1)
        assert info["mean_speed"] == pytest.approx(s.mean(), rel=1e-13)
        assert info["polarization"] == pytest.approx(polarization(v), rel=1e-12)
        drift = (s.mean() - 1.0) ** 2
        assert info["drift_penalty"] == pytest.approx(drift, rel=1e-9, abs=1e-18)
        if k % 3 == 0:
            assert info["xi_age"] == 0
            r, C = speed_correlation(env.sim.pos, env.sim.vel, env.sim.box, dr=0.25)
            assert info["xi"] == pytest.approx(correlation_length(r, C)[0])
        team = 2.0 * info["xi"] / 4 - 5.0 * info["drift_penalty"]
        assert info["team_reward"] == pytest.approx(team)
        np.testing.assert_allclose(rew, team - 0.7 * (s - 1.0) ** 2, rtol=1e-9, atol=1e-15)
        assert info["corr_term"] + info["drift_term"] == pytest.approx(team)
    _, _, _, _, infos = env.step({a: np.zeros(1) for a in env.agents})
    s = np.linalg.norm(env.sim.vel, axis=1)
    ind = [infos[f"bird_{i}"]["individual_penalty"] for i in range(64)]
    np.testing.assert_allclose(ind, (s - 1.0) ** 2, rtol=1e-9, atol=1e-18)
    assert infos["bird_0"]["individual_term"] == pytest.approx(-0.7 * np.mean((s - 1.0) ** 2))


def test_substeps_sample_and_hold_matches_engine():
    # Zero force held for 5 substeps is the engine without speed control.
    env = parallel_env(L=4, substeps=5, T=0.05, init="random")
    env.reset(seed=3)
    for _ in range(20):
        env.step_array(np.zeros(64))
    ref = Simulation(SimConfig(L=4, control="none", T=0.05, init="random"), seed=3).step(100)
    np.testing.assert_array_equal(env.sim.vel, ref.vel)
    assert env.sim.step_count == 100


def test_heterogeneous_v0_is_observed():
    env = parallel_env(L=4, v0=1.5, v0_spread=0.1)
    obs, _ = env.reset_array(seed=0)
    np.testing.assert_allclose(obs[:, 1], env.sim.v0 / 1.5, rtol=1e-6)
    np.testing.assert_allclose(obs[:, 0], 1.0, rtol=1e-6)  # lattice start: |v_i| = v0_i


# ------------------------------------------------------------------ warm start
def test_warm_start_snapshots_are_cached_and_reseeded(tmp_path):
    kw = dict(
        L=3,
        warm_start="marginal",
        warm_start_lam=0.1,
        warm_start_time=2.0,
        n_snapshots=2,
        snapshot_dir=str(tmp_path),
    )
    env = parallel_env(**kw)
    env.reset(seed=0, options={"snapshot_index": 1})
    snap = thermalised_state(env.config.warm_sim_config(), 200, 1, tmp_path)
    np.testing.assert_array_equal(env.sim.pos, snap.pos)
    assert len(list(tmp_path.glob("*.npz"))) == 1
    ref = Simulation(SimConfig(L=3, control="marginal", lam=0.1, T=0.01), seed=1).step(200)
    np.testing.assert_array_equal(ref.vel, snap.vel)
    # Same snapshot, different reset seeds: different noise afterwards.
    a, b = parallel_env(**kw), parallel_env(**kw)
    a.reset(seed=10, options={"snapshot_index": 0})
    b.reset(seed=11, options={"snapshot_index": 0})
    np.testing.assert_array_equal(a.sim.vel, b.sim.vel)
    a.step_array(np.zeros(27))
    b.step_array(np.zeros(27))
    assert not np.array_equal(a.sim.vel, b.sim.vel)
    with pytest.raises(ValueError, match="snapshot_index"):
        a.reset(options={"snapshot_index": 5})


def test_reset_from_given_state():
    env = parallel_env(L=3)
    state = Simulation(SimConfig(L=3, control="external", init="random"), seed=4).get_state()
    env.reset(seed=0, options={"state": state})
    np.testing.assert_array_equal(env.sim.pos, state.pos)


# -------------------------------------------------------------------- features
@pytest.mark.parametrize("L", [4, 7])
def test_local_features_match_a_direct_computation(L):
    env = parallel_env(
        L=L,
        init="random",
        T=0.1,
        features=["nbr_speed", "speed_diff", "alignment", "nbr_count"],
        obs_dtype="float64",
    )
    obs, _ = env.reset_array(seed=0)
    feats = env._features
    assert feats.brute == (L**3 <= BRUTE_MAX_N)
    for _step in range(60):  # the Verlet list is rebuilt on the way (flock drifts)
        obs, *_ = env.step_array(np.zeros(L**3))
    pos, vel = np.asarray(env.sim.pos), np.asarray(env.sim.vel)
    offsets, nbrs = adjacency(pos, env.box, 1.2)
    speed = np.linalg.norm(vel, axis=1)
    for i in range(0, L**3, 7):
        row = nbrs[offsets[i] : offsets[i + 1]]
        if len(row) == 0:
            continue
        w = vel[row].sum(0)
        expect = [
            speed[row].mean(),
            speed[i] - speed[row].mean(),
            vel[i] @ w / (np.linalg.norm(w) * speed[i]),
            min(len(row), 64) / 64,
        ]
        np.testing.assert_allclose(obs[i, 2:], expect, rtol=1e-10, atol=1e-12)


def test_verlet_features_equal_brute_force():
    rng = np.random.default_rng(0)
    box = np.full(3, 7.0)
    pos = rng.random((343, 3)) * 7
    vel = rng.normal(size=(343, 3))
    speed = np.linalg.norm(vel, axis=1)
    v0 = np.ones(343)
    fast = NeighbourFeatures(box, 1.2, 0.4, 343)
    slow = NeighbourFeatures(box, 1.2, 0.4, 343)
    slow.brute = True
    assert not fast.brute
    np.testing.assert_array_equal(
        fast.compute(pos, vel, speed, v0), slow.compute(pos, vel, speed, v0).copy()
    )


def test_topological_features_use_n_c_neighbours():
    env = parallel_env(L=4, interaction="topological", n_c=5, init="random")
    obs, _ = env.reset_array(seed=0)
    np.testing.assert_allclose(obs[:, 4], 5 / 64, rtol=1e-6)


# ------------------------------------------------------------------- rendering
def test_render_modes_and_gif(tmp_path):
    env = parallel_env(L=4, render_mode="rgb_array", render_size=96)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (96, 96, 3) and img.dtype == np.uint8
    assert (img != 255).any()
    human = parallel_env(L=3, render_mode="human")
    human.reset(seed=0)
    assert human.render() is None  # headless: documented no-op
    human.close()
    frame = render_frame(np.zeros((1, 3)) + 1.5, np.array([[1.0, 0, 0]]), np.full(3, 3.0), 40)
    assert frame.shape == (40, 40, 3)
    path = record_episode(
        env, lambda obs: np.zeros(len(obs)), tmp_path / "ep.gif", steps=4, every=2
    )
    assert path.exists() and path.stat().st_size > 100
    with pytest.raises(ValueError):
        write_gif([], tmp_path / "none.gif")


def test_sparse_correlation_bins_are_ignored():
    # A clustered flock has a few pairs below the nearest-neighbour distance; their
    # bin of C(r) is noise and, when negative, turns eq. (17) into xi = 0.
    rng = np.random.default_rng(0)
    env = parallel_env(L=6, corr_min_pairs=0.1)
    env.reset(seed=0)
    state = env.sim.get_state()
    state.pos[1] = state.pos[0] + 0.05  # one close pair in the first bin
    state.vel[:] *= 1.0 + 0.01 * rng.standard_normal((216, 1))
    state.vel[0] *= 1.02
    state.vel[1] *= 0.98  # anti-correlated close pair: negative first bin
    env.reset(seed=0, options={"state": state})
    plain = parallel_env(L=6, corr_min_pairs=0.0)
    plain.reset(seed=0, options={"state": state})
    assert plain.episode.xi == 0.0  # the artefact
    assert env.episode.xi > 0.3
