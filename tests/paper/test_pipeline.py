import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from flockenv.paper import analysis as an
from flockenv.paper.claims import evaluate_claims
from flockenv.paper.reproduce import analyse, default_config, main, projected_cost
from flockenv.simulate import load_result
from flockenv.sweep import Store, load_sweep, run_sweep, sweep_from_dict
from flockenv.theory import linear_typical_speed, marginal_typical_speed

ROOT = Path(__file__).resolve().parents[2]

TINY = {
    "name": "tiny-paper",
    "base": {
        "sim": {"v0": 0.1, "T": 5.0e-4},
        "run": {
            "steps": 800,
            "thermalize": 100,
            "sample_every": 100,
            "corr_every": 200,
            "checkpoint_every": 400,
        },
    },
    "grid": {
        "law": [
            {"control": "linear", "g": 1.0e-3},
            {"control": "linear", "g": 1.0},
            {"control": "marginal", "lam": 0.1},
        ],
        "L": [3, 4],
        "seed": [0, 1],
    },
    # A longer run of one point: the tables must pick it over the short ones.
    "blocks": [
        {
            "set": {"steps": 1600},
            "grid": {"control": ["linear"], "g": [1.0e-3], "L": [3], "seed": [0]},
        }
    ],
    "analysis": {
        "lam": 0.1,
        "gs": [1.0e-3, 1.0],
        "fig4_L": [3, 4],
        "xi_min_L": 3,
        "n_blocks": 4,
        "time_window": 2.0,
    },
}


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper")
    spec = sweep_from_dict({**TINY, "store": str(root / "store")})
    assert run_sweep(spec, workers=0, progress=False).ok
    return spec


def _read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_block_stat_on_known_series():
    x = np.r_[np.zeros(50), np.ones(50)]
    st = an.block_stat([x, x + 1.0], n_blocks=2)
    assert st.mean == pytest.approx(1.0)
    assert (st.first, st.second) == (pytest.approx(0.5), pytest.approx(1.5))
    # block means 0, 1, 1, 2 -> sem = std([0,1,1,2], ddof=1)/2
    assert st.sem == pytest.approx(np.std([0, 1, 1, 2], ddof=1) / 2)
    assert math.isnan(an.block_stat([np.array([np.nan])]).mean)


def test_tables_recompute_from_result_files(tiny_store):
    runs = an.load_store(tiny_store.store)
    assert len(runs) == 13
    xi_rows = an.xi_table(runs, n_blocks=4)
    speed_rows = an.speed_table(runs, n_blocks=4)
    assert len(xi_rows) == len(speed_rows) == 6  # 3 laws x 2 sizes
    st = Store(tiny_store.store)
    by = {}
    for e in st.entries().values():
        by.setdefault(
            (e["sim"]["control"], e["sim"]["g"], e["sim"]["lam"], e["N"], e["run"]["steps"]), []
        ).append(load_result(st.root / e["path"]))
    row = next(r for r in xi_rows if r["control"] == "marginal" and r["L"] == 4)
    res = by[("marginal", 1.0, 0.1, 64, 800)]
    assert row["n_runs"] == 2
    assert row["xi"] == pytest.approx(np.mean([np.nanmean(r["xi"]) for r in res]))
    # The longest run of (linear 1e-3, L=3) is the only one used for that point.
    row = next(r for r in speed_rows if r["control"] == "linear" and r["g"] == 1e-3 and r["L"] == 3)
    (long_run,) = by[("linear", 1.0e-3, 1.0, 27, 1600)]
    assert row["n_runs"] == 1 and row["t_run"] == pytest.approx(16.0)
    assert row["s_over_v0"] == pytest.approx(long_run["s"].mean() / 0.1)
    assert row["theory_typical"] == pytest.approx(linear_typical_speed(27, 1e-3, 5e-4, 0.1) / 0.1)
    assert row["relax_times"] == pytest.approx(16.0 * 2e-3)
    row = next(r for r in speed_rows if r["control"] == "marginal" and r["L"] == 4)
    assert row["theory_typical"] == pytest.approx(marginal_typical_speed(64, 0.1, 5e-4, 0.1) / 0.1)


def test_single_bird_distribution_is_normalised_and_width_matches_samples(tiny_store):
    runs = an.load_store(tiny_store.store)
    dens, widths = an.single_speed_table(runs, [("linear", 1e-3), ("marginal", 0.1)], [3, 4])
    assert len(widths) == 4
    for w in widths:
        rows = [
            r
            for r in dens
            if (r["control"], r["param"], r["L"]) == (w["control"], w["param"], w["L"])
        ]
        dx = rows[1]["v_over_v0"] - rows[0]["v_over_v0"]
        assert sum(r["density"] for r in rows) * dx == pytest.approx(1.0)
        assert 0.5 < w["mean"] < 1.5 and 0 < w["std"] < 0.5
        assert w["q05"] < w["mean"] < w["q95"]
        assert w["frac_beyond_edges"] == pytest.approx(0.0, abs=1e-12)


def test_analyse_writes_figures_csvs_and_claims(tiny_store, tmp_path):
    out = tmp_path / "fig"
    claims = analyse(tiny_store.store, out, TINY["analysis"], ("fig3", "fig4"), "tiny")
    for name in ("fig3.png", "fig4.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    xi = _read_csv(out / "fig3_xi.csv")
    assert len(xi) == 6 and {"xi", "xi_sem", "eq5_xi_bulk", "xi_first_half"} <= set(xi[0])
    lin1 = next(r for r in xi if r["control"] == "linear" and float(r["g"]) == 1.0)
    assert float(lin1["eq5_xi_bulk"]) == pytest.approx(math.sqrt(float(lin1["nn_mean"])), rel=1e-5)
    assert len(_read_csv(out / "fig4_widths.csv")) == 4
    assert set(claims) == {"a", "b", "c", "d"}
    for c in claims.values():
        assert isinstance(c["reproduced"], bool) and c["text"]
    saved = json.loads((out / "claims.json").read_text())
    assert saved["d"]["N_values"] == [27, 64]
    md = (out / "claims.md").read_text()
    assert md.count("reproduced") >= 4


def test_claims_verdicts_follow_their_tests():
    def xi_rows(control, key, val, xis):
        return [
            {
                "control": control,
                key: val,
                "g" if key == "lam" else "lam": math.nan,
                "L": L,
                "N": L**3,
                "xi": x,
                "xi_sem": 0.01,
                "xi_first_half": x,
                "xi_second_half": x,
                "eq5_xi_bulk": 2.45,
            }
            for L, x in zip((4, 8, 16), xis, strict=True)
        ]

    def s_rows(control, key, val, ss, th):
        return [
            {
                "control": control,
                key: val,
                "g" if key == "lam" else "lam": math.nan,
                "N": L**3,
                "s_over_v0": s,
                "s_sem": 0.01,
                "theory_mean": t,
                "theory_typical": t,
                "relax_times": 10.0,
            }
            for L, s, t in zip((4, 8, 16), ss, th, strict=True)
        ]

    xi = (
        xi_rows("marginal", "lam", 0.1, [0.4, 0.8, 1.6])
        + xi_rows("linear", "g", 1e-3, [0.4, 0.8, 1.6])
        + xi_rows("linear", "g", 1.0, [0.4, 0.5, 0.55])
    )
    sp = (
        s_rows("marginal", "lam", 0.1, [0.99, 0.99, 0.99], [1, 1, 1])
        + s_rows("linear", "g", 1e-3, [1.5, 1.2, 1.05], [1.5, 1.2, 1.05])
        + s_rows("linear", "g", 1.0, [1.0, 1.0, 1.0], [1, 1, 1])
    )
    widths = [
        {"control": c, "param": p, "N": n, "std": sd, "mean": 1.0, "t_run": 10.0}
        for c, p, sd in (("linear", 1e-3, 0.3), ("marginal", 0.1, 0.1))
        for n in (64, 512)
    ]
    cl = evaluate_claims(xi, sp, widths, lam=0.1)
    assert all(cl[k]["reproduced"] for k in "abcd")
    assert cl["a"]["pearson_r"] == pytest.approx(1.0)
    assert cl["c"]["xi_over_L_ratio"] == pytest.approx((0.55 / 16) / (0.4 / 4))
    # A marginal xi/L that halves is not scale-free, whatever its Pearson r.
    xi[1]["xi"], xi[2]["xi"] = 0.6, 0.8
    cl = evaluate_claims(xi, sp, widths, lam=0.1)
    assert cl["a"]["pearson_r"] > 0.95 and not cl["a"]["reproduced"]


def test_reproduce_main_no_run_on_existing_store(tiny_store, tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({**TINY, "store": str(tiny_store.store)}))
    assert main(["fig4", "--config", str(cfg), "--no-run", "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "fig4.png").exists() and not (tmp_path / "o" / "fig3.png").exists()
    assert "(d)" in capsys.readouterr().out


@pytest.mark.parametrize("scale", ["quick", "medium", "paper"])
def test_paper_configs_expand_and_quick_fits_its_budget(scale):
    spec = load_sweep(default_config(scale))
    cost = projected_cost(spec)
    laws = {
        (p.sim.control, p.sim.g if p.sim.control == "linear" else p.sim.lam) for p in spec.points
    }
    assert laws == {
        ("linear", 1e-3),
        ("linear", 1e-2),
        ("linear", 0.1),
        ("linear", 1.0),
        ("marginal", spec.analysis["lam"]),
    }
    assert all(p.sim.T / p.sim.v0**2 == pytest.approx(0.05) for p in spec.points)
    if scale == "quick":
        # 15 min on 2 workers at a pessimistic 1.5 M particle-steps/s each.
        assert cost["particle_steps"] <= 15 * 60 * 2 * 1.5e6
    if scale == "paper":
        assert max(p.sim.N for p in spec.points) >= 2.8e5
        assert {p.run.steps for p in spec.points} == {1_200_000}


def test_every_sweep_config_in_the_repo_loads():
    files = sorted((ROOT / "configs" / "sweep").glob("*.yaml"))
    assert files
    for f in files:
        assert load_sweep(f).points


def test_xi_ratio_table_and_claims_on_a_store_with_two_sizes(tiny_store, tmp_path):
    runs = an.load_store(tiny_store.store)
    rows = an.xi_ratio_table(runs, ("marginal", 0.1), ("linear", 1e-3), n_blocks=4, xi_min_L=3)
    assert [r["L"] for r in rows] == [3, 4]
    # At L = 3 the reference's longest run (1600 steps, seed 0) is not the marginal runs'
    # match: the 800-step runs of both seeds are.
    r3 = rows[0]
    assert (r3["t_run"], r3["seeds"], r3["n_runs"]) == (8.0, "0 1", 2)
    st = Store(tiny_store.store)
    xi = {}
    for e in st.entries().values():
        law = (e["sim"]["control"], e["sim"]["lam" if e["sim"]["control"] == "marginal" else "g"])
        matched = law in (("marginal", 0.1), ("linear", 1e-3)) and e["run"]["steps"] == 800
        if e["N"] == 27 and matched:
            xi.setdefault(law[0], []).append(np.nanmean(load_result(st.root / e["path"])["xi"]))
    assert r3["ratio"] == pytest.approx(np.mean(xi["marginal"]) / np.mean(xi["linear"]))
    # Two sizes: no trend claim is made from them, whatever their Pearson r (the run-by-run
    # ratio table matches both sizes).
    claims = analyse(tiny_store.store, tmp_path / "o", TINY["analysis"], ("fig4",), "tiny")
    assert claims["a"]["verdict"].startswith("not enough data (2 sizes with a matched reference")
    for k in "bc":
        assert claims[k]["verdict"].startswith("not enough data (2 ")
    for k in "abc":
        assert claims[k]["reproduced"] is False and not claims[k]["enough_data"]
