"""A policy's burn-in runs state-only: no ``xi``, records bitwise those of the scored burn-in.

:func:`baselines.evaluate.run.run_policy` and :func:`~baselines.evaluate.run.run_policy_batch`
use only the burn-in's end state (and, should it become unstable, its record), so they
run it without ``xi`` and rewards; ``burn_in_xi=True`` keeps the scored burn-in they ran
before, the reference here. A short ``flock_v2`` evaluation (the overrides of
``benchmarks/bench_es_fitness.py --quick``, halved, and a shorter warm start), both sizes,
two polynomial laws on two seeds; a law that blows up in the burn-in; a factory policy.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.es.fitness import Evaluator, PolyFamily, warm_start
from agents.laws import PolynomialLaw
from baselines.evaluate import run as eval_run

OVERRIDES = [
    "episode.min_steps=100",
    "episode.max_steps=100",
    "thermalize.policy_time=10",
    "thermalize.min_time=10",
    "thermalize.marginal_time=10",
]
SEEDS = [990000, 990001]  # benchmark seeds: never an evaluation or ES seed
EPISODE, BURN, EVERY = 100, 100, 10  # env steps (substeps 10) and flock_v2's corr_every


def _stable(rec):
    return {k: v for k, v in rec.items() if not k.startswith("wall_")}


def _same(a, b):
    # Bitwise: repr round-trips every float exactly (and NaN as nan).
    assert repr([_stable(r) for r in a]) == repr([_stable(r) for r in b])


def blow_up(obs):
    """Full thrust on every bird: the speed passes 20 v0 within the burn-in."""
    return np.full(len(obs), 0.5)


def law_factory(env):
    """A factory policy (its first parameter is ``env``): it might read the env's xi."""
    return PolynomialLaw(np.array([0.0, 0.0, 0.08]), v0=float(env.config.v0))


def _jobs(make):
    # The policy jobs of the short evaluation of make(v0)'s policies, warm starts cached.
    ev = Evaluator("configs/eval/flock_v2.yaml", OVERRIDES, workers=1)
    jobs = [j for j in eval_run.make_jobs(ev.config(make(ev.v0), SEEDS)) if "policy" in j]
    for env in {(j["size"], j["seed"]): j["env"] for j in jobs}.values():
        warm_start(env)
    return jobs


@pytest.fixture(scope="module")
def jobs():
    fam = PolyFamily()
    js = _jobs(lambda v0: [fam.policy(np.array([0.0, 0.0, 0.08]), v0), fam.policy([0.1], v0)])
    assert sorted({j["N"] for j in js}) == [27, 1024] and len(js) == 8
    assert {j["burn_in_physics_steps"] for j in js} == {BURN * 10}
    return js


def _by_size(jobs):
    return [[j for j in jobs if j["N"] == n] for n in (27, 1024)]


@pytest.fixture(scope="module")
def scored(jobs):
    """The records of the scored burn-in (as before), one run_policy per job."""
    return [eval_run.run_policy(j, burn_in_xi=True) for j in jobs]


def test_run_policy_records_are_those_of_the_scored_burn_in(jobs, scored):
    new = [eval_run.run_policy(j) for j in jobs]
    _same(new, scored)
    assert not any(r["burn_in_terminated"] for r in new)
    assert {r["steps"] for r in new} == {EPISODE} and {r["burn_in_steps"] for r in new} == {BURN}


def test_run_policy_batch_records_are_those_of_the_scored_burn_in(jobs, scored):
    # The scored lock-step batch is bitwise one run_policy per job (tested with the
    # batches): the long boxes are compared with the latter only, to save their time.
    for n, group in zip((27, 1024), _by_size(jobs), strict=True):
        old = [r for j, r in zip(jobs, scored, strict=True) if j["N"] == n]
        _same(eval_run.run_policy_batch(group), old)
        if n == 27:
            _same(eval_run.run_policy_batch(group, burn_in_xi=True), old)


def test_the_burn_in_computes_no_xi(jobs, xi_calls):
    calls = xi_calls
    small = _by_size(jobs)[0]
    # The episode's reset and its refreshes only; the scored burn-in adds as many again.
    per_episode = 1 + EPISODE // EVERY
    eval_run.run_policy(small[0])
    assert len(calls) == per_episode
    eval_run.run_policy(small[0], burn_in_xi=True)
    assert len(calls) == per_episode + (1 + BURN // EVERY + per_episode)
    calls.clear()
    eval_run.run_policy_batch(small)
    assert len(calls) == len(small) * per_episode
    calls.clear()
    eval_run.run_policy_batch(small, burn_in_xi=True)
    assert len(calls) == len(small) * (1 + BURN // EVERY + per_episode)


def test_an_unstable_burn_in_is_scored_as_before():
    # Its record is the burn-in's: rerun, scored, the same steps; the other runs of the
    # batch go on to their episodes.
    law = PolyFamily().policy(np.array([0.0, 0.0, 0.08]), 0.1)
    jobs = [j for j in _jobs(lambda v0: [blow_up, law]) if j["N"] == 27]
    jobs = [j for j in jobs if j["label"] == "c0"] + [j for j in jobs if j["label"] == "c1"]
    new = [eval_run.run_policy(j) for j in jobs]
    _same(new, [eval_run.run_policy(j, burn_in_xi=True) for j in jobs])
    assert [r["burn_in_terminated"] for r in new] == [True, True, False, False]
    assert 0 < new[0]["steps"] < BURN and new[0]["n_xi"] > 0
    _same(eval_run.run_policy_batch(jobs), new)
    _same(eval_run.run_policy_batch(jobs, burn_in_xi=True), new)


def test_a_factory_policy_burns_in_scored(xi_calls):
    # A factory's policy holds the env and could read its xi: its burn-in keeps it.
    (job,) = [j for j in _jobs(lambda v0: [law_factory]) if j["N"] == 27 and j["seed"] == SEEDS[0]]
    calls = xi_calls
    calls.clear()  # count from here, as before
    rec = eval_run.run_policy(job)
    scored = 1 + BURN // EVERY + 1 + EPISODE // EVERY
    assert len(calls) == scored
    _same([rec], [eval_run.run_policy(job, burn_in_xi=True)])
    calls.clear()
    _same(eval_run.run_policy_batch([job, job]), [rec, rec])
    assert len(calls) == 2 * scored
