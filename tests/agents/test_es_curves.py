"""Tests of the ES learning curves across optimiser seeds (agents/es/curves.py)."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import pytest

from agents.es import curves
from agents.es import run as es_run
from agents.es.config import load_config

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "es" / "smoke.yaml"
CONFIG = {"family": "mlp", "start": "zero", "seed": 0, "output": "x", "sigma0": 0.3,
          "eval_config": "configs/eval/flock_v2.yaml", "eval_overrides": [], "sizes": None,
          "validation_seeds": [900000, 900001]}  # fmt: skip


def fake_run(folder: Path, validated, **config) -> Path:
    # A checkpoint with what curves reads: config, generation, history, stop.
    folder.mkdir(parents=True)
    hist = [
        {"generation": g, "validated": v, "validated_se": 0.01 * g}
        for g, v in enumerate(validated, start=1)
    ]
    state = {"config": {**CONFIG, **config}, "generation": len(hist), "history": hist}
    state["stop"] = "not converged: max_generations=3 reached (gain ...)"
    with open(folder / "checkpoint.pkl", "wb") as f:
        pickle.dump(state, f)
    return folder


def test_runs_group_by_registration_and_the_band_spans_the_seeds(tmp_path):
    a = curves.read_run(fake_run(tmp_path / "reg_s1", [0.1, math.nan, 0.5], seed=1))
    b = curves.read_run(fake_run(tmp_path / "reg_s0", [0.3, 0.2, 0.4, 0.6], seed=0))
    c = curves.read_run(fake_run(tmp_path / "other_s0", [0.7], family="poly"))
    assert a.generation == [1, 3] and a.validated == [0.1, 0.5]  # no value: not validated
    groups = curves.group_runs([a, c, b])
    assert list(groups) == ["reg", "other"]
    assert [r.seed for r in groups["reg"]] == [0, 1]
    # Generations validated in both seeds only (2 has one value, 4 one run only).
    assert curves.seed_band(groups["reg"]) == ([1, 3], [0.1, 0.4], [0.3, 0.5])
    assert curves.seed_band(groups["other"]) == ([], [], [])
    table = curves.runs_table(groups).splitlines()
    assert table[2] == (
        "| reg | 0 | 4 | 0.600 ± 0.040 (4) | 0.600 ± 0.040 | "
        "not converged: max_generations=3 reached |"
    )


def test_runs_of_one_registration_must_differ_only_in_the_seed(tmp_path):
    a = curves.read_run(fake_run(tmp_path / "reg_s0", [0.1]))
    b = curves.read_run(fake_run(tmp_path / "reg_s1", [0.1], seed=1, sigma0=0.1))
    with pytest.raises(ValueError, match="differ in 'sigma0'"):
        curves.group_runs([a, b])
    c = curves.read_run(fake_run(tmp_path / "x" / "reg_s0", [0.2], workers=1, max_generations=9))
    with pytest.raises(ValueError, match="the same seed"):
        curves.group_runs([a, c])
    with pytest.raises(ValueError, match="no readable ES checkpoint"):
        curves.read_run(tmp_path / "missing")


def test_a_reference_needs_one_validation_set(tmp_path):
    a = curves.read_run(fake_run(tmp_path / "a_s0", [0.1]))
    b = curves.read_run(fake_run(tmp_path / "b_s0", [0.1], validation_seeds=[900000]))
    assert curves.shared_validation([a])["validation_seeds"] == [900000, 900001]
    with pytest.raises(ValueError, match="differ in 'validation_seeds'"):
        curves.shared_validation([a, b])
    assert curves.validation_references([a, b], []) == {}  # nothing to score, nothing checked


def test_a_reference_is_scored_as_the_runs_validate(tmp_path, capsys):
    # The run folder is a policy spec of its best incumbent: scored as a reference on the
    # run's validation seeds it must give the run's own validated fitness of it, bitwise.
    out = tmp_path / "smoke_s0"
    cfg = load_config(
        SMOKE, [f"output={out}", "tensorboard=false", "max_generations=1", "popsize=2", "k_seeds=1"]
    )
    summ = es_run.run_es(cfg, progress=False)
    run = curves.read_run(out)
    assert run.validated == [summ["best_validated"]]
    refs = curves.validation_references([run], [str(out)])
    assert refs[str(out)]["value"] == summ["best_validated"]
    assert refs[str(out)]["se"] == summ["best_validated_se"]
    assert refs[str(out)]["unstable"] == 0
    fig = tmp_path / "fig" / "curves.png"
    assert curves.main([str(out), "--out", str(fig), "--reference", str(out)]) == 0
    data = json.loads(fig.with_suffix(".json").read_text())
    assert fig.stat().st_size > 0
    assert data["references"][str(out)]["value"] == summ["best_validated"]
    assert data["runs"][0]["validated"] == run.validated
    text = capsys.readouterr().out
    assert "| smoke | 0 | 1 |" in text and "wrote" in text
    assert curves.main([str(tmp_path / "nothing"), "--out", str(fig)]) == 2
    assert "no readable ES checkpoint" in capsys.readouterr().err
