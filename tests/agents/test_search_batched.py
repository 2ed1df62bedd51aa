"""The law search's batched episodes: the Evaluator's arrays bitwise those of unbatched runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents import search as sl
from agents.search import eval as search_eval

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "search" / "smoke.yaml"


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    snapdir = tmp_path_factory.mktemp("snapshots")
    out = tmp_path_factory.mktemp("out")
    # Sizes 27 and 36 from snapshots; a few candidates, one of them a runaway law that
    # ends its episodes early as unstable (a_max and max_speed_factor let it).
    return sl.load_config(
        SMOKE,
        [
            f"output={out}",
            f"env.snapshot_dir={snapdir}",
            "env.a_max=1000.0",
            "env.max_speed_factor=2.0",
        ],
    )


def _policies(cfg):
    rng = np.random.default_rng(0)
    pols = [sl.law_policy(cfg, rng.normal(0.0, 0.5, 4)) for _ in range(4)]
    pols.append(sl.law_policy(cfg, [-200.0, 0.0, 0.0, 0.0]))
    pols.append({"spec": "baseline:zero"})
    return pols


def _run(cfg, monkeypatch=None, **kwargs):
    kinds: list[tuple[str, int]] = []
    if monkeypatch is not None:
        real = search_eval.run_task

        def spy(task):
            if task[0] != "snapshot":
                kinds.append((task[0], len(task[1]) if task[0] == "episodes" else 1))
            return real(task)

        monkeypatch.setattr(search_eval, "run_task", spy)
    seen: list[tuple[int, int]] = []
    with search_eval.Evaluator(cfg, workers=kwargs.pop("workers", 1), **kwargs) as ev:
        ev.prepare_snapshots()
        out = ev.run(
            _policies(cfg), sl.episode_plan(cfg, None, 3), lambda d, t: seen.append((d, t))
        )
        assert ev.episodes == 2 * 6 * 3
    assert seen == [(d, 36) for d in range(1, 37)]
    return out, kinds


def test_batched_rewards_are_bitwise_one_job_per_episode(cfg, monkeypatch):
    (ref_r, ref_t), kinds = _run(cfg, monkeypatch, batched=False)
    assert {k for k, _ in kinds} == {"episode"}
    assert ref_t.any() and not ref_t.all()  # the runaway law's episodes end early
    assert np.isfinite(ref_r).all()
    (r, t), kinds = _run(cfg, monkeypatch)
    assert kinds == [("episodes", 18), ("episodes", 18)]  # one batch per size
    assert np.array_equal(r, ref_r) and np.array_equal(t, ref_t)
    (r, t), kinds = _run(cfg, monkeypatch, batch_cap=5)
    assert sorted(n for _, n in kinds) == [4] * 4 + [5] * 4  # per size, 18 = 4 + 5 + 4 + 5
    assert np.array_equal(r, ref_r) and np.array_equal(t, ref_t)


def test_large_sizes_keep_one_job_per_episode(cfg, monkeypatch):
    (ref_r, ref_t), _ = _run(cfg, batched=False)
    monkeypatch.setattr(search_eval, "BATCH_MAX_N", 30)  # 27 is batched, 36 is not
    (r, t), kinds = _run(cfg, monkeypatch)
    assert sorted(kinds) == [("episode", 1)] * 18 + [("episodes", 18)]
    assert np.array_equal(r, ref_r) and np.array_equal(t, ref_t)


def test_batched_jobs_in_worker_processes(cfg):
    (ref_r, ref_t), _ = _run(cfg, batched=False)
    (r, t), _ = _run(cfg, workers=2)  # at least one batch per worker and size
    assert np.array_equal(r, ref_r) and np.array_equal(t, ref_t)


def test_batch_cap_is_checked(cfg):
    with pytest.raises(ValueError, match="batch_cap"):
        search_eval.Evaluator(cfg, batch_cap=0)
