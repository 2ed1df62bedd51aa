"""State-only episodes (``state_only=True``): no ``xi``, no rewards, the same trajectory.

The env's reset option ``state_only`` and the rollout drivers' ``state_only`` run an
episode for its end state alone (a policy's burn-in): the end state, the observations the
policy saw and the step count must be those of the ordinary episode bit for bit, through
the env's own step and the lock-step bookkeeping alike, and ``xi`` is never computed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flockenv.env.flock import FlockParallelEnv
from flockenv.rollout import STATE_ONLY_KEYS, HalfMeans, run_episode, run_episodes_batched


class Recorder:
    """A speed law of the observations that keeps every observation it was shown."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(obs))
        return 0.3 * (1.0 - obs[:, 0].astype(np.float64)) + 0.01 * obs[:, -1]


def _env(**kw) -> FlockParallelEnv:
    base = {"L": 3, "max_cycles": 23, "corr_every": 4, "substeps": 2, "drift_tau": 2.0}
    return FlockParallelEnv(**{**base, **kw})


def _state(env):
    s = env.sim.get_state()
    return (s.pos.tobytes(), s.vel.tobytes(), s.speed_force.tobytes(), s.step, repr(s.key))


def test_the_env_option_gives_the_same_steps_without_xi_or_rewards(xi_calls):
    calls = xi_calls
    ref, quiet = _env(), _env()
    obs_r, _ = ref.reset_array(seed=3)
    assert len(calls) == 1
    obs_q, info = quiet.reset_array(seed=3, options={"state_only": True})
    assert len(calls) == 1 and math.isnan(quiet.episode.xi) and quiet.episode.state_only
    assert info == {"t": 0.0, "cycle": 0, "unstable": False}
    for _ in range(23):
        assert obs_q.tobytes() == obs_r.tobytes()
        a = 0.2 * (1.0 - obs_r[:, 0].astype(np.float64))
        obs_r, _, term_r, trunc_r, _ = ref.step_array(a)
        obs_q, rew, term_q, trunc_q, info = quiet.step_array(a)
        assert np.isnan(rew).all() and set(info) == {"t", "cycle", "unstable"}
        assert (term_q, trunc_q) == (term_r, trunc_r)
        assert _state(quiet) == _state(ref)
        assert quiet.episode.cycle == ref.episode.cycle
    assert trunc_q and len(calls) == 1 + 23 // 4
    # The next reset is an ordinary one, whatever the previous episode was.
    for e in (ref, quiet):
        e.reset_array(seed=4)
    assert not quiet.episode.state_only and quiet.episode.xi == ref.episode.xi


def test_the_option_takes_a_bool_only():
    with pytest.raises(ValueError, match="state_only"):
        _env().reset_array(seed=0, options={"state_only": 1})


@pytest.mark.parametrize("kw", [{}, {"credit": "difference", "corr_method": "exact"}])
def test_run_episode_state_only_ends_where_the_scored_episode_ends(kw):
    # The default flock is served by the lock-step bookkeeping; difference credit is not
    # (its env's own step_array runs on the batch's view).
    scored, quiet = Recorder(), Recorder()
    env_s, env_q = _env(**kw), _env(**kw)
    rec_s = run_episode(scored, env_s, seed=5, accumulators=(HalfMeans(23),))
    rec_q = run_episode(quiet, env_q, seed=5, state_only=True)
    assert tuple(rec_q) == STATE_ONLY_KEYS
    assert rec_q == {k: rec_s[k] for k in STATE_ONLY_KEYS}
    assert _state(env_q) == _state(env_s)
    assert [o.tobytes() for o in quiet.seen] == [o.tobytes() for o in scored.seen]
    # Batched, with a flock that becomes unstable (full thrust) and one of another size.
    envs = [_env(**kw), _env(**kw, max_speed_factor=1.5), _env(**kw, L=4)]
    pols = [Recorder(), lambda obs: np.full(len(obs), 5.0), Recorder()]
    recs = run_episodes_batched(pols, envs, [5, 6, 7], state_only=True)
    ends = [_state(e) for e in envs]
    singles = [_env(**kw), _env(**kw, max_speed_factor=1.5), _env(**kw, L=4)]
    for b, (pol, env) in enumerate(zip(pols, singles, strict=True)):
        one = run_episode(pol if b == 1 else Recorder(), env, seed=5 + b)
        assert recs[b] == {k: one[k] for k in STATE_ONLY_KEYS}
        assert ends[b] == _state(env)
    assert recs[1]["terminated"] and not recs[0]["terminated"]
    assert [o.tobytes() for o in pols[0].seen] == [o.tobytes() for o in scored.seen]


def test_state_only_takes_no_accumulators():
    with pytest.raises(ValueError, match="accumulators"):
        run_episode(Recorder(), _env(), seed=0, accumulators=(HalfMeans(4),), state_only=True)
    with pytest.raises(ValueError, match="half_steps"):
        run_episodes_batched([Recorder()], [_env()], [0], half_steps=[4], state_only=True)
