"""The paper's claims (a)-(d) of issue 5, each stated with the number this reproduction measured.

The verdicts are mechanical (thresholds below) so that a figure never says more than the
data: a claim is "reproduced" only if the measured number passes the stated test, and a
test runs only on enough data. Every claim carries ``verdict``: ``"reproduced"``, ``"NOT
reproduced"`` or ``"not enough data (...)"`` (what is missing, e.g. ``"2 sizes; need ≥ 3"``),
``enough_data`` and ``reproduced`` (``True`` only for a passed test: ``False`` both for a
failed test and for too little data).

Minimum data (a conclusion drawn from less says so instead of claiming anything):

* :data:`MIN_SIZES` = 3 sizes for any statement about how a quantity changes with L or N
  (a trend, a Pearson r, a ratio between the smallest and the largest L, the span of s
  over N): two points always lie on a line (Pearson r = ±1).
* :data:`MIN_SEEDS` = 2 runs (seeds) pooled in a point before a test uses its error bar
  (block errors of one run can badly underestimate the error of a slowly relaxing
  observable). Rows without an ``n_runs`` column (synthetic tables) are not checked.
* :data:`MIN_SIZES_EACH` = 2 sizes for a comparison stated "at every N".

The tests:

* (a) marginal, "ξ ∝ L (scale-free) and s(N) flat". Scale-free is judged against a massless
  reference, linear g = :data:`REF_G` (eq. 5 puts its ``xi_bulk`` far beyond every box), at
  the same T, seeds, run length and sizes: the ratio ``R(L) = ξ_marginal(L) / ξ_ref(L)``
  must be within :data:`RATIO_SIGMAS` standard errors of 1 at every L (≥ 3 sizes), and
  show no downward trend (the slope of a weighted fit of R against L is not below zero by
  more than :data:`RATIO_SIGMAS` of its error). Why not ξ/L = const: at these sizes ξ/L
  falls with L even for the massless reference (finite-size corrections to eq. 17), so
  that test would reject any law; ξ/L and the Pearson r of ξ vs L are kept as
  information only. Without a matched reference at ≥ 3 sizes, (a) is "not enough data".
  Flat: the span max - min of s/v0 over N (≥ 3 sizes) is <= 0.05.
* (b) linear g = 1e-3: the xi/L ratio (xi/L at L_max) / (xi/L at L_min) >= 0.8 (≥ 3
  sizes), and at the smallest N the simulated mean s within 3 block standard errors + 3 %
  of the mean of eq. (6) (≥ 2 seeds at that N, ≥ 3 sizes of s(N)); the deviation from
  eq. (7) and the relaxation times ``2 g t_run`` are reported.
* (c) linear g = 1: span of s/v0 over N <= 0.05 and the xi/L ratio < 0.8 (xi saturates),
  each over ≥ 3 sizes; xi at L_max against eq. (5) is reported.
* (d) std of |v_i|/v0 for linear g = 1e-3 and marginal: linear wider at every common N
  (≥ 2 sizes).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Sizes needed for a statement about a trend over L or N.
MIN_SIZES = 3
#: Runs (seeds) needed in a point before a test uses its error bar.
MIN_SEEDS = 2
#: Sizes needed for a comparison stated "at every N".
MIN_SIZES_EACH = 2
#: The massless reference of claim (a): linear control with this g.
REF_G = 1e-3
#: "Within its error": |R - 1| <= RATIO_SIGMAS * err(R) (and the same for the trend).
RATIO_SIGMAS = 2.0

REPRODUCED = "reproduced"
NOT_REPRODUCED = "NOT reproduced"


def not_enough(reason: str) -> str:
    """The verdict of a claim without enough data: ``not enough data (2 sizes; need ≥ 3)``."""
    return f"not enough data ({reason})"


def _sizes_reason(n: int, what: str = "sizes", need: int = MIN_SIZES) -> str | None:
    if n >= need:
        return None
    if n == 1 and what.startswith("sizes"):
        what = "size" + what[len("sizes") :]
    return f"{n} {what}; need ≥ {need}"


def _seeds_reason(rows: list[dict[str, Any]], size_key: str = "N") -> str | None:
    """Why the error bars of ``rows`` cannot be used (too few seeds), or ``None``."""
    few = [r for r in rows if r.get("n_runs") is not None and int(r["n_runs"]) < MIN_SEEDS]
    if not few:
        return None
    at = ", ".join(f"{size_key}={r[size_key]}" for r in few)
    n = min(int(r["n_runs"]) for r in few)
    return f"{n} seed{'s' if n != 1 else ''} at {at}; need ≥ {MIN_SEEDS} for an error bar"


def _verdict(claim: dict[str, Any], reasons: list[str | None], passed: bool) -> dict[str, Any]:
    reasons = [r for r in reasons if r]
    claim["enough_data"] = not reasons
    claim["verdict"] = (
        not_enough("; ".join(reasons)) if reasons else (REPRODUCED if passed else NOT_REPRODUCED)
    )
    claim["reproduced"] = bool(passed) and not reasons
    return claim


def _pick(rows: list[dict[str, Any]], control: str, key: str, value: float) -> list[dict]:
    return sorted(
        (r for r in rows if r["control"] == control and math.isclose(r[key], value)),
        key=lambda r: r["N"],
    )


def _xi_summary(rows: list[dict[str, Any]], xi_min_L: int) -> dict[str, float]:
    rows = [r for r in rows if r["L"] >= xi_min_L and np.isfinite(r["xi"])]
    if len(rows) < 2:
        return {"n_sizes": len(rows)}
    L = np.array([r["L"] for r in rows], dtype=float)
    xi = np.array([r["xi"] for r in rows])
    slope, icpt = np.polyfit(L, xi, 1)
    return {
        "n_sizes": len(rows),
        "L_min": float(L[0]),
        "L_max": float(L[-1]),
        "pearson_r": float(np.corrcoef(L, xi)[0, 1]),
        "slope": float(slope),
        "intercept": float(icpt),
        "xi_over_L_min": float(xi[0] / L[0]),
        "xi_over_L_max": float(xi[-1] / L[-1]),
        "xi_over_L_ratio": float((xi[-1] / L[-1]) / (xi[0] / L[0])),
        "xi_Lmax": float(xi[-1]),
        "xi_Lmax_sem": float(rows[-1]["xi_sem"]),
        "xi_Lmax_drift": float(rows[-1]["xi_second_half"] / rows[-1]["xi_first_half"] - 1),
    }


def _xi_text(x: dict[str, Any]) -> str:
    """ξ vs L in words (Pearson r, fit, ξ/L) when there are at least two sizes."""
    if "pearson_r" not in x:
        return f"ξ measured at {x.get('n_sizes', 0)} size(s)"
    return (
        f"ξ vs L over L={x['L_min']:.0f}..{x['L_max']:.0f} ({x['n_sizes']} sizes) has Pearson "
        f"r = {x['pearson_r']:.3f} (fit ξ = {x['slope']:.3f} L {x['intercept']:+.2f}); ξ/L goes "
        f"{x['xi_over_L_min']:.3f} → {x['xi_over_L_max']:.3f} (ratio {x['xi_over_L_ratio']:.2f})"
    )


def _span(rows: list[dict[str, Any]]) -> dict[str, Any]:
    s = np.array([r["s_over_v0"] for r in rows])
    return {
        "s_min": float(s.min()),
        "s_max": float(s.max()),
        "s_span": float(s.max() - s.min()),
        "N_values": [r["N"] for r in rows],
        "s_values": [float(x) for x in s],
    }


def _span_text(sp: dict[str, Any]) -> str:
    return (
        f"s/v0 spans {sp['s_min']:.4f}..{sp['s_max']:.4f} (span {sp['s_span']:.4f}) over "
        f"N={sp['N_values'][0]}..{sp['N_values'][-1]} ({len(sp['N_values'])} sizes)"
    )


def _same(a: dict[str, Any], b: dict[str, Any], key: str) -> bool:
    """Rows agree on ``key`` (or one of them does not say)."""
    if key not in a or key not in b:
        return True
    x, y = a[key], b[key]
    if isinstance(x, float | int) and isinstance(y, float | int):
        return math.isclose(float(x), float(y), rel_tol=1e-6)
    return str(x) == str(y)


def ratio_rows_from_xi_table(
    xi_rows: list[dict[str, Any]], lam: float, g_ref: float = REF_G, xi_min_L: int = 0
) -> list[dict[str, Any]]:
    """``ξ_marginal(L) / ξ_ref(L)`` from the Fig. 3 xi table, at the sizes where they match.

    The table keeps one point per (law, L) (the longest runs), so a size counts only if the
    two points agree on the run length, T, seeds and run count (the columns the table
    has); :func:`flockenv.paper.analysis.xi_ratio_table` matches run by run instead.
    """
    ref = {r["L"]: r for r in _pick(xi_rows, "linear", "g", g_ref)}
    out = []
    for r in _pick(xi_rows, "marginal", "lam", lam):
        q = ref.get(r["L"])
        if r["L"] < xi_min_L or q is None or not np.isfinite(r["xi"]) or not np.isfinite(q["xi"]):
            continue
        if not all(_same(r, q, k) for k in ("t_run", "T", "seeds", "n_runs")):
            continue
        ratio = r["xi"] / q["xi"]
        err = abs(ratio) * math.hypot(r["xi_sem"] / r["xi"], q["xi_sem"] / q["xi"])
        row = {
            "L": r["L"],
            "N": r["N"],
            "xi": r["xi"],
            "xi_sem": r["xi_sem"],
            "xi_ref": q["xi"],
            "xi_ref_sem": q["xi_sem"],
            "ratio": ratio,
            "ratio_err": err,
        }
        for k in ("t_run", "T", "seeds", "n_runs"):
            if k in r:
                row[k] = r[k]
        out.append(row)
    return out


def _ratio_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-L ratios, their worst pull from 1 and a weighted linear trend of R vs L."""
    rows = sorted(rows, key=lambda r: r["L"])
    L = np.array([r["L"] for r in rows], dtype=float)
    R = np.array([r["ratio"] for r in rows], dtype=float)
    E = np.array([r["ratio_err"] for r in rows], dtype=float)
    out: dict[str, Any] = {
        "ratio_L": [int(x) for x in L],
        "ratio": [float(x) for x in R],
        "ratio_err": [float(x) for x in E],
    }
    if len(rows) < 2 or not np.all(np.isfinite(E)):
        return out
    pulls = np.abs(R - 1) / np.where(E > 0, E, np.inf)
    pulls[(E <= 0) & (R != 1)] = np.inf
    out["ratio_max_pull"] = float(pulls.max())
    # Weighted least squares R = a + b L (unweighted if an error is zero), slope error from
    # the covariance of the fit.
    w = 1 / E**2 if np.all(E > 0) else np.ones_like(E)
    A = np.vstack([np.ones_like(L), L]).T
    cov = np.linalg.pinv(A.T @ (A * w[:, None]))
    a, b = cov @ (A.T @ (w * R))
    if not np.all(E > 0):  # scale the covariance by the residual variance
        dof = max(1, len(L) - 2)
        cov = cov * float(np.sum((R - a - b * L) ** 2) / dof)
    out["ratio_slope"] = float(b)
    out["ratio_slope_err"] = float(math.sqrt(max(cov[1, 1], 0.0)))
    return out


def evaluate_claims(
    xi_rows: list[dict[str, Any]],
    speed_rows: list[dict[str, Any]],
    width_rows: list[dict[str, Any]],
    *,
    lam: float,
    g_small: float = 1e-3,
    g_large: float = 1.0,
    xi_min_L: int = 4,
    ratio_rows: list[dict[str, Any]] | None = None,
    g_ref: float = REF_G,
) -> dict[str, dict[str, Any]]:
    """Measure claims (a)-(d) from the analysis tables (criteria: module doc).

    Args:
        xi_rows: :func:`flockenv.paper.analysis.xi_table`.
        speed_rows: :func:`flockenv.paper.analysis.speed_table`.
        width_rows: the width rows of :func:`flockenv.paper.analysis.single_speed_table`.
        lam: the marginal amplitude.
        g_small: the small linear g of claims (b) and (d).
        g_large: the large linear g of claim (c).
        xi_min_L: smallest L of the xi statements.
        ratio_rows: :func:`flockenv.paper.analysis.xi_ratio_table` of the marginal law
            against linear ``g_ref`` (matched run by run); ``None`` derives the ratio from
            ``xi_rows`` at the sizes where the two points match
            (:func:`ratio_rows_from_xi_table`).
        g_ref: g of the massless linear reference of claim (a).

    Returns:
        ``{"a": {...}, "b": {...}, "c": {...}, "d": {...}}`` (a claim without any data is
        left out); each has the numbers, ``verdict``, ``enough_data``, ``reproduced`` and a
        ``text`` sentence.
    """
    out: dict[str, dict[str, Any]] = {}
    # (a)
    xa = _xi_summary(_pick(xi_rows, "marginal", "lam", lam), xi_min_L)
    sa = _pick(speed_rows, "marginal", "lam", lam)
    if ratio_rows is None:
        ratio_rows = ratio_rows_from_xi_table(xi_rows, lam, g_ref, xi_min_L)
    ratio_rows = sorted((r for r in ratio_rows if r["L"] >= xi_min_L), key=lambda r: r["L"])
    if xa.get("n_sizes", 0) or sa:
        ra = _ratio_summary(ratio_rows)
        sp = _span(sa) if sa else {}
        reasons = [
            (
                f"no linear g={g_ref:g} reference at the same T, seeds and sizes"
                if not ratio_rows
                else _sizes_reason(len(ratio_rows), "sizes with a matched reference")
            ),
            _seeds_reason(ratio_rows, "L"),
            _sizes_reason(len(sa), "sizes of s(N)"),
        ]
        if ratio_rows and "ratio_max_pull" not in ra and len(ratio_rows) >= MIN_SIZES:
            reasons.append("no error bar on the ratio")
        scale_free = bool(
            ra.get("ratio_max_pull", math.inf) <= RATIO_SIGMAS
            and ra.get("ratio_slope", -math.inf) >= -RATIO_SIGMAS * ra.get("ratio_slope_err", 0)
        )
        flat = bool(sp) and sp["s_span"] <= 0.05
        ratio_text = (
            "; ".join(
                f"{r:.3f} ± {e:.3f} (L={L})"
                for L, r, e in zip(ra["ratio_L"], ra["ratio"], ra["ratio_err"], strict=True)
            )
            if ratio_rows
            else "not measured"
        )
        trend = (
            f"; trend of the ratio {ra['ratio_slope']:+.4f} ± {ra['ratio_slope_err']:.4f} per "
            "unit L"
            if "ratio_slope" in ra
            else ""
        )
        # For information: the same ratio against the lattice theory's massless xi of the
        # box (no reference runs needed; it carries the theory's few-% model error).
        th_rows = sorted(
            (r for r in _pick(xi_rows, "marginal", "lam", lam) if r["L"] >= xi_min_L),
            key=lambda r: r["L"],
        )
        th = [
            (int(r["L"]), float(r["xi_ratio_theory"]))
            for r in th_rows
            if math.isfinite(float(r.get("xi_ratio_theory", math.nan)))
        ]
        theory_text = (
            "; against the lattice theory's massless ξ_ref: "
            + ", ".join(f"{v:.3f} (L={L})" for L, v in th)
            if th
            else ""
        )
        claim = {
            **xa,
            **sp,
            **ra,
            "ratio_theory_L": [L for L, _ in th],
            "ratio_theory": [v for _, v in th],
            "scale_free": scale_free,
            "s_flat": flat,
            "text": (
                f"marginal λ={lam:g}: ξ/ξ_ref against linear g={g_ref:g} (same T, seeds, run "
                f"length) = {ratio_text}{trend}; scale-free means every ratio within "
                f"{RATIO_SIGMAS:g} errors of 1 and no downward trend: "
                f"{'yes' if scale_free else 'no'}. "
                + (_span_text(sp) + ". " if sp else "s(N) not measured. ")
                + f"For information only: {_xi_text(xa)}{theory_text}."
            ),
        }
        out["a"] = _verdict(claim, reasons, scale_free and flat)
    # (b)
    xb = _xi_summary(_pick(xi_rows, "linear", "g", g_small), xi_min_L)
    sb = _pick(speed_rows, "linear", "g", g_small)
    if sb:
        small = sb[0]
        dev6 = small["s_over_v0"] / small["theory_mean"] - 1
        dev7 = small["s_over_v0"] / small["theory_typical"] - 1
        tol = 3 * (small["s_sem"] if np.isfinite(small["s_sem"]) else 0) + 0.03
        per_n = [
            {
                "N": r["N"],
                "s": r["s_over_v0"],
                "s_sem": r["s_sem"],
                "eq6_mean": r["theory_mean"],
                "eq7": r["theory_typical"],
                "relax_times": r["relax_times"],
            }
            for r in sb
        ]
        reasons = [
            _sizes_reason(xb.get("n_sizes", 0), "sizes of ξ"),
            _sizes_reason(len(sb), "sizes of s(N)"),
            _seeds_reason([small]),
        ]
        passed = abs(dev6) <= tol and xb.get("xi_over_L_ratio", 0) >= 0.8
        claim = {
            **xb,
            "per_N": per_n,
            "dev_eq6_smallN": float(dev6),
            "dev_eq7_smallN": float(dev7),
            "text": (
                f"linear g={g_small:g}: at N={small['N']} s/v0 = {small['s_over_v0']:.3f} ± "
                f"{small['s_sem']:.3f} vs eq. (6) mean {small['theory_mean']:.3f} "
                f"({100 * dev6:+.1f} %) and eq. (7) {small['theory_typical']:.3f} "
                f"({100 * dev7:+.1f} %), over {small['relax_times']:.3g} relaxation times 1/(2g)"
                + (f" ({small['n_runs']} run(s))" if "n_runs" in small else "")
                + "; "
                + "; ".join(
                    f"N={r['N']}: {r['s']:.3f} (eq.7 {r['eq7']:.3f}, {r['relax_times']:.3g} relax.)"
                    for r in per_n[1:]
                )
                + (
                    f". ξ/L {xb['xi_over_L_min']:.3f} → {xb['xi_over_L_max']:.3f} (ratio "
                    f"{xb['xi_over_L_ratio']:.2f}, Pearson r {xb['pearson_r']:.3f}, "
                    f"{xb['n_sizes']} sizes)"
                    if "pearson_r" in xb
                    else ""
                )
                + "."
            ),
        }
        out["b"] = _verdict(claim, reasons, passed)
    # (c)
    xc_rows = _pick(xi_rows, "linear", "g", g_large)
    xc = _xi_summary(xc_rows, xi_min_L)
    sc = _pick(speed_rows, "linear", "g", g_large)
    if sc and xc.get("n_sizes", 0) >= 1:
        sp = _span(sc)
        eq5 = xc_rows[-1]["eq5_xi_bulk"]
        reasons = [
            _sizes_reason(len(sc), "sizes of s(N)"),
            _sizes_reason(xc["n_sizes"], "sizes of ξ"),
        ]
        passed = sp["s_span"] <= 0.05 and xc.get("xi_over_L_ratio", math.inf) < 0.8
        xi_part = (
            f"ξ/L falls {xc['xi_over_L_min']:.3f} → {xc['xi_over_L_max']:.3f} (ratio "
            f"{xc['xi_over_L_ratio']:.2f}, {xc['n_sizes']} sizes); ξ(L={xc['L_max']:.0f}) = "
            f"{xc['xi_Lmax']:.3f} ± {xc['xi_Lmax_sem']:.3f} vs eq. (5) r1·sqrt(J n_c/g) = "
            f"{eq5:.2f} (ratio {xc['xi_Lmax'] / eq5:.2f}; eq. 5 is a scaling form without a "
            "fixed prefactor)"
            if "pearson_r" in xc
            else f"ξ at {xc['n_sizes']} size(s); eq. (5) r1·sqrt(J n_c/g) = {eq5:.2f}"
        )
        claim = {
            **xc,
            **sp,
            "eq5_xi_bulk": float(eq5),
            "text": f"linear g={g_large:g}: s/v0 spans {sp['s_min']:.4f}..{sp['s_max']:.4f} "
            f"over {len(sp['N_values'])} sizes; {xi_part}.",
        }
        out["c"] = _verdict(claim, reasons, passed)
    # (d)
    lin = {
        r["N"]: r
        for r in width_rows
        if r["control"] == "linear" and math.isclose(r["param"], g_small)
    }
    mar = {
        r["N"]: r
        for r in width_rows
        if r["control"] == "marginal" and math.isclose(r["param"], lam)
    }
    common = sorted(set(lin) & set(mar))
    if common:
        ratios = [lin[n]["std"] / mar[n]["std"] for n in common]
        claim = {
            "N_values": common,
            "std_linear": [lin[n]["std"] for n in common],
            "std_marginal": [mar[n]["std"] for n in common],
            "ratio": ratios,
            "text": "single-bird std(|v_i|/v0), linear g=1e-3 vs marginal: "
            + "; ".join(
                f"N={n}: {lin[n]['std']:.3f} vs {mar[n]['std']:.3f} (×{r:.2f}; linear mean "
                f"{lin[n]['mean']:.3f}, run {lin[n]['t_run']:.0f} t.u.)"
                for n, r in zip(common, ratios, strict=True)
            )
            + ".",
        }
        reasons = [_sizes_reason(len(common), "sizes with both laws", MIN_SIZES_EACH)]
        out["d"] = _verdict(claim, reasons, all(x > 1 for x in ratios))
    return out


def claims_markdown(claims: dict[str, dict[str, Any]], header: str) -> str:
    """The claims as a Markdown list (written to ``claims.md`` beside the figures)."""
    names = {
        "a": "(a) marginal: ξ ∝ L (scale-free against a massless reference) and s(N) flat",
        "b": "(b) linear g=1e-3: ξ ∝ L but s(N) rises at small N as eq. (7)",
        "c": "(c) linear g=1: s flat but ξ saturates near eq. (5)",
        "d": "(d) single-bird speeds far wider for linear g=1e-3 than marginal",
    }
    lines = [header, ""]
    for k, name in names.items():
        c = claims.get(k)
        if c is None:
            lines.append(f"- **{name}**: not measured (no data in the store).")
            continue
        verdict = c.get("verdict") or (REPRODUCED if c["reproduced"] else NOT_REPRODUCED)
        if c.get("enough_data", True):
            lines.append(
                f"- **{name}** — {verdict} by the test in flockenv/paper/claims.py: {c['text']}"
            )
        else:
            lines.append(
                f"- **{name}** — {verdict}: neither reproduced nor refuted by this data "
                f"(minimum data: flockenv/paper/claims.py). Measured: {c['text']}"
            )
    return "\n".join(lines) + "\n"


def read_csv_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a CSV written by ``flockenv reproduce`` with numbers parsed (int, else float).

    ``seeds`` stays text (``"0 1"``).
    """

    def parse(key: str, v: str) -> Any:
        if key == "seeds":
            return v
        for kind in (int, float):
            try:
                return kind(v)
            except ValueError:
                pass
        return v

    with open(path, newline="") as fh:
        return [{k: parse(k, v) for k, v in r.items()} for r in csv.DictReader(fh)]


def claims_from_csvs(directory: str | Path, analysis: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Judge the claims again from the CSVs of a reproduction (no store, no simulation).

    Args:
        directory: the ``--out`` folder of ``flockenv reproduce`` (``fig3_xi.csv``,
            ``fig3_speed.csv``, ``fig4_widths.csv``; ``fig3_xi_ratio.csv`` if present).
        analysis: the config's ``analysis:`` section (``lam``, ``gs``, ``xi_min_L``).

    Returns:
        :func:`evaluate_claims` of those tables. The CSVs hold 6 significant digits, so a
        number in the text may differ from a run on the store in its last digit.
    """
    d = Path(directory)
    gs = [float(g) for g in analysis.get("gs", [1e-3, 1e-2, 1e-1, 1.0])]
    ratio = d / "fig3_xi_ratio.csv"
    return evaluate_claims(
        read_csv_rows(d / "fig3_xi.csv"),
        read_csv_rows(d / "fig3_speed.csv"),
        read_csv_rows(d / "fig4_widths.csv"),
        lam=float(analysis.get("lam", 0.1)),
        g_small=min(gs),
        g_large=max(gs),
        xi_min_L=int(analysis.get("xi_min_L", 4)),
        ratio_rows=read_csv_rows(ratio) if ratio.exists() else None,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m flockenv.paper.claims DIR --config CONFIG``: claims again from DIR's CSVs."""
    import argparse
    import json

    from flockenv.config import load_yaml_mapping
    from flockenv.io import json_safe, write_atomic

    p = argparse.ArgumentParser(
        prog="python -m flockenv.paper.claims",
        description="Judge claims (a)-(d) again from the CSVs of a reproduction and rewrite "
        "its claims.md / claims.json (nothing is simulated or redrawn).",
    )
    p.add_argument(
        "directory",
        help="the reproduction's output folder (e.g. docs/studies/paper_reproduction/figures)",
    )
    p.add_argument("--config", required=True, help="the sweep YAML it came from (analysis:)")
    p.add_argument("--dry-run", action="store_true", help="print claims.md, write nothing")
    args = p.parse_args(argv)
    d = Path(args.directory)
    claims = claims_from_csvs(d, dict(load_yaml_mapping(args.config).get("analysis") or {}))
    md_path = d / "claims.md"
    header = "Claims measured"
    if md_path.exists():
        header = md_path.read_text().splitlines()[0] if md_path.read_text() else header
    text = claims_markdown(claims, header)
    if not args.dry_run:
        write_atomic(d / "claims.json", json.dumps(json_safe(claims), indent=1))
        write_atomic(md_path, text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
