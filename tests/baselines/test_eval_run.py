"""The evaluation's runs: one episode through flockenv.rollout, all jobs through run_jobs."""

import json
from pathlib import Path

import pytest

from baselines.evaluate import run as eval_run
from baselines.evaluate.config import load_config
from flockenv.env.config import FlockEnvConfig
from flockenv.env.flock import FlockParallelEnv

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "tests/configs/eval/quick.yaml"

RECORD_KEYS = [
    "label",
    "controller",
    "param",
    "L",
    "N",
    "size",
    "seed",
    "steps",
    "episode_time",
    "therm_time",
    "therm_target",
    "therm_capped",
    "reward",
    "corr_term",
    "drift_term",
    "drift_penalty",
    "s_over_v0",
    "s_std",
    "phi",
    "xi_over_L",
    "n_xi",
    "s_first_half",
    "s_second_half",
    "xi_first_half",
    "xi_second_half",
    "nn_mean_end",
    "terminated",
    "wall_thermalize",
    "wall_episode",
]


def tiny(tmp_path, *extra):
    return load_config(
        QUICK,
        [
            f"output={tmp_path / 'out'}",
            f"cache_dir={tmp_path / 'cache'}",
            "controllers=[{name: marginal, lam: 0.1}, {name: zero}]",
            "sizes=[3]",
            "seeds=[2, 0]",
            "episode.min_steps=40",
            "episode.max_steps=40",
            *extra,
        ],
    )


def reset_xi(job):
    env = FlockParallelEnv(FlockEnvConfig.from_dict(job["env"]))
    return env.reset_array(seed=job["seed"])[1]["xi_over_L"]


def test_run_all_keeps_job_order_and_logs_strict_json(tmp_path):
    cfg = tiny(tmp_path)
    jobs = eval_run.make_jobs(cfg)
    records = eval_run.run_all(cfg, progress=False)
    ident = [(r["label"], r["size"], r["seed"]) for r in records]
    assert ident == [(j["label"], j["size"], j["seed"]) for j in jobs]
    assert all(list(r) == RECORD_KEYS for r in records)
    assert all(r["steps"] == 40 and not r["terminated"] for r in records)

    def no_nan(token):
        raise AssertionError(f"non-JSON constant {token} in runs.jsonl")

    lines = (tmp_path / "out" / "runs.jsonl").read_text().splitlines()
    logged = [json.loads(line, parse_constant=no_nan) for line in lines]
    assert len(logged) == len(jobs)
    zero = next(r for r in logged if r["controller"] == "zero")
    assert zero["param"] is None  # NaN (no parameter) is written as null
    assert sorted((r["label"], r["seed"]) for r in logged) == sorted(
        (r["label"], r["seed"]) for r in records
    )


def test_a_half_without_xi_refresh_scores_the_value_in_force(tmp_path):
    # corr_every = 30 over 40 steps: one refresh (step 30), none in the first half. A
    # seed whose reset xi is not 0 makes the check meaningful (the old code scored this
    # half 0.0).
    jobs = eval_run.make_jobs(tiny(tmp_path, "env.corr_every=30"))
    job = next(j for j in jobs if reset_xi(j) > 0)
    rec = eval_run.run_one(job)
    at_reset = reset_xi(job)
    assert rec["n_xi"] == 1
    assert rec["xi_first_half"] == at_reset
    assert rec["xi_second_half"] == rec["xi_over_L"] != at_reset


def test_an_episode_without_xi_refresh_scores_the_reset_value(tmp_path):
    jobs = eval_run.make_jobs(tiny(tmp_path, "env.corr_every=1000"))
    job = next(j for j in jobs if reset_xi(j) > 0)  # as above: a reset xi other than 0
    rec = eval_run.run_one(job)
    at_reset = reset_xi(job)
    assert rec["n_xi"] == 0
    assert rec["xi_over_L"] == rec["xi_first_half"] == rec["xi_second_half"] == at_reset
    w_corr = FlockEnvConfig.from_dict(job["env"]).w_corr
    assert rec["corr_term"] == pytest.approx(w_corr * at_reset)


def test_two_workers_give_the_same_records_in_the_same_order(tmp_path):
    def strip(records):
        return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]

    one = strip(eval_run.run_all(tiny(tmp_path), progress=False))
    two_cfg = tiny(tmp_path, "workers=2", f"output={tmp_path / 'out2'}")
    two = strip(eval_run.run_all(two_cfg, progress=False))
    assert repr(two) == repr(one)  # repr: the zero controller's NaN param compares equal
    assert len((tmp_path / "out2" / "runs.jsonl").read_text().splitlines()) == len(two)


def _strip_wall(records):
    return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]


@pytest.mark.parametrize("extra", [(), ("env.corr_every=30",)])
def test_batched_evaluation_gives_the_records_of_one_at_a_time(tmp_path, extra):
    # Two sizes, three seeds, two controllers: batches of 4 mix controllers and seeds,
    # never sizes, and the last batch of each size is short.
    over = ["sizes=[3, 4]", "seeds=[2, 0, 5]", *extra]
    one = eval_run.run_all(tiny(tmp_path, *over), progress=False)
    cfg = tiny(tmp_path, *over, "batch=4", f"output={tmp_path / 'batched'}")
    got = eval_run.run_all(cfg, progress=False)
    assert repr(_strip_wall(got)) == repr(_strip_wall(one))
    assert all(list(r) == RECORD_KEYS for r in got)
    logged = (tmp_path / "batched" / "runs.jsonl").read_text().splitlines()
    assert len(logged) == len(got) == 12


def test_batches_group_one_size_and_keep_job_order(tmp_path):
    jobs = eval_run.make_jobs(tiny(tmp_path, "sizes=[3, 4]", "seeds=[2, 0, 5]"))
    groups = eval_run.batches(jobs, 4)
    assert sorted(i for g in groups for i in g) == list(range(len(jobs)))
    assert [len(g) for g in groups] == [4, 2, 4, 2]
    for g in groups:
        assert len({(jobs[i]["N"], jobs[i]["steps"]) for i in g}) == 1
        assert g == sorted(g)
    assert [g[0] for g in groups] == sorted(g[0] for g in groups)
    # Bigger flocks than max_n: one job per batch.
    split = eval_run.batches(jobs, 4, max_n=27)
    assert sorted(len(g) for g in split) == [1] * 6 + [2, 4]
    assert all(jobs[g[0]]["N"] == 27 for g in split if len(g) > 1)
    assert eval_run.batches(jobs, 1) == [[i] for i in range(len(jobs))]


@pytest.mark.parametrize("bad", ["batch=0", "batch=true", "batch=2.5", "batch_max_n=0"])
def test_a_bad_batch_size_names_the_field(tmp_path, bad):
    from flockenv.config import ConfigError

    with pytest.raises(ConfigError, match=bad.split("=")[0] + "="):
        tiny(tmp_path, bad)
