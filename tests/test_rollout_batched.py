"""run_episodes_batched: every record bitwise the record of run_episode on that env alone."""

from __future__ import annotations

import numpy as np
import pytest

from agents.laws import make_law
from flockenv.env.batch import LockstepBookkeeping
from flockenv.env.config import FlockEnvConfig
from flockenv.env.flock import FlockParallelEnv
from flockenv.rollout import HalfMeans, run_episode, run_episodes_batched
from flockenv.sim import Simulation


def _push(n_force: float):
    # Speeds run past max_speed_factor * v0: the episode ends early as unstable.
    return lambda obs: np.full((obs.shape[0], 1), n_force)


@pytest.fixture(scope="module")
def configs(tmp_path_factory):
    cache = str(tmp_path_factory.mktemp("snapshots"))
    warm = {
        "T": 0.05,
        "warm_start": "marginal",
        "warm_start_lam": 0.1,
        "warm_start_time": 1.0,
        "n_snapshots": 2,
        "snapshot_dir": cache,
    }
    return [
        # 27 birds from a snapshot, xi refreshed every 3 steps.
        {"L": 3, "max_cycles": 12, "corr_every": 3, **warm},
        # 64 birds from a snapshot, two substeps.
        {"L": 4, "max_cycles": 9, "corr_every": 4, "substeps": 2, **warm},
        # 27 birds, lattice start, blows up under a strong push.
        {"L": 3, "max_cycles": 40, "max_speed_factor": 1.3, "dt": 0.02, "a_max": 1000.0},
        # 64 birds, a drift moving average and an individual term.
        {"L": 4, "max_cycles": 10, "T": 0.2, "drift_tau": 2.0, "w_ind": 0.5, "corr_every": 2},
        # 27 birds, a runaway law (negative coefficient: speeds above v0 accelerate).
        {"L": 3, "max_cycles": 60, "max_speed_factor": 1.3, "a_max": 1000.0, "T": 0.3},
    ]


def _policies(v0: float):
    return [
        make_law("poly", [0.3, -0.1], v0=v0),
        make_law("poly", [0.8], v0=v0),
        _push(5.0),
        make_law("poly", [0.0, 0.5, 0.2], v0=v0),
        make_law("poly", [-200.0], v0=v0),
    ]


def _options(cfg: dict, b: int):
    return {"snapshot_index": b % 2} if "warm_start" in cfg else None


def _reference(cfgs, policies, seeds):
    out = []
    for b, (cfg, pol, seed) in enumerate(zip(cfgs, policies, seeds, strict=True)):
        env = FlockParallelEnv(FlockEnvConfig.from_dict(cfg))
        out.append(run_episode(pol, env, seed=seed, options=_options(cfg, b)))
    return out


def _assert_records_equal(got, want):
    assert len(got) == len(want)
    for b, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g.keys() == w.keys(), b
        for key in w:
            # Bitwise: equal values and types (NaN only where the reference has NaN).
            assert type(g[key]) is type(w[key]), (b, key)
            assert np.array_equal(g[key], w[key], equal_nan=True), (b, key, g[key], w[key])


def _record_served(monkeypatch) -> set[int]:
    """The flocks the vectorised bookkeeping serves, collected over the episodes."""
    served: set[int] = set()
    real_step = LockstepBookkeeping.step

    def recording(self, flocks, obs):
        served.update(flocks)
        return real_step(self, flocks, obs)

    monkeypatch.setattr(LockstepBookkeeping, "step", recording)
    return served


@pytest.mark.parametrize("seeds", [[0, 1, 2, 3, 4], [11, 7, 11, 5, 123456789]])
def test_batched_records_are_bitwise_run_episode(configs, seeds, monkeypatch):
    served = _record_served(monkeypatch)
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in configs]
    policies = _policies(envs[0].config.v0)
    got = run_episodes_batched(
        policies, envs, seeds, [_options(c, b) for b, c in enumerate(configs)]
    )
    want = _reference(configs, _policies(envs[0].config.v0), seeds)
    _assert_records_equal(got, want)
    assert served == {0, 1, 2, 3, 4}  # every flock took the vectorised step
    # Episodes end at different steps, two of them early on an instability.
    assert [r["N"] for r in got] == [27, 64, 27, 64, 27]
    assert got[2]["terminated"] and got[2]["steps"] < 40
    assert got[4]["terminated"] and got[4]["steps"] < 60
    assert not got[0]["terminated"] and got[0]["truncated"] and got[0]["steps"] == 12
    assert got[1]["steps"] == 9 and got[3]["steps"] == 10
    # Each env holds its own Simulation again and runs alone exactly afterwards.
    assert all(type(e.sim) is Simulation for e in envs)
    again = run_episode(policies[1], envs[1], seed=seeds[1], options=_options(configs[1], 1))
    _assert_records_equal([again], [want[1]])


def test_envs_are_reusable_across_batched_calls(configs):
    cfgs = [configs[0], configs[0], configs[1]]
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in cfgs]
    v0 = envs[0].config.v0
    pols = [make_law("poly", [x], v0=v0) for x in (0.1, 0.5, 0.9)]
    opts = [{"snapshot_index": b % 2} for b in range(3)]
    first = run_episodes_batched(pols, envs, [3, 4, 5], opts)
    second = run_episodes_batched(pols, envs, [3, 4, 5], opts)
    _assert_records_equal(second, first)
    ref = [
        run_episode(p, FlockParallelEnv(FlockEnvConfig.from_dict(c)), seed=s, options=o)
        for p, c, s, o in zip(pols, cfgs, [3, 4, 5], opts, strict=True)
    ]
    _assert_records_equal(first, ref)


def test_flock_the_vectorised_step_cannot_serve_takes_its_own_step_array(monkeypatch):
    # Difference credit (per-bird counterfactual rewards): not vectorised, so that env
    # runs its own step_array on its view of the batch -- still exact.
    cfgs = [
        {"L": 3, "max_cycles": 8, "credit": "difference", "T": 0.1},
        {"L": 3, "max_cycles": 6, "T": 0.1},
        {"L": 4, "max_cycles": 7, "credit": "difference", "corr_every": 2},
    ]
    pols = [make_law("poly", [0.4], v0=1.0), make_law("poly", [0.2], v0=1.0), _push(0.05)]
    seeds = [1, 2, 3]
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in cfgs]
    calls = {"n": 0}
    real = envs[0].step_array

    def counting(actions):
        calls["n"] += 1
        return real(actions)

    envs[0].step_array = counting  # replaced on the instance: also not vectorised
    served = _record_served(monkeypatch)
    got = run_episodes_batched(pols, envs, seeds)
    assert calls["n"] == 8
    assert served == {1}
    want = [
        run_episode(p, FlockParallelEnv(FlockEnvConfig.from_dict(c)), seed=s)
        for p, c, s in zip(pols, cfgs, seeds, strict=True)
    ]
    _assert_records_equal(got, want)


def test_bad_inputs_name_the_env():
    cfgs = [{"L": 3, "max_cycles": 3}, {"L": 3, "max_cycles": 3, "features": ["speed"]}]
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in cfgs]
    zero = _push(0.0)
    with pytest.raises(ValueError, match=r"envs\[1\]\.config\.features"):
        run_episodes_batched([zero, zero], envs, [0, 1])
    env = envs[0]
    with pytest.raises(ValueError, match=r"envs\[1\] is envs\[0\]"):
        run_episodes_batched([zero, zero], [env, env], [0, 1])
    with pytest.raises(ValueError, match="one of each"):
        run_episodes_batched([zero], [env], [0, 1])
    other = FlockParallelEnv(FlockEnvConfig.from_dict(cfgs[0]))
    with pytest.raises(ValueError, match=r"envs\[1\].*not finite"):
        run_episodes_batched([zero, _push(np.nan)], [env, other], [0, 1])
    with pytest.raises(ValueError, match=r"envs\[0\].*shape"):
        run_episodes_batched([lambda o: np.zeros(3), zero], [env, other], [0, 1])
    assert run_episodes_batched([], [], []) == []
    # After an error the envs still run alone exactly.
    rec = run_episode(zero, env, seed=5)
    ref = run_episode(zero, FlockParallelEnv(FlockEnvConfig.from_dict(cfgs[0])), seed=5)
    _assert_records_equal([rec], [ref])


@pytest.mark.parametrize("half_of", [[12, 9, 40, 10, 60], [5, 2, 13, 1, 0], [30, 30, 30, 30, 30]])
def test_half_means_are_bitwise_those_of_run_episode(configs, half_of):
    # HalfMeans(steps) split at steps // 2: mid-episode, at a refresh, before the first
    # step, past the end (second half never opens), and in episodes that end early.
    seeds = [6, 5, 4, 3, 2]
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in configs]
    v0 = envs[0].config.v0
    opts = [_options(c, b) for b, c in enumerate(configs)]
    got = run_episodes_batched(_policies(v0), envs, seeds, opts, half_steps=half_of)
    want = []
    for b, (cfg, pol) in enumerate(zip(configs, _policies(v0), strict=True)):
        env = FlockParallelEnv(FlockEnvConfig.from_dict(cfg))
        acc = (HalfMeans(half_of[b]),)
        want.append(run_episode(pol, env, seed=seeds[b], options=opts[b], accumulators=acc))
    _assert_records_equal(got, want)
    assert "xi_second_half" in got[0]


def test_half_means_of_a_flock_on_its_own_step_array():
    cfgs = [
        {"L": 3, "max_cycles": 9, "credit": "difference", "T": 0.1, "corr_every": 4},
        {"L": 3, "max_cycles": 9, "T": 0.1, "corr_every": 4},
    ]
    pols = [make_law("poly", [0.4], v0=1.0), make_law("poly", [0.2], v0=1.0)]
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in cfgs]
    got = run_episodes_batched(pols, envs, [1, 2], half_steps=[9, 9])
    want = [
        run_episode(
            p, FlockParallelEnv(FlockEnvConfig.from_dict(c)), seed=s, accumulators=(HalfMeans(9),)
        )
        for p, c, s in zip(pols, cfgs, [1, 2], strict=True)
    ]
    _assert_records_equal(got, want)
    env = FlockParallelEnv(FlockEnvConfig.from_dict(cfgs[1]))
    with pytest.raises(ValueError, match="half_steps"):
        run_episodes_batched([pols[0]], [env], [0], half_steps=[1, 2])


def test_stacked_policies_give_the_records_of_their_own_calls(configs, monkeypatch):
    # Policies that share a stack key (same law family, degree and v0; the evaluation's
    # CheckedPolicy wrapper keys apart from a bare law) take one stack_forces call per
    # step for all their running flocks; the records must be bitwise those of each
    # policy called alone, and a policy is called alone only while no other flock of
    # its group runs. Groups: A = poly degree 2 (flocks 0, 2; flock 2 runs away early,
    # so A shrinks mid-episode), B = checked poly degree 2 (1, 5), C = linear (3, 4),
    # and a lone marginal (6) and zero (7).
    from baselines.controllers import LinearController, MarginalController, ZeroController
    from baselines.policy_spec import CheckedPolicy
    from flockenv.rollout import stack_key

    cfgs = [configs[0], configs[1], configs[4], configs[0], configs[3], configs[1], configs[0]]
    cfgs.append(configs[3])
    v0 = FlockEnvConfig.from_dict(cfgs[0]).v0

    def make():
        return [
            make_law("poly", [0.3, -0.1], v0=v0),
            CheckedPolicy(make_law("poly", [0.5, 0.2], v0=v0), "poly b"),
            make_law("poly", [-200.0, 0.0], v0=v0),
            LinearController(0.1, v0=v0),
            LinearController(0.3, v0=v0),
            CheckedPolicy(make_law("poly", [0.1, 0.1], v0=v0), "poly c"),
            MarginalController(0.01, v0=v0),
            ZeroController(),
        ]

    policies = make()
    keys = [stack_key(p) for p in policies]
    assert keys[0] == keys[2] and keys[1] == keys[5] and keys[3] == keys[4]
    assert len({keys[0], keys[1], keys[3], keys[6], keys[7]}) == 5
    assert stack_key(lambda o: o) is None
    seeds = [3, 4, 5, 6, 7, 8, 9, 10]
    opts = [_options(c, b) for b, c in enumerate(cfgs)]
    calls = {"stack": 0, "alone": 0}
    law_type = type(policies[0])
    real_stack, real_call = law_type.stack_forces, law_type.__call__

    def counting_stack(self, pols, obs):
        calls["stack"] += 1
        return real_stack(self, pols, obs)

    def counting_call(self, obs):
        calls["alone"] += 1
        return real_call(self, obs)

    monkeypatch.setattr(law_type, "stack_forces", counting_stack)
    monkeypatch.setattr(law_type, "__call__", counting_call)
    envs = [FlockParallelEnv(FlockEnvConfig.from_dict(c)) for c in cfgs]
    got = run_episodes_batched(policies, envs, seeds, opts)
    monkeypatch.undo()
    steps = [r["steps"] for r in got]
    assert got[2]["terminated"] and steps[2] < steps[0]
    assert calls["stack"] == steps[2] + min(steps[1], steps[5])
    assert calls["alone"] == steps[0] - steps[2] + abs(steps[1] - steps[5])
    want = _reference(cfgs, make(), seeds)
    _assert_records_equal(got, want)
