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


def test_a_resume_after_a_change_runs_only_the_changed_jobs(tmp_path, monkeypatch):
    full = eval_run.run_all(_cfg(tmp_path), progress=False)
    real = eval_run._run_group
    ran = []

    def counting(group):
        ran.append([eval_run.job_key(j) for j in group])
        return real(group)

    monkeypatch.setattr(eval_run, "_run_group", counting)
    # Another seed list: the seed-0 runs stand, the seed-2 runs are new.
    moved = eval_run.run_all(_cfg(tmp_path, ["seeds=[0, 2]"]), progress=False, resume=True)
    assert {k[2] for g in ran for k in g} == {2}
    _same([r for r in moved if r["seed"] == 0], [r for r in full if r["seed"] == 0])
    # Another episode length changes every job: everything runs again.
    ran.clear()
    longer = ["seeds=[0, 2]", "episode.max_steps=21", "episode.min_steps=21"]
    eval_run.run_all(_cfg(tmp_path, longer), progress=False, resume=True)
    assert sum(len(g) for g in ran) == 12
    # The log holds the records of the current jobs only, each once.
    log = [json.loads(x) for x in (tmp_path / "o" / "runs.jsonl").read_text().splitlines()]
    assert len(log) == 12 and {r["steps"] for r in log} == {21}


def test_a_changed_policy_file_changes_its_jobs_only(tmp_path):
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
    before = {eval_run.job_key(j): eval_run.job_fingerprint(j) for j in eval_run.make_jobs(cfg)}
    law.write_text(law.read_text().replace("[0.1]", "[0.2]"))
    after = {eval_run.job_key(j): eval_run.job_fingerprint(j) for j in eval_run.make_jobs(cfg)}
    changed = {k for k in before if before[k] != after[k]}
    assert changed and all(k[0] not in ("marginal lam=0.1", "linear g=0.1") for k in changed)
    assert len(changed) == 4  # the law's runs: two sizes, two seeds
    # The snapshot cache's folder is not part of a job.
    moved = evaluate.load_config(QUICK, [*args, f"cache_dir={tmp_path / 'd'}"], policies=[str(law)])
    assert {
        eval_run.job_key(j): eval_run.job_fingerprint(j) for j in eval_run.make_jobs(moved)
    } == (after)


def test_a_folder_without_the_jobs_file_is_refused_not_mixed_in(tmp_path, capsys):
    eval_run.run_all(_cfg(tmp_path), progress=False)
    (tmp_path / "o" / eval_run.JOBS_FILE).unlink()
    with pytest.raises(ConfigError, match="no readable eval_jobs.json"):
        eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)
    argv = [str(QUICK), *ARGS, f"cache_dir={tmp_path / 'c'}", "--quiet"]
    argv += ["--out", str(tmp_path / "o"), "--policy", "baseline:linear:g=0.3", "--resume"]
    assert evaluate.main(argv) == 2
    assert "resume error: resume:" in capsys.readouterr().err


def test_resume_in_an_empty_folder_runs_everything(tmp_path):
    recs = eval_run.run_all(_cfg(tmp_path), progress=False, resume=True)
    assert len(recs) == 12
