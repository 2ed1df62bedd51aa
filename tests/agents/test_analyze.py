"""Known answers of the controller analysis (agents/analyze.py) and its CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agents import analyze as A
from agents.laws import MLPLaw, PolynomialLaw, save_law
from agents.policies import load_policy

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "tests" / "configs" / "analyze" / "smoke.yaml"
DELTA = 0.2

REQUIRED_KEYS = {
    "spec",
    "label",
    "kind",
    "features",
    "env_kwargs",
    "v0",
    "probe",
    "typical_obs",
    "feature_sensitivity",
    "f_at_v0",
    "slope_at_v0",
    "cubic_coefficient",
    "restoring_force",
    "restoring",
    "asymmetry",
    "marginality_index",
    "g_slope",
    "g_equivalent",
    "g_fit_rel_rms",
    "lam_equivalent",
    "lam_fit_rel_rms",
    "fit",
    "aic",
    "bic",
    "aic_weights",
    "bic_weights",
    "best_model",
    "best_model_aic",
    "noise_floor",
    "evaluation",
}
ROW_KEYS = {
    "size",
    "N",
    "L",
    "seeds",
    "steps",
    "s_over_v0",
    "s_over_v0_sd",
    "s_std",
    "xi_over_L",
    "xi_over_L_sd",
    "polarization",
    "reward",
    "reward_sd",
    "drift_penalty",
    "speed_mean",
    "speed_std",
    "speed_hist",
    "s_eq7",
    "terminated",
}


def shape(spec, cfg=None):
    return A.analyze_controller(spec, cfg or A.AnalyzeConfig())


def strict_loads(text):
    def bad(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=bad)


def marginal_abs(lam, u):
    """|8 lam u (1 - u^2)^3| at v0 = 1."""
    return abs(8.0 * lam * u * (1.0 - u * u) ** 3)


# ------------------------------------------------------------------ known answers
def test_linear_law_known_answers():
    r = shape("baseline:linear:g=0.01")
    assert abs(r["marginality_index"]) < 0.02
    assert r["slope_at_v0"] == pytest.approx(-0.02, rel=1e-3)
    assert abs(r["asymmetry"]) < 1e-9
    assert r["best_model"] == "linear" and r["best_model_aic"] == "linear"
    assert r["bic_weights"]["linear"] > 0.9
    assert r["restoring"] and r["restoring_force"] == pytest.approx(2 * 0.01 * DELTA, rel=1e-9)
    assert r["g_equivalent"] == pytest.approx(0.01, rel=1e-9)
    assert r["g_slope"] == pytest.approx(0.01, rel=1e-9)
    assert r["g_fit_rel_rms"] < 1e-9
    assert abs(r["cubic_coefficient"]) < 1e-9
    assert abs(r["f_at_v0"]) < 1e-15
    # The exact law is fitted exactly: the noise floor keeps the likelihood finite.
    assert math.isfinite(r["bic"]["linear"]) and r["fit"]["linear"]["rel_rms"] < 1e-12
    assert r["typical_obs"] is None and r["feature_sensitivity"] == {}


def test_marginal_law_known_answers():
    lam = 0.1
    r = shape(f"baseline:marginal:lam={lam}")
    assert r["marginality_index"] > 0.98
    assert abs(r["slope_at_v0"]) < 1e-5
    assert r["best_model"] == "marginal" and r["best_model_aic"] == "marginal"
    assert r["bic_weights"]["marginal"] > 0.99
    # Paper: accelerating fluctuations are pushed back harder than decelerating ones.
    hi, lo = marginal_abs(lam, 1 + DELTA), marginal_abs(lam, 1 - DELTA)
    assert r["asymmetry"] > 0
    assert r["asymmetry"] == pytest.approx((hi - lo) / (hi + lo), abs=1e-9)  # 0.465
    assert r["restoring_force"] == pytest.approx((hi + lo) / 2, rel=1e-9)
    assert r["lam_equivalent"] == pytest.approx(lam, rel=1e-9)
    assert r["lam_fit_rel_rms"] < 1e-9
    # f = -8 lam (8x^3 + 20x^4 + 18x^5 + 7x^6 + x^7): Taylor x^3 coefficient -64 lam. The
    # degree-5 fit over the probe also absorbs part of the x^6, x^7 tail into x^3: by the
    # linearity of least squares, the fitted coefficient is -64 lam plus the x^3 coefficient
    # of the degree-5 fit of the tail alone (here -6.4 + 0.037).
    assert r["cubic_coefficient"] == pytest.approx(-64 * lam, rel=0.01)
    x = np.asarray(r["probe"]["u"]) - 1.0
    tail = -8 * lam * (7 * x**6 + x**7)
    bias = np.polynomial.polynomial.polyfit(x, tail, 5)[3]
    assert r["cubic_coefficient"] == pytest.approx(-64 * lam + bias, abs=1e-8)
    # The probe matches the formula.
    u = np.asarray(r["probe"]["u"])
    np.testing.assert_allclose(r["probe"]["f"], 8 * lam * u * (1 - u * u) ** 3, atol=1e-15)


def test_quartic_law_known_answers():
    g = 0.1
    r = shape(f"baseline:quartic:g={g}")
    # f = g v (1 - v^2) = -g (2x + 3x^2 + x^3): slope -2g, R = g (2 Delta + Delta^3),
    # M = 1 - 2 g Delta / R = Delta^2 / (2 + Delta^2).
    m = DELTA**2 / (2 + DELTA**2)
    assert r["marginality_index"] == pytest.approx(m, abs=1e-9)
    assert 0.0 < r["marginality_index"] < 0.5  # between linear (0) and marginal (1)
    assert r["slope_at_v0"] == pytest.approx(-2 * g, rel=1e-9)
    assert r["restoring_force"] == pytest.approx(g * (2 * DELTA + DELTA**3), rel=1e-9)
    assert r["cubic_coefficient"] == pytest.approx(-g, rel=1e-9)  # exact cubic
    hi, lo = g * (1 + DELTA) * ((1 + DELTA) ** 2 - 1), g * (1 - DELTA) * (1 - (1 - DELTA) ** 2)
    assert r["asymmetry"] == pytest.approx((hi - lo) / (hi + lo), abs=1e-9)  # 0.294
    assert r["best_model"] == "quartic"
    assert r["fit"]["quartic"]["coef"]["a2"] == pytest.approx(-3 * g, rel=1e-9)


def test_zero_controller_is_not_restoring():
    r = shape("baseline:zero")
    assert r["restoring"] is False and r["marginality_index"] is None
    text = json.dumps(A._jsonable(r), allow_nan=False)
    assert strict_loads(text)["marginality_index"] is None


def test_fit_family_and_weights():
    x = np.linspace(-0.5, 0.5, 101)
    f = 1.0 - 2.0 * x + 0.5 * x**3
    fit = A.fit_family(x, f, (0, 1, 2, 3), sigma_floor=1e-6)
    assert fit["coef"]["a1"] == pytest.approx(-2.0) and abs(fit["coef"]["a2"]) < 1e-10
    assert math.isfinite(fit["aic"]) and math.isfinite(fit["bic"])
    lin = A.fit_family(x, f, (0, 1), sigma_floor=1e-6)
    assert lin["bic"] > fit["bic"] and lin["rss"] > fit["rss"]
    w = A._weights({"a": 0.0, "b": 2.0})
    assert w["a"] == pytest.approx(1 / (1 + math.exp(-1.0)))


# -------------------------------------------------------------------------- laws
def test_polynomial_law_json_matches_baselines(tmp_path):
    marg = save_law(PolynomialLaw([0.0, 0.0, 0.8]), tmp_path / "marginal_law.json")
    quart = save_law(PolynomialLaw([0.1]), tmp_path / "quartic_law.json")
    for path, base in ((marg, "baseline:marginal:lam=0.1"), (quart, "baseline:quartic:g=0.1")):
        a, b = shape(str(path)), shape(base)
        assert a["kind"] == "law" and a["best_model"] == b["best_model"]
        for key in ("marginality_index", "slope_at_v0", "cubic_coefficient", "asymmetry"):
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), key
        np.testing.assert_allclose(a["probe"]["f"], b["probe"]["f"], rtol=1e-12, atol=1e-15)


def test_mlp_law(tmp_path):
    # Odd network (b1 = b2 = 0): f(-x) = -f(x), so asymmetry 0; slope = scale sum(W1 W2).
    h, scale = 4, 0.1
    w1 = np.array([1.0, -0.5, 2.0, 0.3])
    w2 = np.array([-1.0, 0.8, -0.6, -0.2])
    law = MLPLaw(np.concatenate([w1, np.zeros(h), w2, [0.0]]), hidden=h, scale=scale)
    r = shape(str(save_law(law, tmp_path / "mlp_law.json")))
    assert r["kind"] == "law"
    assert r["slope_at_v0"] == pytest.approx(scale * float(w1 @ w2), rel=1e-6)
    assert abs(r["asymmetry"]) < 1e-12 and abs(r["f_at_v0"]) < 1e-15
    assert r["restoring"] and 0.0 <= r["marginality_index"] <= 1.0
    u = np.asarray(r["probe"]["u"])
    np.testing.assert_allclose(r["probe"]["f"], law.force(u), rtol=1e-12, atol=1e-15)
    # tanh(w x) = w x - (w x)^3 / 3 + ...: x^3 coefficient -scale sum(w2 w1^3) / 3, up to
    # the degree-5 fit's absorption of the higher orders.
    c3 = -scale * float(w2 @ w1**3) / 3
    assert r["cubic_coefficient"] == pytest.approx(c3, rel=0.2)


# --------------------------------------------------------------------------- PPO
@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from flockenv.wrappers import FlockVecEnv

    run = tmp_path_factory.mktemp("ppo_run")
    feats = ["nbr_speed", "speed_diff", "alignment", "nbr_count"]
    env = {"L": 3, "features": feats, "substeps": 5, "a_max": 2.0}
    venv = FlockVecEnv([env], seed=0)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    model.save(run / "model.zip")
    venv.close()
    (run / "run.json").write_text(json.dumps({"env": env, "note": "untrained, for tests"}))
    return run


def test_ppo_probe_follows_the_policy_layout(ppo_run, tmp_path):
    cfg = A.load_config(SMOKE, [f"cache_dir={tmp_path}"])
    pol = load_policy(str(ppo_run))
    r = A.analyze_controller(pol, cfg)
    assert r["kind"] == "ppo" and r["features"] == list(pol.features)
    cols = ["speed", "ref_speed", *pol.features]
    typ = r["typical_obs"]
    assert list(typ) == cols and all(
        typ[c]["q05"] <= typ[c]["median"] <= typ[c]["q95"] for c in cols
    )
    # Independent construction of the probe observations.
    u = np.asarray(r["probe"]["u"])
    obs = np.tile([typ[c]["median"] for c in cols], (len(u), 1))
    obs[:, 0], obs[:, 1] = u, 1.0
    obs[:, cols.index("speed_diff")] = u - typ["nbr_speed"]["median"]
    np.testing.assert_allclose(r["probe"]["f"], pol(obs).ravel(), rtol=1e-6, atol=1e-7)
    assert set(r["feature_sensitivity"]) == set(cols) - {"speed"}
    assert r["env_kwargs"]["substeps"] == 5
    strict_loads(json.dumps(A._jsonable(r), allow_nan=False))


def test_probe_observations_couple_speed_diff():
    cols = ("speed", "ref_speed", "nbr_speed", "speed_diff", "alignment")
    typ = {
        c: {"median": m, "q05": m, "q95": m}
        for c, m in zip(cols, [1.0, 1.0, 1.02, -0.02, 0.99], strict=True)
    }
    obs = A.probe_observations(np.array([0.8, 1.2]), cols, typ)
    np.testing.assert_allclose(obs[:, 3], [0.8 - 1.02, 1.2 - 1.02])
    np.testing.assert_allclose(obs[:, 4], 0.99)
    held = A.probe_observations(np.array([0.8]), cols, typ, couple_speed_diff=False)
    assert held[0, 3] == pytest.approx(-0.02)


# --------------------------------------------------------------------------- CLI
def test_cli_no_eval_writes_valid_json_and_plot(tmp_path, capsys):
    js, png = tmp_path / "a.json", tmp_path / "f.png"
    specs = ["baseline:linear:g=0.01", "baseline:marginal:lam=0.1", "baseline:zero"]
    rc = A.main(
        [*specs, "--no-eval", "--out", str(tmp_path), "--json", str(js), "--plot", str(png)]
    )
    assert rc == 0
    doc = strict_loads(js.read_text())
    assert doc["format"] == A.FORMAT and len(doc["controllers"]) == 3
    for c in doc["controllers"]:
        assert REQUIRED_KEYS <= set(c)
        assert c["evaluation"] is None
        assert len(c["probe"]["u"]) == len(c["probe"]["f"]) == 201
    assert [c["best_model"] for c in doc["controllers"][:2]] == ["linear", "marginal"]
    assert png.stat().st_size > 1000
    md = (tmp_path / "analysis.md").read_text()
    assert "marginal lam=0.1" in md
    assert "linear g=0.01" in capsys.readouterr().out


def test_bad_specs_are_named(tmp_path, capsys):
    assert A.main(["baseline:nonsense", "--no-eval", "--out", str(tmp_path)]) == 2
    assert "baseline:nonsense" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no_such_law.json"):
        A.analyze([str(tmp_path / "no_such_law.json")], evaluate_flock=False)
    with pytest.raises(ValueError, match="baseline:linear:q=1"):
        A.load("baseline:linear:q=1")
    assert A.main(["baseline:zero", "--config", str(tmp_path / "missing.yaml")]) == 2


def test_configs_load_and_reject_unknown_keys():
    cfg = A.load_config(A.DEFAULT_CONFIG)
    labels = [s.label for s in cfg.evaluation.sizes]
    assert labels == ["5^3", "7^3", "10^3", "40x5x5"]
    assert not {"3^3", "4^3", "6^3", "8^3"} & set(labels)  # no training size
    assert cfg.evaluation.hist_label == "7^3" and cfg.workers == 2
    smoke = A.load_config(SMOKE, ["evaluation.seeds=[1, 2]", "probe.delta=0.1"])
    assert smoke.evaluation.seeds == (1, 2) and smoke.probe.delta == 0.1
    with pytest.raises(A.ConfigError, match="nonsense"):
        A.load_config(SMOKE, ["probe.nonsense=1"])
    with pytest.raises(A.ConfigError):
        A.load_config(SMOKE, ["evaluation.baselines=[ppo_dir]"])


# -------------------------------------------------------------------- evaluation
def test_smoke_evaluation(tmp_path, ppo_run):
    out = tmp_path / "out"
    rc = A.main(
        [
            "baseline:linear:g=0.01",
            str(ppo_run),
            "--config",
            str(SMOKE),
            f"cache_dir={tmp_path / 'cache'}",
            "workers=2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert rc == 0
    doc = strict_loads((out / "analysis.json").read_text())
    lin, ppo = doc["controllers"]
    for c in (lin, ppo):
        ev = c["evaluation"]
        assert set(ev) == {"env", "protocol", "speed_bins", "results"}
        roles = {r["spec"]: r["role"] for r in ev["results"]}
        assert roles[c["spec"]] == "subject"
        assert roles["baseline:linear:g=0.1"] == roles["baseline:marginal:lam=0.1"] == "baseline"
        for res in ev["results"]:
            assert [row["size"] for row in res["sizes"]] == ["3^3", "6x3x3"]
            for row in res["sizes"]:
                assert ROW_KEYS <= set(row)
                assert sum(row["speed_hist"]) > 0 and len(row["speed_hist"]) == 200
                assert 0.5 < row["s_over_v0"] < 1.5 and 0 < row["speed_std"] < 0.5
    # The PPO model (substeps 5) runs on its own physics, with the baselines beside it.
    assert ppo["evaluation"]["env"]["substeps"] == 5 and lin["evaluation"]["env"]["substeps"] == 10
    lin_rows = {r["spec"]: r for r in lin["evaluation"]["results"]}
    eq7 = lin_rows["baseline:linear:g=0.01"]["sizes"][0]["s_eq7"]
    assert eq7 == pytest.approx(0.5 * (1 + math.sqrt(1 + 4 * 0.01 / (27 * 0.01))))
    assert lin_rows["baseline:marginal:lam=0.1"]["sizes"][0]["s_eq7"] is None
    assert (out / "evaluation.png").stat().st_size > 1000
    assert "### xi/L" in (out / "analysis.md").read_text()


# ------------------------------------------------------- shared rollout and outputs
def test_typical_observations_are_one_run_episode(ppo_run, tmp_path):
    from flockenv.env.config import FlockEnvConfig
    from flockenv.env.flock import FlockParallelEnv
    from flockenv.rollout import ObservationQuantiles, run_episode

    cfg = A.load_config(SMOKE, [f"cache_dir={tmp_path}"])
    pol = load_policy(str(ppo_run))
    typ = A.typical_observations(pol, cfg)
    t = cfg.typical
    env_cfg = FlockEnvConfig.from_dict(
        {
            **cfg.env,
            **pol.env_kwargs,
            "features": list(pol.features),
            "L": t.L,
            "box": None,
            "max_cycles": t.steps,
            "warm_start_seed": t.seed,
            "snapshot_dir": str(tmp_path),
        }
    )
    cols = ["speed", "ref_speed", *pol.features]
    # run_episode + ObservationQuantiles, composed here.
    env = FlockParallelEnv(env_cfg)
    rec = run_episode(pol, env, seed=t.seed, accumulators=[ObservationQuantiles(t.burn_in)])
    assert rec["steps"] == t.steps and rec["obs_rows"] == (t.steps - t.burn_in) * t.L**3
    q05, q50, q95 = rec["obs_quantiles"]
    for j, c in enumerate(cols):
        assert typ[c] == {"median": q50[j], "q05": q05[j], "q95": q95[j]}, c
    # The hand-written loop it replaced: the observations of steps k >= burn_in.
    obs, _ = env.reset_array(seed=t.seed)
    rows = []
    for k in range(t.steps):
        obs, _, term, trunc, _ = env.step_array(pol(obs))
        if k >= t.burn_in:
            rows.append(np.asarray(obs, dtype=np.float64))
        if term or trunc:
            break
    env.close()
    np.testing.assert_array_equal(
        np.quantile(np.concatenate(rows), [0.05, 0.5, 0.95], axis=0), rec["obs_quantiles"]
    )
    assert A.typical_observations(load_policy("baseline:zero"), cfg) is None


def test_unwritable_outputs_fail_before_the_analysis(tmp_path, capsys, monkeypatch):
    def no_analysis(*args, **kwargs):
        raise AssertionError("the analysis ran before the output paths were checked")

    monkeypatch.setattr(A, "analyze", no_analysis)
    folder = tmp_path / "a_folder"
    folder.mkdir()
    out = tmp_path / "out"
    rc = A.main(["baseline:zero", "--no-eval", "--out", str(out), "--json", str(folder)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "configuration error" in err and str(folder) in err and "is a directory" in err
    assert list(folder.iterdir()) == [] and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_folder"]  # no .tmp left
    # The same from Python (the function experiment.py calls), and for --plot / --out.
    with pytest.raises(A.ConfigError, match="JSON output"):
        A.run(["baseline:zero"], out=out, json_path=folder, evaluate_flock=False)
    with pytest.raises(A.ConfigError, match="force plot"):
        A.run(["baseline:zero"], out=out, plot_path=folder, evaluate_flock=False)
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    with pytest.raises(A.ConfigError, match="output folder"):
        A.run(["baseline:zero"], out=a_file, evaluate_flock=False)
    with pytest.raises(A.ConfigError, match="not a directory"):
        A.run(["baseline:zero"], out=out, json_path=a_file / "x.json", evaluate_flock=False)


def test_run_writes_what_main_writes(tmp_path):
    specs = ["baseline:linear:g=0.01", "baseline:zero"]
    res = A.run(specs, out=tmp_path, evaluate_flock=False)
    assert list(res.paths) == ["json", "force_plot", "report"]
    assert res.paths["json"] == tmp_path / "analysis.json"
    doc = strict_loads(res.paths["json"].read_text())
    assert [c["spec"] for c in doc["controllers"]] == specs == [r["spec"] for r in res.results]
    assert res.paths["report"].read_text() == res.report and res.wall_s >= 0
    assert res.paths["force_plot"].stat().st_size > 1000


def test_a_controller_keeps_its_colour_in_both_force_panels(tmp_path, monkeypatch):
    # A law that is not restoring (zero force) has no f / R curve: the laws after it must
    # keep the colour they have in the force panel.
    from agents.analyze import report

    figs = []
    monkeypatch.setattr(report, "save_figure", lambda fig, path: figs.append(fig) or path)
    specs = ["baseline:linear:g=0.1", "baseline:zero", "baseline:marginal:lam=0.01"]
    results = [shape(s) for s in specs]
    report.plot_forces(results, A.AnalyzeConfig(), tmp_path / "f.png")
    ax, ax2 = figs[0].axes
    # The controllers' lines come first (the black references after them).
    n = len(results)
    colour = {ln.get_label().split(" (")[0]: ln.get_color() for ln in ax.get_lines()[:n]}
    shapes = {ln.get_label(): ln.get_color() for ln in ax2.get_lines()[: n - 1]}
    labels = [r["label"] for r in results]
    assert labels[1] not in shapes
    for lab in (labels[0], labels[2]):
        assert shapes[lab] == colour[lab]
    assert colour[labels[0]] != colour[labels[2]]
