"""An interrupted evaluation resumes in its output folder and loses no finished run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines import evaluate
from baselines.evaluate import run as eval_run
from flockenv.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "tests/configs/eval/quick.yaml"
#: Two controllers and a policy on two sizes and two seeds: 12 runs, the 3^3 ones in
#: lock-step batches of two.
ARGS = [
    "controllers=[{name: marginal, lam: 0.1}, {name: linear, g: 0.1}]",
    "sizes=[3, [4, 3, 3]]",
    "seeds=[0, 1]",
    "episode.min_steps=20",
    "episode.max_steps=20",
    "thermalize.policy_time=0.2",
    "batch=2",
]
WALL = ("wall_thermalize", "wall_episode", "wall_burn_in")


def _cfg(tmp_path, extra=()):
    args = [*ARGS, f"cache_dir={tmp_path / 'c'}", f"output={tmp_path / 'o'}", *extra]
    return evaluate.load_config(QUICK, args, policies=["baseline:linear:g=0.3"])


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.keys() == y.keys()
        for k in x:
            if k in WALL:
                continue
            assert type(x[k]) is type(y[k]), (k, x[k], y[k])
            if isinstance(x[k], float):
                assert np.array_equal(x[k], y[k], equal_nan=True), (k, x[k], y[k])
            else:
                assert x[k] == y[k], (k, x[k], y[k])


def test_a_resumed_evaluation_runs_only_what_was_missing(tmp_path, monkeypatch):
    full = eval_run.run_all(_cfg(tmp_path), progress=False)
    assert len(full) == 12
    # Interrupt a fresh evaluation after its third batch (as a kill would: the records
    # of the finished batches are on disk, the rest never ran).
    real = eval_run._run_group
    calls = []

    def dying(group):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append([eval_run.job_key(j) for j in group])
        return real(group)

    monkeypatch.setattr(eval_run, "_run_group", dying)
    with pytest.raises(KeyboardInterrupt):
        eval_run.run_all(_cfg(tmp_path), progress=False)
    done_before = [json.loads(x) for x in (tmp_path / "o" / "runs.jsonl").read_text().splitlines()]
    assert len(done_before) == sum(len(c) for c in calls) > 0
    # The resume runs only the other batches and returns every record, equal to the
    # uninterrupted evaluation's (wall times aside), in make_jobs order.
    ran = []

    def counting(group):
        ran.append([eval_run.job_key(j) for j in group])
        return real(group)

    monkeypatch.setattr(eval_run, "_run_group", counting)
    resumed = eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)
    _same(resumed, full)
    keys_before = {eval_run.job_key(r) for r in done_before}
    ran_keys = {k for g in ran for k in g}
    assert ran_keys.isdisjoint(keys_before) and len(ran_keys) + len(keys_before) == 12
    # The log now holds every run once.
    log = [json.loads(x) for x in (tmp_path / "o" / "runs.jsonl").read_text().splitlines()]
    assert sorted(eval_run.job_key(r) for r in log) == sorted(eval_run.job_key(r) for r in full)
    # A second resume has nothing left to run.
    ran.clear()
    again = eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)
    assert ran == [] and len(again) == 12
    _same(again, full)


def test_resume_refuses_the_runs_of_other_jobs(tmp_path):
    eval_run.run_all(_cfg(tmp_path), progress=False)
    for change in (["seeds=[0, 2]"], ["episode.max_steps=21", "episode.min_steps=21"]):
        with pytest.raises(ConfigError, match="belong to other jobs"):
            eval_run.run_all(_cfg(tmp_path, change), progress=False, resume=True)
    # A changed policy file changes the jobs too.
    law = tmp_path / "law.json"
    law.write_text(
        json.dumps(
            {
                "format": "flockenv-law/1",
                "family": "poly",
                "v0": 0.1,
                "params": [0.1],
                "options": {},
                "meta": {},
            }
        )
    )
    args = [*ARGS, f"cache_dir={tmp_path / 'c'}", f"output={tmp_path / 'p'}"]
    cfg = evaluate.load_config(QUICK, args, policies=[str(law)])
    fp = eval_run.jobs_fingerprint(eval_run.make_jobs(cfg))
    law.write_text(law.read_text().replace("[0.1]", "[0.2]"))
    assert eval_run.jobs_fingerprint(eval_run.make_jobs(cfg)) != fp
    # A folder without the jobs file (an older flockenv's) is refused, not mixed in.
    (tmp_path / "o" / eval_run.JOBS_FILE).unlink()
    with pytest.raises(ConfigError, match="no readable eval_jobs.json"):
        eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)


def test_resume_in_an_empty_folder_runs_everything_and_the_cli_says_why_it_refuses(
    tmp_path, capsys
):
    recs = eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)
    assert len(recs) == 12
    argv = [str(QUICK), *ARGS, f"cache_dir={tmp_path / 'c'}", "seeds=[5, 6]", "--quiet"]
    argv += ["--out", str(tmp_path / "o"), "--policy", "baseline:linear:g=0.3", "--resume"]
    assert evaluate.main(argv) == 2
    assert "resume error: resume: the runs recorded in" in capsys.readouterr().err
