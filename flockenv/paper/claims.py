"""The paper's claims (a)-(d) of issue 5, each stated with the number this reproduction measured.

The verdicts are mechanical (thresholds below) so that a figure never says more than the
data: a claim is "reproduced" only if the measured number passes the stated test.

* (a) marginal: Pearson r of xi vs L, the ratio (xi/L at L_max) / (xi/L at L_min) (1 for
  exact proportionality; the test is >= 0.8, i.e. no more decay of xi/L than that), and the
  span max - min of s/v0 over N (test: <= 0.05).
* (b) linear g = 1e-3: the same xi/L ratio (test >= 0.8), and at the smallest N the relative
  deviation of the simulated mean s from the mean of eq. (6) and from eq. (7) (test: the
  eq. 6 mean within 3 block standard errors + 3 %), and the number of relaxation times
  ``2 g t_run`` the run covered.
* (c) linear g = 1: span of s/v0 over N (test <= 0.05), the xi/L ratio (test < 0.8: xi
  saturates), and xi at L_max against eq. (5).
* (d) std of |v_i|/v0 for linear g = 1e-3 and marginal at each of the three N (test: linear
  wider at every N).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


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


def _span(rows: list[dict[str, Any]]) -> dict[str, float]:
    s = np.array([r["s_over_v0"] for r in rows])
    return {
        "s_min": float(s.min()),
        "s_max": float(s.max()),
        "s_span": float(s.max() - s.min()),
        "N_values": [r["N"] for r in rows],
        "s_values": [float(x) for x in s],
    }


def evaluate_claims(
    xi_rows: list[dict[str, Any]],
    speed_rows: list[dict[str, Any]],
    width_rows: list[dict[str, Any]],
    *,
    lam: float,
    g_small: float = 1e-3,
    g_large: float = 1.0,
    xi_min_L: int = 4,
) -> dict[str, dict[str, Any]]:
    """Measure claims (a)-(d) from the analysis tables.

    Returns:
        ``{"a": {...}, "b": {...}, "c": {...}, "d": {...}}``; each has the numbers, a
        ``reproduced`` bool (or ``None`` when the data are missing) and a ``text`` sentence.
    """
    out: dict[str, dict[str, Any]] = {}
    # (a)
    xa = _xi_summary(_pick(xi_rows, "marginal", "lam", lam), xi_min_L)
    sa = _pick(speed_rows, "marginal", "lam", lam)
    if xa.get("n_sizes", 0) >= 2 and sa:
        sp = _span(sa)
        ok = xa["xi_over_L_ratio"] >= 0.8 and sp["s_span"] <= 0.05
        out["a"] = {
            **xa,
            **sp,
            "reproduced": bool(ok),
            "text": (
                f"marginal λ={lam:g}: ξ vs L over L={xa['L_min']:.0f}..{xa['L_max']:.0f} has "
                f"Pearson r = {xa['pearson_r']:.3f} (fit ξ = {xa['slope']:.3f} L "
                f"{xa['intercept']:+.2f}); ξ/L goes {xa['xi_over_L_min']:.3f} → "
                f"{xa['xi_over_L_max']:.3f} (ratio {xa['xi_over_L_ratio']:.2f}); "
                f"s/v0 spans {sp['s_min']:.4f}..{sp['s_max']:.4f} (span {sp['s_span']:.4f}) "
                f"over N={sp['N_values'][0]}..{sp['N_values'][-1]}."
            ),
        }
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
        ok = abs(dev6) <= tol and xb.get("xi_over_L_ratio", 0) >= 0.8
        out["b"] = {
            **xb,
            "per_N": per_n,
            "dev_eq6_smallN": float(dev6),
            "dev_eq7_smallN": float(dev7),
            "reproduced": bool(ok),
            "text": (
                f"linear g={g_small:g}: at N={small['N']} s/v0 = {small['s_over_v0']:.3f} ± "
                f"{small['s_sem']:.3f} vs eq. (6) mean {small['theory_mean']:.3f} "
                f"({100 * dev6:+.1f} %) and eq. (7) {small['theory_typical']:.3f} "
                f"({100 * dev7:+.1f} %), over {small['relax_times']:.3g} relaxation times 1/(2g); "
                + "; ".join(
                    f"N={r['N']}: {r['s']:.3f} (eq.7 {r['eq7']:.3f}, {r['relax_times']:.3g} relax.)"
                    for r in per_n[1:]
                )
                + (
                    f". ξ/L {xb['xi_over_L_min']:.3f} → {xb['xi_over_L_max']:.3f} (ratio "
                    f"{xb['xi_over_L_ratio']:.2f}, Pearson r {xb['pearson_r']:.3f})"
                    if "pearson_r" in xb
                    else ""
                )
                + "."
            ),
        }
    # (c)
    xc_rows = _pick(xi_rows, "linear", "g", g_large)
    xc = _xi_summary(xc_rows, xi_min_L)
    sc = _pick(speed_rows, "linear", "g", g_large)
    if sc and xc.get("n_sizes", 0) >= 2:
        sp = _span(sc)
        eq5 = xc_rows[-1]["eq5_xi_bulk"]
        ok = sp["s_span"] <= 0.05 and xc["xi_over_L_ratio"] < 0.8
        out["c"] = {
            **xc,
            **sp,
            "eq5_xi_bulk": float(eq5),
            "reproduced": bool(ok),
            "text": (
                f"linear g={g_large:g}: s/v0 spans {sp['s_min']:.4f}..{sp['s_max']:.4f}; "
                f"ξ/L falls {xc['xi_over_L_min']:.3f} → {xc['xi_over_L_max']:.3f} (ratio "
                f"{xc['xi_over_L_ratio']:.2f}); ξ(L={xc['L_max']:.0f}) = {xc['xi_Lmax']:.3f} ± "
                f"{xc['xi_Lmax_sem']:.3f} vs eq. (5) r1·sqrt(J n_c/g) = {eq5:.2f} "
                f"(ratio {xc['xi_Lmax'] / eq5:.2f}; eq. 5 is a scaling form without a fixed "
                "prefactor)."
            ),
        }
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
        out["d"] = {
            "N_values": common,
            "std_linear": [lin[n]["std"] for n in common],
            "std_marginal": [mar[n]["std"] for n in common],
            "ratio": ratios,
            "reproduced": bool(all(x > 1 for x in ratios)),
            "text": "single-bird std(|v_i|/v0), linear g=1e-3 vs marginal: "
            + "; ".join(
                f"N={n}: {lin[n]['std']:.3f} vs {mar[n]['std']:.3f} (×{r:.2f}; linear mean "
                f"{lin[n]['mean']:.3f}, run {lin[n]['t_run']:.0f} t.u.)"
                for n, r in zip(common, ratios, strict=True)
            )
            + ".",
        }
    return out


def claims_markdown(claims: dict[str, dict[str, Any]], header: str) -> str:
    """The claims as a Markdown list (written to ``claims.md`` beside the figures)."""
    names = {
        "a": "(a) marginal: ξ ∝ L and s(N) flat",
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
        verdict = "reproduced" if c["reproduced"] else "NOT reproduced"
        lines.append(
            f"- **{name}** — {verdict} by the test in flockenv/paper/claims.py: {c['text']}"
        )
    return "\n".join(lines) + "\n"
