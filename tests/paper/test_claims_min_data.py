"""Claims need enough data; claim (a) is judged against a massless reference; Fig. 3a's eq. (5).

Synthetic tables only (no simulation)."""

import math

import numpy as np
import pytest

from flockenv.paper import analysis as an
from flockenv.paper import claims as cl
from flockenv.paper import figures as fg
from flockenv.paper.reproduce import write_csv


def xi_rows(control, val, Ls, xis, sem=0.01, n_runs=2, t_run=300.0, eq5=2.45):
    key, other = ("lam", "g") if control == "marginal" else ("g", "lam")
    return [
        {
            "control": control,
            key: val,
            other: math.nan,
            "L": L,
            "N": L**3,
            "n_runs": n_runs,
            "t_run": t_run,
            "xi": x,
            "xi_sem": sem,
            "xi_first_half": x,
            "xi_second_half": x,
            "eq5_xi_bulk": eq5,
            "T": 5e-4,
            "seeds": " ".join(str(s) for s in range(n_runs)),
        }
        for L, x in zip(Ls, xis, strict=True)
    ]


def s_rows(control, val, Ls, ss, n_runs=2):
    key, other = ("lam", "g") if control == "marginal" else ("g", "lam")
    return [
        {
            "control": control,
            key: val,
            other: math.nan,
            "L": L,
            "N": L**3,
            "n_runs": n_runs,
            "s_over_v0": s,
            "s_sem": 0.01,
            "theory_mean": s,
            "theory_typical": s,
            "relax_times": 10.0,
        }
        for L, s in zip(Ls, ss, strict=True)
    ]


def widths(Ns=(64, 512, 1728)):
    return [
        {"control": c, "param": p, "N": n, "std": sd, "mean": 1.0, "t_run": 10.0, "L": 0}
        for c, p, sd in (("linear", 1e-3, 0.3), ("marginal", 0.1, 0.1))
        for n in Ns
    ]


LS = (4, 8, 12, 16)
# A massless reference whose xi/L falls with L (finite size), as measured at these sizes.
REF = [0.58, 0.87, 1.12, 1.33]


def tables(marginal_xi, Ls=LS, ref=REF, ref_kw=None, m_kw=None, s_n_runs=2):
    xi = xi_rows("marginal", 0.1, Ls, marginal_xi, **(m_kw or {})) + xi_rows(
        "linear", 1e-3, Ls, ref[: len(Ls)], **(ref_kw or {})
    )
    xi += xi_rows("linear", 1.0, Ls, [0.5, 0.7, 0.72, 0.73][: len(Ls)])
    sp = (
        s_rows("marginal", 0.1, Ls, [0.98] * len(Ls), s_n_runs)
        + s_rows("linear", 1e-3, Ls, [1.5, 1.2, 1.1, 1.05][: len(Ls)], s_n_runs)
        + s_rows("linear", 1.0, Ls, [1.0] * len(Ls), s_n_runs)
    )
    return xi, sp


def test_two_sizes_never_reproduce_a_trend_even_with_pearson_r_one():
    xi, sp = tables([0.58, 0.87], Ls=(4, 8))
    c = cl.evaluate_claims(xi, sp, widths(), lam=0.1)
    assert c["a"]["pearson_r"] == pytest.approx(1.0)
    for k in "abc":
        assert c[k]["reproduced"] is False and c[k]["enough_data"] is False
        assert c[k]["verdict"].startswith("not enough data (2 ")
        assert "need ≥ 3" in c[k]["verdict"]
    assert c["d"]["verdict"] == "reproduced"  # per-size comparison at 3 common N
    md = cl.claims_markdown(c, "h")
    for line in md.splitlines()[2:5]:
        assert "not enough data" in line and "— reproduced" not in line
        assert "NOT reproduced" not in line


def test_claim_a_is_judged_by_the_ratio_to_the_massless_reference_not_by_xi_over_L():
    # The marginal xi tracks the reference: xi/L falls by 40 % (the old test would say
    # "not scale-free"), but the ratio is 1 at every L: scale-free.
    xi, sp = tables([x * 1.005 for x in REF])
    a = cl.evaluate_claims(xi, sp, widths(), lam=0.1)["a"]
    assert a["xi_over_L_ratio"] < 0.8  # kept as information
    assert a["ratio"] == pytest.approx([1.005] * 4)
    assert a["scale_free"] and a["s_flat"] and a["verdict"] == "reproduced" and a["reproduced"]
    assert "For information only" in a["text"] and "ξ/ξ_ref" in a["text"]
    # Below the reference and falling with L (a massive law): not scale-free, whatever its
    # Pearson r.
    xi, sp = tables([0.57, 0.84, 1.04, 1.18])
    a = cl.evaluate_claims(xi, sp, widths(), lam=0.1)["a"]
    assert a["pearson_r"] > 0.98 and not a["scale_free"]
    assert a["verdict"] == "NOT reproduced" and a["ratio_slope"] < 0


def test_a_downward_trend_within_each_error_bar_still_fails():
    # Eight sizes, every ratio within 2 errors of 1, but together a significant decline.
    Ls = tuple(range(4, 20, 2))
    ref = [0.3 + 0.07 * L for L in Ls]
    factors = np.linspace(1.03, 0.97, len(Ls))
    xi = xi_rows("marginal", 0.1, Ls, [r * f for r, f in zip(ref, factors, strict=True)], sem=0.025)
    xi += xi_rows("linear", 1e-3, Ls, ref, sem=0.002)
    sp = s_rows("marginal", 0.1, Ls, [0.98] * len(Ls))
    a = cl.evaluate_claims(xi, sp, widths(), lam=0.1)["a"]
    assert a["ratio_max_pull"] <= cl.RATIO_SIGMAS
    assert a["ratio_slope"] + cl.RATIO_SIGMAS * a["ratio_slope_err"] < 0
    assert a["verdict"] == "NOT reproduced" and not a["scale_free"]


def test_claim_a_without_a_matched_reference_is_not_judged():
    xi, sp = tables(REF)
    no_ref = [r for r in xi if not (r["control"] == "linear" and r["g"] == 1e-3)]
    a = cl.evaluate_claims(no_ref, sp, widths(), lam=0.1)["a"]
    assert a["verdict"] == (
        "not enough data (no linear g=0.001 reference at the same T, seeds and sizes)"
    )
    assert a["reproduced"] is False
    # A reference of other run length, T or seeds does not count as matched.
    for kw in ({"t_run": 5000.0}, {"n_runs": 1}):
        xi, sp = tables(REF, ref_kw=kw)
        a = cl.evaluate_claims(xi, sp, widths(), lam=0.1)["a"]
        assert not a["enough_data"] and "reference" in a["verdict"]
    xi, sp = tables(REF)
    for r in xi:
        if r["control"] == "linear" and r["g"] == 1e-3 and r["L"] >= 12:
            r["T"] = 1e-3
    a = cl.evaluate_claims(xi, sp, widths(), lam=0.1)["a"]
    assert a["verdict"] == "not enough data (2 sizes with a matched reference; need ≥ 3)"


def test_error_bars_need_two_seeds():
    # One seed everywhere: the ratio test and the eq. (6) test have no trustworthy error.
    xi, sp = tables(REF, ref_kw={"n_runs": 1}, m_kw={"n_runs": 1}, s_n_runs=1)
    c = cl.evaluate_claims(xi, sp, widths(), lam=0.1)
    assert "1 seed at L=4, L=8, L=12, L=16; need ≥ 2 for an error bar" in c["a"]["verdict"]
    assert c["b"]["verdict"] == "not enough data (1 seed at N=64; need ≥ 2 for an error bar)"
    assert c["c"]["verdict"] == "reproduced"  # no error bar in (c)'s test


def test_claim_d_needs_two_common_sizes():
    xi, sp = tables(REF)
    d = cl.evaluate_claims(xi, sp, widths(Ns=(64,)), lam=0.1)["d"]
    assert d["verdict"] == "not enough data (1 size with both laws; need ≥ 2)"
    assert d["N_values"] == [64] and d["reproduced"] is False


def test_explicit_ratio_rows_take_precedence_and_claims_reload_from_csvs(tmp_path):
    xi, sp = tables(REF)
    ratio = [
        {"L": L, "N": L**3, "n_runs": 2, "ratio": 0.8, "ratio_err": 0.01, "xi": 0.8 * x}
        | {"xi_sem": 0.01, "xi_ref": x, "xi_ref_sem": 0.01}
        for L, x in zip(LS, REF, strict=True)
    ]
    a = cl.evaluate_claims(xi, sp, widths(), lam=0.1, ratio_rows=ratio)["a"]
    assert a["verdict"] == "NOT reproduced" and a["ratio"] == [0.8] * 4
    # The same verdicts from the CSVs of a reproduction folder (no store, no simulation).
    write_csv(tmp_path / "fig3_xi.csv", xi)
    write_csv(tmp_path / "fig3_speed.csv", sp)
    write_csv(tmp_path / "fig4_widths.csv", widths())
    analysis = {"lam": 0.1, "gs": [1e-3, 1.0], "xi_min_L": 4}
    direct = cl.evaluate_claims(xi, sp, widths(), lam=0.1)
    again = cl.claims_from_csvs(tmp_path, analysis)
    assert {k: v["verdict"] for k, v in again.items()} == {
        k: v["verdict"] for k, v in direct.items()
    }
    write_csv(tmp_path / "fig3_xi_ratio.csv", ratio)
    assert cl.claims_from_csvs(tmp_path, analysis)["a"]["verdict"] == "NOT reproduced"
    (tmp_path / "claims.md").write_text("Claims measured: synthetic\n")
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("analysis: {lam: 0.1, gs: [0.001, 1.0], xi_min_L: 4}\n")
    assert cl.main([str(tmp_path), "--config", str(cfg)]) == 0
    md = (tmp_path / "claims.md").read_text()
    assert md.startswith("Claims measured: synthetic\n") and md.count("\n- **") == 4
    assert (tmp_path / "claims.json").exists()


def _run(law, L, seed, t_run, xi, T=5e-4):
    sim = {"control": law[0], "T": T, "v0": 0.1, "J": 1.0, "r_c": 1.2, "dt": 0.01}
    return an.RunData(
        run_id=f"{law}{L}{seed}{t_run}",
        law=law,
        L=L,
        N=L**3,
        sim=sim,
        t_run=t_run,
        series={"xi": np.asarray(xi, dtype=float)},
        speed_hist=np.zeros(1),
        speed_edges=np.zeros(2),
        seed=seed,
    )


def test_xi_ratio_table_pairs_runs_of_the_same_seeds_length_and_T():
    m, ref = ("marginal", 0.1), ("linear", 1e-3)
    runs = [
        _run(m, 4, 0, 300.0, [1.0, 1.0]),
        _run(m, 4, 1, 300.0, [2.0, 2.0]),
        _run(ref, 4, 0, 300.0, [2.0, 2.0]),
        _run(ref, 4, 1, 300.0, [2.0, 2.0]),
        _run(ref, 4, 0, 5000.0, [9.0, 9.0]),  # longer, one seed: not the best match
        _run(m, 8, 0, 300.0, [3.0, 3.0]),
        _run(ref, 8, 0, 300.0, [3.0, 3.0], T=1e-3),  # other T: no match at L = 8
    ]
    rows = an.xi_ratio_table(runs, m, ref, n_blocks=2)
    assert [r["L"] for r in rows] == [4]
    (r,) = rows
    assert (r["seeds"], r["n_runs"], r["t_run"]) == ("0 1", 2, 300.0)
    assert r["ratio"] == pytest.approx(1.5 / 2.0)
    assert r["xi_ref"] == pytest.approx(2.0) and r["ratio_err"] >= 0


def test_eq5_lines_split_inside_and_off_scale():
    xi = xi_rows("linear", 1.0, (4, 8), [0.5, 0.7], eq5=0.72) + xi_rows(
        "linear", 1e-3, (4, 8), [0.6, 0.9], eq5=77.5
    )
    inside, off = fg.eq5_lines(xi, [1e-3, 1.0], (0.4, 1.0))
    assert inside == [(1.0, 0.72)] and off == [(1e-3, 77.5)]


@pytest.mark.parametrize("eq5", [2.45, 0.72])
def test_fig3a_has_an_eq5_legend_entry_only_for_a_visible_line(eq5):
    import matplotlib.pyplot as plt

    xi = (
        xi_rows("linear", 1.0, LS, [0.5, 0.7, 0.72, 0.73], eq5=eq5)
        + xi_rows("linear", 1e-3, LS, REF, eq5=77.5)
        + xi_rows("marginal", 0.1, (4, 8), [0.6, 0.85])
    )
    sp = s_rows("linear", 1.0, LS, [1.0] * 4) + s_rows("marginal", 0.1, LS, [0.98] * 4)
    fig = fg.fig3_figure(
        xi, sp, [], [], gs=[1e-3, 1.0], lam=0.1, T=5e-4, v0=0.1, xi_min_L=4, title="t"
    )
    try:
        a, c = fig.axes[0], fig.axes[3]
        labels = a.get_legend_handles_labels()[1]
        eq5_labels = [x for x in labels if "eq. (5)" in x]
        texts = " ".join(t.get_text() for t in a.texts)
        lo, hi = a.get_ylim()
        lines = [ln for ln in a.get_lines() if "eq. (5)" in str(ln.get_label())]
        if eq5 > hi:  # off scale: no line, no legend entry, a note in the panel
            assert eq5_labels == [] and lines == []
            assert "off scale" in texts and "g=1: ξ = 2.45" in texts
            assert "dotted" not in a.get_title()
        else:
            assert eq5_labels == ["eq. (5) g=1: ξ=0.72"] and "dotted" in a.get_title()
            assert all(lo <= y <= hi for ln in lines for y in ln.get_ydata())
        assert "g=0.001: ξ = 77.5" in texts  # always off scale here
        # Panel c: two marginal sizes, so no fit and no Pearson r in its legend.
        assert not any("fit" in x for x in c.get_legend_handles_labels()[1])
    finally:
        plt.close(fig)
