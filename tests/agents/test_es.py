"""Tests of the group-level ES learner (agents/es) on the smoke config."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents.es import main
from agents.es import run as es_run
from agents.es.config import check_seeds, eval_seed_sets, load_config
from agents.es.fitness import Evaluator, MLPFamily, PolyFamily, make_family
from baselines.evaluate.run import make_jobs
from baselines.score import score
from flockenv.config import ConfigError

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "es" / "smoke.yaml"
REAL = [
    REPO / "docs" / "studies" / "learning" / "configs" / "es" / n
    for n in (
        "flock_v1_poly.yaml",
        "flock_v1_poly_stable.yaml",
        "flock_v1_mlp.yaml",
        "flock_v1_actor.yaml",
    )
]


def smoke(out, *overrides):
    return load_config(SMOKE, [f"output={out}", "tensorboard=false", *overrides])


def stable(history):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in history]


def test_fitness_is_the_evaluation_score(tmp_path):
    cfg = smoke(tmp_path)
    ev = Evaluator(cfg.eval_config, cfg.eval_overrides, cfg.sizes, workers=1)
    x = np.array([0.1, 0.0, 0.05])
    seeds = cfg.generation_seeds(1)
    fit, se, records = ev.evaluate([PolyFamily().policy(x, ev.v0)], seeds)
    board = score(
        PolyFamily().policy(x, ev.v0),
        config=cfg.eval_config,
        overrides=list(cfg.eval_overrides),
        sizes=list(cfg.sizes),
        seeds=seeds,
        baselines=[{"name": "marginal", "lam": 0.01}],
        label="cand",
    )
    row = board.row("cand")
    assert fit[0] == row["reward"]  # exact: the same code path on the same seeds
    assert se[0] == row["reward_se"]
    assert {(r["size"], r["seed"]) for r in records} == {
        (z.label, s) for z in ev.base.sizes for s in seeds
    }


def test_lock_step_batches_score_bitwise_as_one_run_per_job(tmp_path):
    # Four candidates x two seeds: both sizes are under BATCH_MAX_N, so each size runs as
    # one lock-step batch (16 small jobs over two workers: 8 a batch) -- the fitness and
    # every record but the walls are those of one run_policy call per job.
    cfg = smoke(tmp_path)
    fam = PolyFamily()
    seeds = cfg.generation_seeds(1)
    out = []
    for batched in (False, True):
        ev = Evaluator(cfg.eval_config, cfg.eval_overrides, cfg.sizes, batched=batched)
        ev.workers = 2  # group as for two workers (the map still runs in this process)
        pols = [fam.policy(np.array([0.1, 0.02 * i, 0.01]), ev.v0) for i in range(4)]
        jobs = [j for j in make_jobs(ev.config(pols, seeds)) if "policy" in j]
        sizes = [len(g) for g in ev.groups(jobs)]
        ev.workers = 1
        fit, se, records = ev.evaluate(pols, seeds)
        strip = [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]
        out.append((sizes, fit, se, strip))
    (one, *a), (many, *b) = out
    assert one == [1] * 16 and many == [8, 8]
    assert repr(a) == repr(b)
    # The final evaluation's statistic on these records: each candidate minus c0.
    from agents.es.report import compare
    from baselines.evaluate.report import paired_se

    _, fit, se, records = out[1]
    rows = compare(records, "c0")
    assert [r["label"] for r in rows] == ["c1", "c2", "c3"]
    for i, r in enumerate(rows, start=1):
        assert r["diff"] == fit[i] - fit[0] and r["se"] == math.hypot(se[i], se[0])
        assert (r["se_paired"], r["pairs"]) == paired_se(records, f"c{i}", "c0")
        assert r["pairs"] == 4 and r["z_paired"] == r["diff"] / r["se_paired"]
    with pytest.raises(ValueError, match="no records"):
        compare(records, "linear g=0.1 (policy)")
    # ... as the table `python -m agents.es.report --compare EVAL_DIR` prints, from the
    # runs.jsonl it reads back (the last record of a job wins; a line cut short is skipped).
    from agents.es.report import final_table, main, read_runs
    from flockenv.io import json_safe

    text = final_table(records, ["c0"])
    for r in rows:
        row = next(x for x in text.splitlines() if x.startswith(f"| {r['label']} |"))
        cell = f"{r['diff']:+.4f} ± {r['se_paired']:.4f} ({r['z_paired']:+.1f}σ, 4)"
        assert row.split(" | ")[1:3] == ["4", "0"] and row.endswith(f"| {cell} |")
    assert next(x for x in text.splitlines() if x.startswith("| c0 |")).endswith("| – |")
    lines = [json.dumps(json_safe(r)) for r in records]
    stale = json.dumps(json_safe({**records[0], "reward": 99.0}))
    (tmp_path / "ev").mkdir()
    (tmp_path / "ev" / "runs.jsonl").write_text("\n".join([stale, *lines, lines[0][:20]]) + "\n")
    back = read_runs(tmp_path / "ev" / "runs.jsonl")
    assert final_table(back, ["c0"]) == text
    assert main(["--compare", str(tmp_path / "ev"), "c0"]) == 0
    assert main(["--compare", str(tmp_path / "ev")]) == 2  # no records of the final bases
    assert main(["--compare", str(tmp_path / "nothing"), "c0"]) == 2


def test_seed_scheme(tmp_path):
    cfg = smoke(tmp_path)
    ev = Evaluator(cfg.eval_config, cfg.eval_overrides, cfg.sizes, workers=1)
    fam = PolyFamily()
    pols = [fam.policy(np.full(3, 0.01 * i), ev.v0) for i in range(4)]
    jobs = [j for j in make_jobs(ev.config(pols, cfg.generation_seeds(3))) if "policy" in j]
    per = {}
    for j in jobs:
        per.setdefault(j["label"], set()).add((j["size"], j["seed"]))
    assert len(per) == 4 and len({frozenset(v) for v in per.values()}) == 1  # shared seeds
    real = load_config(REAL[0])
    evals = set().union(*eval_seed_sets().values())
    seen = set()
    for g in range(1, real.max_generations + 1):
        s = set(real.generation_seeds(g))
        assert len(s) == real.k_seeds and not s & seen and not s & evals
        seen |= s
    assert not set(real.validation_seeds) & (seen | evals)
    with pytest.raises(ConfigError, match="evaluation seeds"):
        check_seeds(smoke(tmp_path, "validation_seeds=[40, 41]"))
    with pytest.raises(ConfigError, match="evaluation seeds"):
        load_config(SMOKE, ["seed_base=0", "seed_stride=100"])


def test_mirrored_pairs(tmp_path):
    state = es_run.new_state(smoke(tmp_path, "popsize=6"))
    es = state["es"]
    for _ in range(2):
        with es_run.global_numpy_state(state):
            xs = np.array(es.ask())
        m = np.asarray(es.mean)
        np.testing.assert_allclose(
            xs[0::2] + xs[1::2], np.tile(2 * m, (len(xs) // 2, 1)), atol=1e-12
        )
        with es_run.global_numpy_state(state):
            es.tell(list(xs), [float(np.sum(x**2)) for x in xs])


def _hist(vals, se=0.01):
    return [{"generation": g, "validated": v, "validated_se": se} for g, v in enumerate(vals, 1)]


def test_stopping_rule():
    flat = _hist([0.1, 0.5, 0.6, 0.6, 0.601, 0.6, 0.602, 0.603])
    assert es_run.stopping_rule(flat, 0.01, 0.1, 0.2)[0]  # plateau, small sigma
    assert not es_run.stopping_rule(flat, 0.05, 0.1, 0.2)[0]  # sigma still large
    rising = _hist([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    assert not es_run.stopping_rule(rising, 0.01, 0.1, 0.2)[0]
    assert not es_run.stopping_rule(flat[:3], 0.01, 0.1, 0.2)[0]  # < min_generations
    sparse = [dict(r) for r in flat]
    for r in sparse[-2:]:
        r["validated"] = math.nan  # the last quarter has no validation
    assert not es_run.stopping_rule(sparse, 0.01, 0.1, 0.2)[0]


def test_resume_is_bitwise(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    es_run.run_es(smoke(a, "max_generations=2"), progress=False)
    es_run.run_es(smoke(b, "max_generations=1"), progress=False)
    es_run.run_es(smoke(b, "max_generations=2"), progress=False)  # resumes after gen 1
    ha = es_run.load_state(a, smoke(a, "max_generations=2"))["history"]
    hb = es_run.load_state(b, smoke(b, "max_generations=2"))["history"]
    assert len(ha) == 2 and stable(ha) == stable(hb)
    assert ha[0]["seeds"] != ha[1]["seeds"]
    with pytest.raises(ConfigError, match="other settings"):
        es_run.run_es(smoke(b, "sigma0=0.1"), progress=False)


@pytest.mark.parametrize("fam", [PolyFamily(), MLPFamily(), make_family("mlp", {"hidden": [4]})])
def test_family_shapes_and_zero_start(fam):
    obs = np.column_stack([np.linspace(0.5, 1.5, 7), np.ones(7), np.zeros(7)])
    x = fam.x0("zero")
    assert x.shape == (fam.dim,)
    out = fam.policy(x, 0.1)(obs)
    assert out.shape == (7, 1) and np.all(out == 0.0)
    rng = np.random.default_rng(0)
    out = fam.policy(x + 0.1 * rng.standard_normal(fam.dim), 0.1)(obs)
    assert out.shape == (7, 1) and np.all(np.isfinite(out)) and np.any(out != 0)
    json.dumps(fam.describe(x))


def test_linear_starts():
    u = np.linspace(0.5, 1.5, 1001)
    obs = np.column_stack([u, np.ones_like(u)])
    lin = 2 * 0.1 * 0.1 * (1 - u)  # 2 g (v0 - |v|), g = 0.1, v0 = 0.1
    mlp = MLPFamily()
    f = mlp.policy(mlp.x0("linear"), 0.1)(obs)[:, 0]
    assert np.max(np.abs(f - lin)) < 1e-6 * 0.01  # within 1e-6 of the largest force (0.01)
    poly = PolyFamily()
    law = poly.policy(poly.x0("linear"), 0.1)
    h = 1e-4
    slope = (law(np.array([[1 - h, 1.0]])) - law(np.array([[1 + h, 1.0]])))[0, 0] / (2 * h)
    assert slope == pytest.approx(2 * 0.1 * 0.1, rel=1e-6)  # the linear law's slope at v0
    assert law(np.array([[1.0, 1.0]]))[0, 0] == 0.0


def test_cli_writes_outputs(tmp_path, capsys):
    out = tmp_path / "cli"
    assert main([str(SMOKE), f"output={out}"]) == 0
    for name in ("history.csv", "summary.json", "learning_curve.png", "checkpoint.pkl"):
        assert (out / name).is_file()
    assert any((out / "tensorboard").iterdir())
    lines = (out / "history.csv").read_text().splitlines()
    assert lines[0] == (
        "generation,best,mean,sigma,validated,validated_se,wall_s,unstable,validated_unstable"
    )
    assert len(lines) == 3
    summ = json.loads((out / "summary.json").read_text())
    assert summ["converged"] is False and "not converged" in summ["stopping_reason"]
    assert summ["family"] == "poly" and len(summ["best_x"]) == 3
    assert "flockenv" in summ["code_version"]
    assert main([str(SMOKE), f"output={out}", "popsize=3"]) == 2  # odd: not mirrored pairs


def test_the_studies_evaluation_seeds_are_held_out():
    # The confirmations and the final ES evaluation moved into their studies (issue #28):
    # their seeds are still evaluation seeds.
    sets = eval_seed_sets()
    assert "configs/eval/flock_v2.yaml" in sets
    confirm = "docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm256.yaml"
    final = "docs/studies/learning/configs/eval/flock_v1_es_final.yaml"
    assert sets[confirm] and sets[final]
    seed = min(sets[final])
    with pytest.raises(ConfigError, match=f"are evaluation seeds of {final}$"):
        load_config(SMOKE, [f"validation_seeds=[{seed}]"])


@pytest.mark.parametrize("path", REAL)
def test_real_configs_load(path):
    cfg = load_config(path)
    assert cfg.max_generations >= 10 and cfg.popsize % 2 == 0
    fam = make_family(cfg.family, cfg.family_options)
    assert np.all(np.isfinite(fam.x0(cfg.start)))
    if cfg.family == "actor":  # the PPO runs' network: 8 -> 64 -> 64 -> 1
        assert fam.dim == 4801 and cfg.diagonal and fam.mask == [1, 1, 1, 1, 1, 1, 0, 0]


# ------------------------------------------------------------------ actor family
def _actor_train_config(tmp_path):
    # configs/train/smoke.yaml's flocks with the PPO runs' options the actor depends on.
    text = (REPO / "configs/train/smoke.yaml").read_text()
    text += "actor_features: [nbr_speed, alignment]\naction_scale: 0.01\n"
    path = tmp_path / "train.yaml"
    path.write_text(text)
    return path


def test_the_actor_family_is_the_ppo_actor_network(tmp_path):
    # A PPO model with MaskedActorPolicy (the PPO runs' policy) and random weights: its
    # deterministic force (action_scale x the mean action) is the family's network of
    # those weights packed into x, on the same observations.
    import torch
    from stable_baselines3 import PPO

    from agents.ctde import MaskedActorPolicy
    from agents.es.actor import ActorFamily
    from flockenv.wrappers.sb3 import FlockVecEnv, ScaledActions

    rng = np.random.default_rng(3)
    center, scale = rng.uniform(0, 1, 6).tolist(), rng.uniform(0.5, 2, 6).tolist()
    fam = ActorFamily(str(_actor_train_config(tmp_path)), center=center, scale=scale)
    assert fam.net_arch == (8,) and fam.mask == [1, 1, 1, 0, 1, 0] and fam.dim == 6 * 8 + 8 + 9
    assert fam.env_kwargs["features"] == ["nbr_speed", "speed_diff", "alignment", "nbr_count"]
    assert fam.env_kwargs["substeps"] == 2 and fam.env_kwargs["a_max"] == 0.5
    venv = ScaledActions(FlockVecEnv([{"L": 3, "max_cycles": 5, **fam.env_kwargs}], seed=0), 0.01)
    model = PPO(
        MaskedActorPolicy,
        venv,
        n_steps=8,
        batch_size=54,
        seed=0,
        device="cpu",
        policy_kwargs={
            "net_arch": [8],
            "actor_mask": fam.mask,
            "obs_center": center,
            "obs_scale": scale,
        },
    )
    pol = model.policy
    with torch.no_grad():
        for p in [*pol.mlp_extractor.policy_net.parameters(), *pol.action_net.parameters()]:
            p.copy_(torch.as_tensor(rng.normal(0, 0.5, tuple(p.shape)), dtype=p.dtype))
    lin = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    x = np.concatenate(
        [t.detach().numpy().ravel() for m in [*lin, pol.action_net] for t in (m.weight, m.bias)]
    )
    obs = rng.uniform(0.5, 1.5, size=(64, 6)).astype(np.float32)
    want = 0.01 * model.predict(obs, deterministic=True)[0].reshape(-1, 1)
    got = fam.policy(x, 0.1)(obs)
    assert np.abs(got).max() < 0.5  # inside the action bounds: no clip on either side
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-9)  # both float32


def test_the_actor_starts_at_zero_force_with_orthogonal_hidden_layers(tmp_path):
    from agents.es.actor import ActorFamily, unpack

    fam = ActorFamily(str(_actor_train_config(tmp_path)), center=[0.0] * 6, scale=[1.0] * 6)
    x = fam.x0("zero")
    (w1, b1), (w2, b2) = unpack(x, fam.shapes)
    np.testing.assert_allclose(w1.T @ w1, 2.0 * np.eye(6), atol=1e-12)  # gain sqrt(2)
    assert not b1.any() and not w2.any() and not b2.any()
    assert not fam.policy(x, 0.1)(np.ones((5, 6))).any()
    with pytest.raises(ConfigError, match="zero"):
        fam.x0("linear")
    with pytest.raises(ConfigError, match="zero"):
        smoke(tmp_path, "family=actor", "start=linear")
    with pytest.raises(ConfigError, match="center"):
        ActorFamily(str(_actor_train_config(tmp_path)), center=[0.0] * 6)


def test_an_actor_es_generation_runs_on_the_ppo_observations(tmp_path):
    # One generation of the smoke ES with the actor family: the candidates run with the
    # PPO runs' features (the network refuses observations without their 6 columns),
    # and the run writes its outputs.
    cfg = smoke(
        tmp_path,
        "family=actor",
        "start=zero",
        f"family_options={{train_config: {_actor_train_config(tmp_path)}}}",
        "max_generations=1",
        "popsize=2",
        "k_seeds=1",
    )
    es_run.run_es(cfg, progress=False, log=lambda *a, **k: None)
    hist = (Path(cfg.output) / "history.csv").read_text().splitlines()
    assert len(hist) == 2
    summary = json.loads((Path(cfg.output) / "summary.json").read_text())
    best = summary["best"] if "best" in summary else summary
    assert "nbr_speed" in json.dumps(best)
    # Loaded as a policy spec, the run folder carries the PPO observation layout, so
    # `flockenv analyze` probes it on those columns (speed swept, the rest typical).
    from agents.analyze.shape import _columns
    from agents.policies import load_es

    loaded = load_es(cfg.output, v0=0.1)
    feats = tuple(loaded.policy.env_kwargs["features"])
    assert loaded.features == feats and "nbr_speed" in feats
    assert _columns(loaded) == ("speed", "ref_speed", *feats)


def test_an_es_run_folder_is_a_policy_spec_of_its_best_incumbent(tmp_path):
    # flockenv evaluate --policy runs/es/x scores summary.json's best_x: the same
    # reward as the family's policy of best_x, on the same seeds.
    from agents.policies import load_es
    from baselines.policy_spec import parse_policy, spec_kind

    cfg = smoke(tmp_path / "run", "max_generations=1", "popsize=2", "k_seeds=1")
    es_run.run_es(cfg, progress=False, log=lambda *a, **k: None)
    out = Path(cfg.output)
    summ = json.loads((out / "summary.json").read_text())
    assert spec_kind(str(out)) == "es" and parse_policy(str(out)).label == f"es {out.name}"
    loaded = load_es(out, v0=0.1)
    assert loaded.kind == "es" and loaded.meta["best_generation"] == summ["best_generation"]
    np.testing.assert_array_equal(loaded.policy.coeffs, summ["best_x"])
    kw = dict(config=cfg.eval_config, overrides=list(cfg.eval_overrides), sizes=list(cfg.sizes))
    kw.update(seeds=[5, 6], baselines=[{"name": "marginal", "lam": 0.01}])
    a = score(str(out), label="folder", **kw).row("folder")
    b = score(PolyFamily().policy(np.array(summ["best_x"]), 0.1), label="x", **kw).row("x")
    assert a["reward"] == b["reward"] and a["reward_se"] == b["reward_se"]


class _StubEvaluator:
    """Scores candidates without physics: candidate ``i`` gets ``0.1 * i``, and every
    candidate whose first coordinate is negative has one unstable run (as a runaway law
    would). The incumbent's validation is unstable when ``bad_incumbent``."""

    v0 = 0.1

    def __init__(self, bad_incumbent=False):
        self.bad_incumbent = bad_incumbent

    def evaluate(self, policies, seeds):
        n = len(policies)
        fit = 0.1 * np.arange(n, dtype=float)
        recs = []
        for i, pol in enumerate(policies):
            bad = pol.coeffs[0] < 0 if n > 1 else self.bad_incumbent
            recs += [{"label": f"c{i}", "terminated": bool(bad and k == 0)} for k in range(2)]
        return fit, np.zeros(n), recs


@pytest.mark.parametrize("mode", ["score", "fail"])
def test_an_unstable_candidate_fails_only_under_unstable_fail(tmp_path, mode):
    cfg = smoke(tmp_path, f"unstable={mode}", "start=zero")
    state = es_run.new_state(cfg)
    row = es_run.run_generation(cfg, state, _StubEvaluator(), PolyFamily())
    # Mirrored pairs m + d, m - d about m = 0: one of each pair has a negative c_1.
    fit = np.array(row["fitness"])
    unstable = np.array([es_run.BAD_FITNESS == f for f in fit])
    assert row["unstable"] == cfg.popsize // 2
    if mode == "fail":
        assert unstable.sum() == cfg.popsize // 2
        assert np.all(fit[~unstable] == 0.1 * np.flatnonzero(~unstable))
    else:
        assert not unstable.any() and np.all(fit == 0.1 * np.arange(cfg.popsize))


@pytest.mark.parametrize("mode", ["score", "fail"])
def test_an_unstable_incumbent_has_no_validated_value_under_fail(tmp_path, mode):
    cfg = smoke(tmp_path, f"unstable={mode}")
    state = es_run.new_state(cfg)
    row = es_run.run_generation(cfg, state, _StubEvaluator(bad_incumbent=True), PolyFamily())
    assert row["validated_unstable"] == 1
    assert math.isnan(row["validated"]) == (mode == "fail")


def test_unstable_runs_counts_per_candidate():
    recs = [
        {"label": "c0", "terminated": False},
        {"label": "c2", "terminated": True},
        {"label": "c2", "terminated": True},
        {"label": "c1", "terminated": False},
    ]
    assert es_run.unstable_runs(recs, 3).tolist() == [0, 0, 2]


def test_unstable_key_is_checked_and_old_checkpoints_resume_as_score(tmp_path):
    with pytest.raises(ConfigError, match="unstable='drop'"):
        smoke(tmp_path, "unstable=drop")
    out = tmp_path / "old"
    es_run.run_es(smoke(out, "max_generations=1"), progress=False)
    state = es_run.load_state(out, smoke(out))
    del state["config"]["unstable"]  # a checkpoint written before the key existed
    es_run.save_state(out, state)
    es_run.load_state(out, smoke(out, "max_generations=2"))  # resumes: it meant "score"
    with pytest.raises(ConfigError, match="unstable"):
        es_run.load_state(out, smoke(out, "unstable=fail"))


def test_the_runaway_incumbent_of_poly_seed_1_is_unstable_at_3_cubed(tmp_path):
    # The finding behind unstable: fail, at the cheap size: flock_v1_poly.yaml seed 1's
    # incumbent c = (-0.001, +0.011, -0.005) runs away within the burn-in on validation
    # seed 900001 (after ~16 time units), and under "score" its record is that of the
    # steps it ran. A marginal-like law on the same seed stays stable.
    ev = Evaluator("configs/eval/flock_v2.yaml", [], sizes=[3], workers=1)
    fam = PolyFamily()
    runaway = np.array([-0.000976857287814009, 0.010711777691402974, -0.005205161095752737])
    pols = [fam.policy(runaway, ev.v0), fam.policy(np.array([0.0, 0.0, 0.08]), ev.v0)]
    fit, _, recs = ev.evaluate(pols, [900001])
    n_bad = es_run.unstable_runs(recs, 2)
    assert n_bad.tolist() == [1, 0]
    bad = next(r for r in recs if r["label"] == "c0")
    assert bad["burn_in_terminated"] and bad["steps"] < 1000  # of 2000 time units' 20000
    assert np.isfinite(fit).all()


def test_the_history_table_is_the_study_table(tmp_path, capsys):
    import math
    import pickle

    from agents.es.report import history_table, main

    rows = [
        {"generation": 1, "validated": 0.3891, "validated_se": 0.0083, "sigma": 0.0516,
         "mean_x": [0.0411, 0.0152, 0.0443], "wall_s": 138.04, "unstable": 4},
        {"generation": 2, "validated": math.nan, "validated_se": math.nan, "sigma": 0.05,
         "mean_x": [0.05, -0.014, 0.084], "wall_s": 171.6, "unstable": 0},
    ]  # fmt: skip
    text = history_table(rows)
    assert (
        text.splitlines()[2] == "| 1 | 0.389 ± 0.008 | 0.052 | +0.041, +0.015, +0.044 | 4 | 138 |"
    )
    assert text.splitlines()[3].startswith("| 2 | – | 0.050 |")
    wide = [{**r, "mean_x": [0.0] * 97, "unstable": 0} for r in rows]
    assert history_table(wide).splitlines()[0] == (
        "| generation | validated fitness ± se | σ | wall s |"
    )
    with open(tmp_path / "checkpoint.pkl", "wb") as f:
        pickle.dump({"history": rows}, f)
    assert main([str(tmp_path)]) == 0 and capsys.readouterr().out.strip() == text
    assert main([str(tmp_path / "missing")]) == 2


def test_es_run_folders_load_as_policies_that_stack():
    # The final evaluation scores ES run folders through LoadedPolicy (inside the
    # evaluation's CheckedPolicy): laws of one family stack in lock step, bitwise.
    from agents.policies import load_es
    from baselines.policy_spec import CheckedPolicy
    from flockenv.rollout import stack_key

    root = Path(__file__).resolve().parents[2] / "runs" / "es"
    a, b = (
        load_es(root / "flock_v1_poly_s0", v0=0.1),
        load_es(root / "flock_v1_poly_stable_s0", v0=0.1),
    )
    ca, cb = CheckedPolicy(a, "a"), CheckedPolicy(b, "b")
    assert stack_key(ca) == stack_key(cb) is not None and stack_key(a) != stack_key(ca)
    rng = np.random.default_rng(0)
    obs = [
        np.column_stack([rng.uniform(0.6, 1.4, n), np.ones(n)]).astype(np.float32) for n in (27, 9)
    ]
    for got, pol, o in zip(ca.stack_forces([ca, cb], obs), (a, b), obs, strict=True):
        np.testing.assert_array_equal(got, pol(o))


def test_backend_keys_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="backend='dask'"):
        smoke(tmp_path, "backend=dask")
    with pytest.raises(ConfigError, match="address='auto': only for backend: ray"):
        smoke(tmp_path, "address=auto")
    assert smoke(tmp_path, "backend=ray", "address=auto").address == "auto"
    with pytest.raises(ValueError, match="backend='dask'"):
        Evaluator("configs/eval/flock_v2.yaml", backend="dask")
    with pytest.raises(ValueError, match="address='auto' is for backend='ray'"):
        Evaluator("configs/eval/flock_v2.yaml", address="auto")


def test_a_local_run_resumes_on_the_ray_backend_bitwise(tmp_path):
    # The issue's "for a cluster, the existing Ray backend": the same jobs as Ray tasks.
    # Generation 2 of b runs on a local Ray instance (2 CPUs, started and shut down by
    # the evaluator's RayPool); its history is a's, which ran both generations locally.
    pytest.importorskip("ray")
    a, b = tmp_path / "a", tmp_path / "b"
    es_run.run_es(smoke(a, "max_generations=2"), progress=False)
    es_run.run_es(smoke(b, "max_generations=1"), progress=False)
    assert main([str(SMOKE), "max_generations=2", "tensorboard=false", "workers=2",
                 "--quiet", "--out", str(b), "--backend", "ray"]) == 0  # fmt: skip
    ha = es_run.load_state(a, smoke(a, "max_generations=2"))["history"]
    hb = es_run.load_state(b, smoke(b, "max_generations=2", "backend=ray"))["history"]
    assert len(hb) == 2 and stable(ha) == stable(hb)


def test_an_interrupted_run_has_a_summary_of_its_finished_generations(tmp_path, monkeypatch):
    # A run killed between generations (out of time, out of session) must leave a
    # summary.json that flockenv evaluate/analyze can score, written after each generation.
    out = tmp_path / "cut"
    real = es_run.run_generation

    def second_dies(cfg, state, ev, family):
        if state["generation"] == 1:
            raise KeyboardInterrupt
        return real(cfg, state, ev, family)

    monkeypatch.setattr(es_run, "run_generation", second_dies)
    with pytest.raises(KeyboardInterrupt):
        es_run.run_es(smoke(out), progress=False)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["stopping_reason"] == "not finished" and summ["generations"] == 1
    hist = es_run.load_state(out, smoke(out))["history"]
    assert summ["best_x"] == hist[0]["mean_x"] and summ["best_generation"] == 1
    assert (out / "learning_curve.png").is_file()
    from agents.policies import load_es

    assert load_es(out, v0=0.1)(np.array([[1.0, 1.0]])).shape[0] == 1  # scorable as it stands
    monkeypatch.setattr(es_run, "run_generation", real)
    done = es_run.run_es(smoke(out), progress=False)  # resumes: generation 2, then stops
    assert done["generations"] == 2 and "not converged" in done["stopping_reason"]
