"""``flockenv frontier``: config checks, the dominance verdict, an end-to-end smoke run, resume."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

import agents.frontier as F
import agents.frontier.runs as FR
from agents.frontier.config import ConfigError, FrontierConfig, load_config
from agents.frontier.report import (
    CSV_COLUMNS,
    batch_mean_se,
    combine_seeds,
    dominance,
    headline,
    marker_vs_family,
)
from agents.laws import PolynomialLaw, save_law
from flockenv import cli

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "tests" / "configs" / "frontier" / "smoke.yaml"
QUICK = ROOT / "configs" / "frontier" / "quick.yaml"

#: A smaller smoke grid for the runs of this file (seconds).
SMALL = ["families={linear: [0.1, 1.0], quartic: [1.0], marginal: [0.1, 1.0]}", "env.substeps=1"]


def read_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


@pytest.fixture(scope="module")
def laws(tmp_path_factory):
    d = tmp_path_factory.mktemp("laws")
    # c1 |v| (1 - u^2) is the quartic law at g = c1; 8 lam |v| (1 - u^2)^3 the marginal one.
    quartic = save_law(PolynomialLaw([1.0]), d / "quartic_law.json")
    marginal = save_law(PolynomialLaw([0.0, 0.0, 0.8]), d / "marginal_law.json")
    return str(quartic), str(marginal)


def learned_override(laws) -> str:
    q, m = laws
    return f"learned=[{q!r}, {{spec: {m!r}, label: poly marginal}}]"


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, laws):
    out = tmp_path_factory.mktemp("frontier") / "out"
    rc = cli.main(
        ["frontier", str(SMOKE), "--out", str(out), "--quiet", *SMALL, learned_override(laws)]
    )
    assert rc == 0
    return out


# ------------------------------------------------------------------------ config
def test_configs_load_and_name_their_boxes():
    q = load_config(QUICK)
    assert q.n_min_size.box == (3, 3, 3) and q.l_max_size.box == (64, 4, 4)
    assert q.sim["v0"] == 0.1 and q.sim["T"] == 5.0e-4
    assert set(q.families) == {"linear", "quartic", "marginal"}
    s = load_config(SMOKE)
    assert s.n_min_size.N == 27 and s.l_max_size.L == 8
    assert s.store_dir == Path(s.out) / "store"


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("bogus=1", r"bogus"),
        ("stats.bogus=1", r"bogus"),
        ("families={linear: []}", r"families\.linear.*empty"),
        ("families={cubic: [0.1]}", r"families\.cubic: unknown family"),
        ("families={marginal: [0.1, -1.0]}", r"families\.marginal: lam=-1\.0 must be"),
        ("families={}", r"families: empty"),
        ("sizes=[]", r"sizes: empty"),
        ("sizes=[[2, 4, 4], [4, 2, 4]]", r"fewest birds"),
        ("sizes=[[3, 3, 3], [8, 3, 3], [8, 4, 4]]", r"longest side"),
        ("sizes=[[3, 3, 3], [4, 4, 4], [8, 3, 3]]", r"4x4x4.*never used"),
        ("sizes=[[3, 3, 3], [8, 3, 3, 3]]", r"sizes\[1\]"),
        ("sim.control=linear", r"sim: \['control'\]"),
        ("sim.T=-1.0", r"T"),
        ("run.sample_every=7", r"sample_every=7"),
        ("seeds=[]", r"seeds"),
        ("reference.kind=exact", r"reference\.kind"),
        ("learned=['no_such_law.json']", r"learned\[0\].*no_such_law\.json"),
        ("learned=['baseline:nosuch']", r"learned\[0\]"),
        ("env.T=0.1", r"env: \['T'\] are physics"),
        ("env.substeps=7", r"substeps=7"),
    ],
)
def test_bad_config_raises_naming_the_field(override, match):
    with pytest.raises(ConfigError, match=match):
        load_config(SMOKE, [override])


def test_cli_bad_config_exits_2_with_the_message(capsys):
    assert cli.main(["frontier", str(SMOKE), "families={linear: []}", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "flockenv frontier: configuration error" in err and "families.linear" in err


# ------------------------------------------------------------------------ statistics
def test_batch_mean_se_matches_independent_samples():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=20000)
    mean, se = batch_mean_se(x, 20)
    assert mean == pytest.approx(3.0, abs=0.05)
    assert se == pytest.approx(2.0 / math.sqrt(len(x)), rel=0.4)
    assert math.isnan(batch_mean_se([1.0, 2.0, 3.0], 10)[1])


def test_combine_seeds_takes_the_larger_error():
    # Seeds disagree far beyond their within-run errors: the seed-to-seed SE wins.
    mean, se = combine_seeds([1.0, 2.0], [0.01, 0.01])
    assert mean == 1.5 and se == pytest.approx(np.std([1.0, 2.0], ddof=1) / math.sqrt(2))
    mean, se = combine_seeds([1.0, 1.0], [0.3, 0.4])
    assert se == pytest.approx(0.5 / 2)


# ------------------------------------------------------------------------ dominance
def rows(x, y, se=0.002, xse=0.0):
    return [
        {"xi_ratio": a, "xi_ratio_se": xse, "drift": b, "drift_se": se}
        for a, b in zip(x, y, strict=True)
    ]


def test_dominance_where_a_drifts_less_everywhere():
    x = [0.5, 0.7, 0.9, 1.0]
    a = rows(x, [0.01, 0.02, 0.03, 0.05])
    b = rows([0.45, 0.6, 0.8, 0.95], [0.05, 0.08, 0.12, 0.2])
    d = dominance(a, b, names=("marginal", "linear"))
    assert d["verdict"] == "marginal dominates linear" and d["everywhere"]
    assert d["overlap"] == pytest.approx([0.5, 0.95])
    assert d["a_better"] == [pytest.approx([0.5, 0.95])] and d["b_better"] == []
    (line,) = headline([d])
    assert line.startswith("marginal dominates linear") and "everywhere on" in line
    # Negative drifts count by their size (|drift|).
    d2 = dominance(rows(x, [-0.01, -0.02, -0.03, -0.05]), b, names=("m", "l"))
    assert d2["verdict"] == "m dominates l"


def test_dominance_not_claimed_within_error_bars_or_without_overlap():
    x = [0.5, 0.7, 0.9]
    a = rows(x, [0.01, 0.02, 0.03], se=0.01)
    b = rows(x, [0.012, 0.025, 0.035], se=0.01)
    d = dominance(a, b)
    assert d["verdict"] == "indistinguishable" and not d["a_better"] and not d["b_better"]
    # Same numbers, tiny error bars: now A is better.
    assert (
        dominance(rows(x, [0.01, 0.02, 0.03], 1e-5), rows(x, [0.012, 0.025, 0.035], 1e-5))[
            "verdict"
        ]
        == "A dominates B"
    )
    # A large xi_ratio error turns the slope into a drift error: no claim.
    far = dominance(
        rows(x, [0.01, 0.02, 0.03], 1e-5, xse=0.2), rows(x, [0.012, 0.025, 0.035], 1e-5)
    )
    assert far["verdict"] == "indistinguishable"
    assert dominance(rows([0.1, 0.2], [0.1, 0.2]), rows([0.5, 0.9], [0.1, 0.2]))["verdict"] == (
        "no overlap"
    )
    assert dominance(rows([0.1], [0.1]), rows([0.1, 0.9], [0.1, 0.2]))["verdict"] == (
        "too few points"
    )


def test_dominance_crossing_curves_give_mixed_ranges():
    # |drift_A| = x - 0.5 and |drift_B| = 0.25 cross at x = 0.75; with se = 0.005 on each,
    # A is better beyond 2 sqrt(2) se where x < 0.75 - 0.01414, B where x > 0.75 + 0.01414.
    x = np.linspace(0.5, 1.0, 11)
    d = dominance(rows(x, x - 0.5, 0.005), rows(x, np.full(11, 0.25), 0.005), grid=5001)
    assert d["verdict"] == "mixed"
    (a_lo, a_hi), (b_lo, b_hi) = d["a_better"][0], d["b_better"][0]
    assert len(d["a_better"]) == len(d["b_better"]) == 1
    tol = 2 * math.sqrt(2) * 0.005
    assert a_lo == pytest.approx(0.5) and a_hi == pytest.approx(0.75 - tol, abs=2e-4)
    assert b_lo == pytest.approx(0.75 + tol, abs=2e-4) and b_hi == pytest.approx(1.0)


def test_marker_against_a_family():
    fam = rows([0.5, 0.7, 0.9], [0.1, 0.2, 0.3], 0.001)
    assert (
        marker_vs_family({"xi_ratio": 0.8, "drift": 0.05, "drift_se": 0.001}, fam, 2)["verdict"]
        == "drifts less"
    )
    assert (
        marker_vs_family({"xi_ratio": 0.8, "drift": 0.25, "drift_se": 0.001}, fam, 2)["verdict"]
        == "indistinguishable"
    )
    assert not marker_vs_family({"xi_ratio": 0.95, "drift": 0.0}, fam, 2)["inside"]


# ------------------------------------------------------------------------ end to end
def test_smoke_run_writes_csv_png_json(smoke_run):
    table = read_csv(smoke_run / "frontier.csv")
    assert list(table[0]) == list(CSV_COLUMNS)
    fams = [(r["controller"], float(r["param"])) for r in table if r["kind"] == "family"]
    assert fams == [
        ("linear", 0.1),
        ("linear", 1.0),
        ("quartic", 1.0),
        ("marginal", 0.1),
        ("marginal", 1.0),
    ]
    assert all(r["n_seeds"] == "2" and r["stationary"] in ("true", "false") for r in table)
    for r in table:
        for k in ("xi_ratio", "xi_ratio_se", "drift", "drift_se", "speed_var", "speed_var_se"):
            assert math.isfinite(float(r[k])), (r["label"], k)
    # A stiffer law holds the speed tighter and shortens xi (speed variance, xi/xi_ref).
    lin = {float(r["param"]): r for r in table if r["controller"] == "linear"}
    assert float(lin[1.0]["speed_var"]) < float(lin[0.1]["speed_var"])
    assert float(lin[1.0]["xi_ratio"]) < float(lin[0.1]["xi_ratio"])
    assert (smoke_run / "frontier.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    doc = json.loads((smoke_run / "frontier.json").read_text())
    assert doc["format"] == "flockenv-frontier/1"
    assert doc["reference"]["kind"] == "simulated" and doc["reference"]["n_seeds"] == 2
    pairs = {(p["a"], p["b"]): p for p in doc["dominance"]["pairs"]}
    assert set(pairs) == {("linear", "quartic"), ("linear", "marginal"), ("quartic", "marginal")}
    assert pairs[("linear", "quartic")]["verdict"] == "too few points"
    assert pairs[("linear", "marginal")]["verdict"] in (
        "linear dominates marginal",
        "marginal dominates linear",
        "mixed",
        "indistinguishable",
        "no overlap",
    )
    assert "## Dominance" in (smoke_run / "frontier.md").read_text()


def test_learned_laws_are_marker_rows_equal_to_their_built_in_twins(smoke_run):
    table = read_csv(smoke_run / "frontier.csv")
    learned = [r for r in table if r["kind"] == "learned"]
    assert [r["label"] for r in learned] == ["law poly quartic_law", "poly marginal"]
    assert all(r["controller"] == "learned" and r["param"] == "" for r in learned)
    # Through the env's external-force hook (one physics step per action) the law files
    # drive the same flock as the built-in quartic g = 1 and marginal lam = 0.1.
    twin = {r["label"]: r for r in table}
    for law, built_in in (("law poly quartic_law", "quartic 1"), ("poly marginal", "marginal 0.1")):
        for k in ("xi_ratio", "drift", "speed_var", "s_first_half", "xi_second_half"):
            assert float(twin[law][k]) == pytest.approx(float(twin[built_in][k]), rel=1e-6)
    doc = json.loads((smoke_run / "frontier.json").read_text())
    assert [m["label"] for m in doc["dominance"]["learned"]] == [
        "law poly quartic_law",
        "poly marginal",
    ]


def test_resume_after_interruption_gives_the_same_csv(smoke_run, laws, tmp_path, monkeypatch):
    import flockenv.simulate as S

    out = tmp_path / "out"
    cfg = F.with_out(load_config(SMOKE, [*SMALL, learned_override(laws)]), out)
    real_sim, calls = S.simulate, {"n": 0}

    def dying_sim(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # as Ctrl-C in the middle of the sweep
        return real_sim(*args, **kwargs)

    monkeypatch.setattr(S, "simulate", dying_sim)
    with pytest.raises(KeyboardInterrupt):
        F.run(cfg)
    assert not (out / "frontier.csv").exists()
    from flockenv.sweep.store import Store

    total = len(FR.build_sweep(cfg).points)
    assert len(Store(cfg.store_dir).entries()) == 3 < total  # the runs before the Ctrl-C
    monkeypatch.setattr(S, "simulate", real_sim)

    real_job, jobs = FR.learned_job, {"n": 0}

    def dying_job(job):
        jobs["n"] += 1
        if jobs["n"] == 3:
            raise RuntimeError("killed")
        return real_job(job)

    monkeypatch.setattr(FR, "learned_job", dying_job)
    with pytest.raises(RuntimeError, match="killed"):
        F.run(cfg)
    assert len(list((out / "learned").glob("*.json"))) == 2  # the two that finished
    monkeypatch.setattr(FR, "learned_job", real_job)

    res = F.run(cfg)
    assert res.sweep.skipped == total and res.sweep.ran == 0  # finished by the 2nd call
    assert (out / "frontier.csv").read_text() == (smoke_run / "frontier.csv").read_text()
    # A rerun of a finished frontier computes nothing and writes the same table.
    again = F.run(cfg)
    assert again.sweep.ran == 0
    assert (out / "frontier.csv").read_text() == (smoke_run / "frontier.csv").read_text()


def test_theory_reference(tmp_path):
    import flockenv.theory as th

    cfg = load_config(
        SMOKE, ["families={linear: [0.1, 1.0]}", "seeds=[0]", "reference.kind=theory"]
    )
    cfg = F.with_out(cfg, tmp_path / "out")
    if not hasattr(th, "massless_correlation_length"):
        # Refused before any run, naming the option and the fix.
        with pytest.raises(ConfigError, match=r"reference\.kind=theory.*kind: simulated"):
            F.run(cfg)
        assert not (tmp_path / "out" / "store").exists()
        return
    res = F.run(cfg)
    box = cfg.l_max_size.box
    assert res.reference["xi_ref"] == pytest.approx(th.massless_correlation_length(box, dr=0.25))
    for r in res.rows:
        assert r["xi_ratio"] == pytest.approx(r["xi_over_L"] * 8 / res.reference["xi_ref"])


def test_build_sweep_points_and_cost():
    cfg = load_config(SMOKE)
    spec = FR.build_sweep(cfg)
    n_fam = sum(len(v) for v in cfg.families.values())
    # Every family value at both sizes and seeds, plus the simulated reference at L_max.
    assert len(spec.points) == n_fam * 2 * 2 + 2
    assert {tuple(p.sim.box) for p in spec.points} == {(3, 3, 3), (8, 3, 3)}
    cost = FR.projected_cost(cfg)
    assert cost["family_runs"] == len(spec.points) and cost["learned_episodes"] == 0
    assert isinstance(FrontierConfig.from_dict({**cfg.to_dict(), "out": "x"}), FrontierConfig)


def test_cli_malformed_yaml_and_missing_file_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nsizes: [3, [8, 3\n")
    assert cli.main(["frontier", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "malformed YAML" in err and str(bad) in err
    missing = tmp_path / "nope.yaml"
    assert cli.main(["frontier", str(missing), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("flockenv frontier:") and str(missing) in err


def test_simulated_reference_shared_with_a_linear_family_value(tmp_path):
    # The reference run (g = 1e-4 at L_max) is also a point of the linear family: one run,
    # recorded as both, so the family's g = 1e-4 row has xi_ratio exactly 1.
    cfg = load_config(SMOKE, ["families={linear: [1.0e-4, 1.0]}", "seeds=[0]"])
    spec = FR.build_sweep(cfg)
    assert len(spec.points) == 4
    res = F.run(cfg, out=tmp_path / "out")
    row = next(r for r in res.rows if r["controller"] == "linear" and r["param"] == 1e-4)
    assert row["xi_ratio"] == pytest.approx(1.0, rel=1e-12)
    assert res.reference["n_seeds"] == 1


def test_theory_curves_use_the_lattice_theory(monkeypatch):
    # Stand-ins with known values: the wiring (which function gets which arguments, the
    # ratio to the massless xi, eq. 6 at g; for marginal the theory's marginal_drift at the
    # N_min box) is what is checked here.
    import flockenv.theory as th
    from agents.frontier.report import linear_mean, theory_curves

    calls = []

    def massless(box, *, dr=0.25):
        calls.append(("massless", tuple(box), dr))
        return 10.0

    def lin_xi(g, box, *, J=1.0, dr=0.25):
        return 10.0 / (1.0 + g)

    def marg_drift(lam, T, box, *, J=1.0, v0=1.0):
        calls.append(("drift", tuple(box), T, v0))
        return 0.5 * lam

    def marg_xi(lam, T, box, *, J=1.0, v0=1.0, dr=0.25):
        return 5.0

    for name, fn in (
        ("massless_correlation_length", massless),
        ("linear_lattice_correlation_length", lin_xi),
        ("marginal_drift", marg_drift),
        ("marginal_correlation_length", marg_xi),
    ):
        monkeypatch.setattr(th, name, fn, raising=False)
    cfg = load_config(SMOKE)
    out = theory_curves(cfg, points=5)
    lin, marg = out["linear"], out["marginal"]
    assert lin["available"] and marg["available"]
    g = np.array(lin["param"])
    assert g[0] == pytest.approx(0.005) and g[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(lin["xi_ratio"], 1.0 / (1.0 + g))
    want = [linear_mean(27, x, 5e-4, 0.1) - 1 for x in g]
    np.testing.assert_allclose(lin["drift"], want)
    lam = np.array(marg["param"])
    np.testing.assert_allclose(marg["drift"], 0.5 * lam, rtol=1e-12)
    np.testing.assert_allclose(marg["xi_ratio"], 0.5)
    assert ("massless", (8, 3, 3), 0.25) in calls
    assert ("drift", (3, 3, 3), 5e-4, 0.1) in calls


def test_ppo_run_dir_is_a_marker_with_its_own_env(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from flockenv.wrappers import FlockVecEnv

    run_dir = tmp_path / "ppo_run"
    run_dir.mkdir()
    feats = ["nbr_speed", "speed_diff"]
    env = {"L": 3, "features": feats, "substeps": 5, "a_max": 2.0}
    venv = FlockVecEnv([env], seed=0)
    PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu").save(
        run_dir / "model.zip"
    )
    venv.close()
    (run_dir / "run.json").write_text(json.dumps({"env": env, "note": "untrained, for tests"}))
    cfg = load_config(
        SMOKE, ["families={linear: [0.1, 1.0]}", "seeds=[0]", f"learned=[{str(run_dir)!r}]"]
    )
    job = FR.learned_jobs(cfg)[0]
    # The model's training env arguments (observation features, decision interval) go on
    # top of the frontier's env; the physics stay the frontier's.
    assert job["env"]["substeps"] == 5 and job["env"]["features"] == feats
    assert job["env"]["T"] == 5.0e-4 and job["every"] == 20 // 5
    res = F.run(cfg, out=tmp_path / "out")
    (row,) = [r for r in res.rows if r["kind"] == "learned"]
    assert row["n_seeds"] == 1 and math.isfinite(row["xi_ratio"]) and math.isfinite(row["drift"])
    # An incompatible decision interval is refused at load time, naming both numbers.
    with pytest.raises(ConfigError, match=r"sample_every=8 .*substeps=5"):
        load_config(SMOKE, ["run.sample_every=8", f"learned=[{str(run_dir)!r}]"])
