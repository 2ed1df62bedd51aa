r"""The frontier's numbers, verdict and files: ``frontier.csv``, ``.png``, ``.json``, ``.md``.

Rows (:func:`frontier_rows`)
----------------------------
One row per controller and parameter (:data:`CSV_COLUMNS`), from the run records of
:mod:`agents.frontier.runs` (``s`` in units of ``v0``, ``xi`` in lattice spacings,
sampled every ``sample_every`` steps of the production part):

============================  ===============================================================
``xi_ratio``                  ``<xi> / xi_ref`` at ``L_max`` (``xi_ref``: the massless
                              reference of that box, column ``xi_ref``)
``xi_over_L``                 ``<xi> / L_max``
``drift``                     ``<s>/v0 - 1`` at ``N_min``
``speed_var``                 ``Var(s) / v0^2`` at ``N_min`` (the time variance of the group
                              mean speed about its run mean, averaged over seeds)
``*_se``                      standard errors (below)
``s_first_half``, ...         first/second-half means of ``s / v0`` at ``N_min`` and of
                              ``xi`` at ``L_max``; ``s_half_se`` / ``xi_half_se``: the SE of
                              the difference
``stationary``                both half differences within ``stats.stationarity_sigmas``
                              combined SEs
``n_seeds``                   seeds averaged
============================  ===============================================================

Error bars: a run's time mean has the batch-means SE (``stats.batches`` equal batches;
the spread of the batch means over ``sqrt(batches)``). Over seeds the value is the mean
of the runs' values and its SE the larger of the propagated within-run SE
(``sqrt(sum se_k^2) / n``) and the seed-to-seed SE (``sd / sqrt(n)``, ``n >= 2``): the
first misses slow drifts longer than a batch, the second is itself noisy for 2-3
seeds. ``xi_ratio_se`` adds the reference's relative SE in quadrature (simulated
reference only).

Dominance (:func:`dominance`)
-----------------------------
Family A *dominates* B where, at equal correlation, A drifts less: each family's
``|drift|`` is a piecewise-linear function of ``xi_ratio`` through its points (sorted by
``xi_ratio``), compared on ``dominance.grid`` points of the range the two families
share. Each curve's SE is interpolated the same way and widened by the ``xi_ratio``
error (``|slope| * xi_ratio_se``, without the reference's share, which rescales every
family alike: ``xi_ratio_se_own`` in the JSON rows); A is better at ``x`` where
``|drift_B| - |drift_A| > sigmas * sqrt(se_A^2 + se_B^2)``. The verdict names the
ranges where A is better, where B is better, and says ``"A dominates B"`` when only A is ever better
(``everywhere``: at every grid point), ``"mixed"`` when both are somewhere,
``"indistinguishable"`` when neither is, ``"no overlap"`` when the ranges do not meet.
A learned controller is compared with each family at its own ``xi_ratio`` the same way.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.frontier.config import FAMILIES, FrontierConfig
from agents.frontier.runs import REFERENCE
from flockenv.config import ConfigError
from flockenv.io import json_safe, write_atomic

FORMAT = "flockenv-frontier/1"

#: Columns of ``frontier.csv``, in order.
CSV_COLUMNS = (
    "controller",
    "param",
    "label",
    "kind",
    "xi_ratio",
    "xi_ratio_se",
    "xi_over_L",
    "xi_over_L_se",
    "xi_ref",
    "drift",
    "drift_se",
    "speed_var",
    "speed_var_se",
    "s_first_half",
    "s_second_half",
    "s_half_se",
    "xi_first_half",
    "xi_second_half",
    "xi_half_se",
    "stationary",
    "n_seeds",
)

#: Line colours of the families in the figure.
COLOURS = {"linear": "#d7301f", "quartic": "#e6a019", "marginal": "#3690c0"}


# ----------------------------------------------------------------------------- stats
def batch_mean_se(x: Sequence[float], batches: int) -> tuple[float, float]:
    """Mean of the finite values of ``x`` and its batch-means standard error.

    Args:
        x: a time series (NaN entries are dropped).
        batches: number of equal consecutive batches (fewer when ``x`` is short: at
            least 2 values per batch).

    Returns:
        ``(mean, se)``; ``se`` is NaN with fewer than 4 values, the mean NaN with none.
    """
    v = np.asarray(x, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    mean = float(v.mean())
    b = min(int(batches), v.size // 2)
    if b < 2:
        return mean, math.nan
    m = v.size // b
    means = v[: m * b].reshape(b, m).mean(axis=1)
    return mean, float(means.std(ddof=1) / math.sqrt(b))


def combine_seeds(values: Sequence[float], ses: Sequence[float]) -> tuple[float, float]:
    """Seed mean of per-run values and its SE (module docstring: the larger of two).

    Returns:
        ``(mean, se)``; NaN values are left out; ``se`` NaN when no estimate exists.
    """
    v = np.asarray(values, dtype=np.float64)
    s = np.asarray(ses, dtype=np.float64)
    ok = np.isfinite(v)
    v, s = v[ok], s[ok]
    if v.size == 0:
        return math.nan, math.nan
    mean = float(v.mean())
    cands = []
    if np.all(np.isfinite(s)):
        cands.append(float(math.sqrt(float(np.sum(s**2))) / v.size))
    if v.size >= 2:
        cands.append(float(v.std(ddof=1) / math.sqrt(v.size)))
    return mean, (max(cands) if cands else math.nan)


def run_stats(s: Sequence[float], xi: Sequence[float], batches: int) -> dict[str, float]:
    """Per-run means, halves and SEs of ``s / v0`` and ``xi`` (one seed, one box)."""
    s = np.asarray(s, dtype=np.float64)
    xi = np.asarray(xi, dtype=np.float64)
    out: dict[str, float] = {}
    out["s"], out["s_se"] = batch_mean_se(s, batches)
    fin = s[np.isfinite(s)]
    dev2 = (fin - fin.mean()) ** 2 if fin.size else fin
    out["var"], out["var_se"] = batch_mean_se(dev2, batches)
    out["xi"], out["xi_se"] = batch_mean_se(xi, batches)
    for name, series in (("s", s), ("xi", xi)):
        h = len(series) // 2
        out[f"{name}_h1"], out[f"{name}_h1_se"] = batch_mean_se(series[:h], batches)
        out[f"{name}_h2"], out[f"{name}_h2_se"] = batch_mean_se(series[h:], batches)
    return out


def _combine(stats: Sequence[Mapping[str, float]], key: str) -> tuple[float, float]:
    return combine_seeds([r[key] for r in stats], [r[key + "_se"] for r in stats])


def _half_test(
    stats: Sequence[Mapping[str, float]], name: str, sigmas: float
) -> tuple[float, float, float, bool]:
    h1, se1 = _combine(stats, f"{name}_h1")
    h2, se2 = _combine(stats, f"{name}_h2")
    se = math.hypot(se1, se2)
    ok = bool(np.isfinite(se) and abs(h2 - h1) <= sigmas * se)
    return h1, h2, se, ok


def reference_xi(cfg: FrontierConfig, records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """``xi_ref`` at ``L_max``: theory (massless field of the box) or the simulated reference.

    Returns:
        ``{"kind", "box", "xi_ref", "xi_ref_se", "n_seeds"}`` (``g`` for ``simulated``).

    Raises:
        ConfigError: ``kind: theory`` and this flockenv has no
            ``flockenv.theory.massless_correlation_length``.
    """
    size = cfg.l_max_size
    dr = float(cfg.run_config(size).dr)
    if cfg.reference.kind == "theory":
        fn = theory_function("massless_correlation_length", "reference.kind=theory")
        mp = float(cfg.run_config(size).min_pairs_per_bird)
        return {
            "kind": "theory",
            "box": list(size.box),
            "dr": dr,
            "xi_ref": float(_call(fn, size.box, dr=dr, min_pairs_per_bird=mp)),
            "xi_ref_se": 0.0,
            "n_seeds": 0,
        }
    rs = [r for r in records if r["controller"] == REFERENCE and r["box"] == size.box]
    stats = [run_stats(r["s"], r["xi"], cfg.stats.batches) for r in rs]
    xi, se = _combine(stats, "xi") if stats else (math.nan, math.nan)
    return {
        "kind": "simulated",
        "g": cfg.reference.g,
        "box": list(size.box),
        "dr": dr,
        "xi_ref": xi,
        "xi_ref_se": se,
        "n_seeds": len(stats),
    }


def theory_function(name: str, needed_by: str) -> Any:
    """``flockenv.theory.<name>``, imported when needed.

    Raises:
        ConfigError: this flockenv lacks it (the message says what needs it and the fix).
    """
    import flockenv.theory as theory

    fn = getattr(theory, name, None)
    if fn is None:
        raise ConfigError(
            f"{needed_by} needs flockenv.theory.{name}, which this flockenv does not have; "
            "set reference: {kind: simulated} (a linear run at reference.g as xi_ref)"
        )
    return fn


def frontier_rows(
    cfg: FrontierConfig, records: Sequence[Mapping[str, Any]], ref: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """One row per controller and parameter (families in config order, then learned)."""
    nmin, lmax = cfg.n_min_size, cfg.l_max_size
    keys: list[tuple[str, float]] = []
    meta: dict[tuple[str, float], Mapping[str, Any]] = {}
    for r in records:
        if r["controller"] == REFERENCE:
            continue
        k = _key(r)
        if k not in meta:
            keys.append(k)
            meta[k] = r
    order = {f: i for i, f in enumerate(cfg.families)}
    keys.sort(key=lambda k: (order.get(k[0], len(order)), k[0], k[1] or 0.0))
    xi_ref, xi_ref_se = float(ref["xi_ref"]), float(ref["xi_ref_se"] or 0.0)
    rows = []
    sig = cfg.stats.stationarity_sigmas
    for k in keys:
        mine = [r for r in records if _key(r) == k]
        at_n = [run_stats(r["s"], r["xi"], cfg.stats.batches) for r in mine if r["box"] == nmin.box]
        at_l = [run_stats(r["s"], r["xi"], cfg.stats.batches) for r in mine if r["box"] == lmax.box]
        s, s_se = _combine(at_n, "s") if at_n else (math.nan, math.nan)
        var, var_se = _combine(at_n, "var") if at_n else (math.nan, math.nan)
        xi, xi_se = _combine(at_l, "xi") if at_l else (math.nan, math.nan)
        ratio = xi / xi_ref if xi_ref > 0 else math.nan
        rel = math.hypot(xi_se / xi, xi_ref_se / xi_ref) if xi > 0 and xi_ref > 0 else math.nan
        s1, s2, s_half_se, s_ok = _half_test(at_n, "s", sig) if at_n else (math.nan,) * 3 + (False,)
        x1, x2, x_half_se, x_ok = (
            _half_test(at_l, "xi", sig) if at_l else (math.nan,) * 3 + (False,)
        )
        r0 = meta[k]
        rows.append(
            {
                "controller": "learned" if r0["kind"] == "learned" else k[0],
                "param": math.nan if k[1] is None else k[1],
                "label": r0["label"],
                "kind": r0["kind"],
                "xi_ratio": ratio,
                "xi_ratio_se": abs(ratio) * rel,
                # Without the reference's error: it rescales every family alike, so the
                # dominance comparison at equal xi_ratio leaves it out (JSON only).
                "xi_ratio_se_own": abs(ratio) * xi_se / xi if xi > 0 else math.nan,
                "xi_over_L": xi / lmax.L,
                "xi_over_L_se": xi_se / lmax.L,
                "xi_ref": xi_ref,
                "drift": s - 1.0,
                "drift_se": s_se,
                "speed_var": var,
                "speed_var_se": var_se,
                "s_first_half": s1,
                "s_second_half": s2,
                "s_half_se": s_half_se,
                "xi_first_half": x1,
                "xi_second_half": x2,
                "xi_half_se": x_half_se,
                "stationary": bool(s_ok and x_ok),
                "n_seeds": min(len(at_n), len(at_l)),
                # An env episode ended by a numerical instability (JSON only).
                "terminated": any(bool(r.get("terminated", False)) for r in mine),
            }
        )
    return rows


def _key(record: Mapping[str, Any]) -> tuple[str, float | None]:
    """(controller, param) of a record; ``None`` for a learned one (its param is NaN)."""
    p = float(record["param"])
    return str(record["controller"]), (p if math.isfinite(p) else None)


# ------------------------------------------------------------------------- dominance
def _curve(rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """A family's points sorted by ``xi_ratio`` (repeated ``xi_ratio`` averaged)."""
    pts = [
        (
            r["xi_ratio"],
            r.get("xi_ratio_se_own", r.get("xi_ratio_se", 0.0)),
            abs(r["drift"]),
            r.get("drift_se", 0.0),
        )
        for r in rows
        if np.isfinite(r["xi_ratio"]) and np.isfinite(r["drift"])
    ]
    pts.sort(key=lambda p: p[0])
    arr = np.array(pts, dtype=np.float64).reshape(-1, 4)
    arr[:, [1, 3]] = np.nan_to_num(arr[:, [1, 3]], nan=0.0)
    x, inv = np.unique(arr[:, 0], return_inverse=True)
    cols = [np.bincount(inv, weights=arr[:, j]) / np.bincount(inv) for j in range(4)]
    return {"x": x, "x_se": cols[1], "y": cols[2], "y_se": cols[3]}


def _interp(c: Mapping[str, np.ndarray], xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|drift| and its SE (widened by the ``xi_ratio`` error) at ``xs`` inside the curve."""
    x, y = c["x"], c["y"]
    yi = np.interp(xs, x, y)
    se = np.interp(xs, x, c["y_se"])
    xse = np.interp(xs, x, c["x_se"])
    seg = np.clip(np.searchsorted(x, xs, side="right") - 1, 0, len(x) - 2)
    slope = (y[seg + 1] - y[seg]) / (x[seg + 1] - x[seg])
    return yi, np.sqrt(se**2 + (slope * xse) ** 2)


def _ranges(xs: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """Contiguous ``[x_start, x_end]`` stretches where ``mask`` holds."""
    out = []
    i = 0
    while i < len(mask):
        if mask[i]:
            j = i
            while j + 1 < len(mask) and mask[j + 1]:
                j += 1
            out.append([float(xs[i]), float(xs[j])])
            i = j + 1
        else:
            i += 1
    return out


def dominance(
    a: Sequence[Mapping[str, Any]],
    b: Sequence[Mapping[str, Any]],
    *,
    sigmas: float = 2.0,
    grid: int = 201,
    names: tuple[str, str] = ("A", "B"),
) -> dict[str, Any]:
    """Whether family A drifts less than family B at equal correlation (module docstring).

    Args:
        a, b: rows with ``xi_ratio``, ``drift`` and optionally ``xi_ratio_se``,
            ``drift_se``.
        sigmas: error-bar multiple of a significant difference.
        grid: comparison points on the shared ``xi_ratio`` range.
        names: the families' names in the verdict.

    Returns:
        ``{"a", "b", "overlap": [lo, hi] or None, "a_better": [[x0, x1], ..],
        "b_better": [..], "a_better_fraction", "b_better_fraction", "verdict",
        "everywhere", "sigmas"}`` (fractions of the grid points).
    """
    na, nb = names
    out: dict[str, Any] = {
        "a": na,
        "b": nb,
        "sigmas": float(sigmas),
        "overlap": None,
        "a_better": [],
        "b_better": [],
        "a_better_fraction": 0.0,
        "b_better_fraction": 0.0,
        "everywhere": False,
    }
    ca, cb = _curve(a), _curve(b)
    if len(ca["x"]) < 2 or len(cb["x"]) < 2:
        out["verdict"] = "too few points"
        return out
    lo = max(ca["x"][0], cb["x"][0])
    hi = min(ca["x"][-1], cb["x"][-1])
    if not hi > lo:
        out["verdict"] = "no overlap"
        return out
    xs = np.linspace(lo, hi, int(grid))
    ya, sa = _interp(ca, xs)
    yb, sb = _interp(cb, xs)
    diff = yb - ya
    se = np.sqrt(sa**2 + sb**2)
    a_better = diff > sigmas * se
    b_better = diff < -sigmas * se
    out["overlap"] = [float(lo), float(hi)]
    out["a_better"] = _ranges(xs, a_better)
    out["b_better"] = _ranges(xs, b_better)
    out["a_better_fraction"] = float(a_better.mean())
    out["b_better_fraction"] = float(b_better.mean())
    if a_better.any() and not b_better.any():
        out["verdict"] = f"{na} dominates {nb}"
        out["everywhere"] = bool(a_better.all())
    elif b_better.any() and not a_better.any():
        out["verdict"] = f"{nb} dominates {na}"
        out["everywhere"] = bool(b_better.all())
    elif a_better.any():
        out["verdict"] = "mixed"
    else:
        out["verdict"] = "indistinguishable"
    return out


def marker_vs_family(
    marker: Mapping[str, Any], family: Sequence[Mapping[str, Any]], sigmas: float
) -> dict[str, Any]:
    """A single controller against a family's curve at the controller's ``xi_ratio``."""
    c = _curve(family)
    x = float(marker["xi_ratio"])
    if len(c["x"]) < 2 or not np.isfinite(x) or not c["x"][0] <= x <= c["x"][-1]:
        return {"inside": False, "verdict": "outside the family's xi_ratio range"}
    y, se = _interp(c, np.array([x]))
    my = abs(float(marker["drift"]))
    mse = math.hypot(float(marker.get("drift_se") or 0.0), float(se[0]))
    d = float(y[0]) - my
    verdict = (
        "drifts less"
        if d > sigmas * mse
        else "drifts more"
        if d < -sigmas * mse
        else "indistinguishable"
    )
    return {
        "inside": True,
        "family_abs_drift": float(y[0]),
        "abs_drift": my,
        "difference_se": mse,
        "verdict": verdict,
    }


def verdicts(cfg: FrontierConfig, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Pairwise family dominance and each learned controller against each family."""
    fams = {f: [r for r in rows if r["controller"] == f] for f in cfg.families}
    fams = {f: rs for f, rs in fams.items() if rs}
    names = list(fams)
    pairs = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pairs.append(
                dominance(
                    fams[a],
                    fams[b],
                    sigmas=cfg.dominance.sigmas,
                    grid=cfg.dominance.grid,
                    names=(a, b),
                )
            )
    learned = []
    for r in rows:
        if r["kind"] != "learned":
            continue
        learned.append(
            {
                "label": r["label"],
                "against": {
                    f: marker_vs_family(r, rs, cfg.dominance.sigmas) for f, rs in fams.items()
                },
            }
        )
    return {"pairs": pairs, "learned": learned, "headline": headline(pairs)}


def headline(pairs: Sequence[Mapping[str, Any]]) -> list[str]:
    """One sentence per family pair: who drifts less at equal correlation, and where."""
    out = []
    for p in pairs:
        if p["overlap"] is None:
            out.append(f"{p['a']} vs {p['b']}: {p['verdict']}")
            continue
        lo, hi = p["overlap"]
        winner = p["a"] if p["a_better"] else p["b"] if p["b_better"] else None
        where = p["a_better"] if winner == p["a"] else p["b_better"]
        if p["verdict"] in ("mixed", "indistinguishable") or winner is None:
            out.append(f"{p['a']} vs {p['b']}: {p['verdict']} on xi/xi_ref in [{lo:.3f}, {hi:.3f}]")
        else:
            scope = "everywhere on" if p["everywhere"] else "on " + _fmt_ranges(where) + " of"
            out.append(
                f"{p['verdict']}: at equal xi/xi_ref it drifts less beyond "
                f"{p['sigmas']:g} SE {scope} the shared range [{lo:.3f}, {hi:.3f}]"
            )
    return out


# ---------------------------------------------------------------------------- theory
def theory_curves(cfg: FrontierConfig, points: int = 60) -> dict[str, Any]:
    """Linear and marginal theory curves ``(drift, xi_ratio)`` over each family's range.

    Drift: the mean of eq. (6) (:func:`flockenv.theory.linear_mean_speed_moments`) at
    ``N_min``. Correlation: the lattice theory's ``xi`` of the ``L_max`` box
    (``linear_lattice_correlation_length``; marginal: ``marginal_correlation_length``,
    the same at the Hartree stiffness ``g_eff``) over the massless ``xi`` of that box;
    marginal drift: ``marginal_drift`` (the paper's marginal ``P(s)`` at ``N_min`` plus the
    local shift of the asymmetric force). The
    theory's ratio does not depend on which ``reference`` the points use. A curve whose
    functions this flockenv lacks is reported as unavailable.
    """
    import flockenv.theory as th

    sim = cfg.sim_config(cfg.n_min_size)
    nmin, lmax = cfg.n_min_size, cfg.l_max_size
    dr = float(cfg.run_config(lmax).dr)
    J, T, v0, dt = float(sim.J), float(sim.T), float(sim.v0), float(sim.dt)
    # The observable's sparse-bin rule, so theory and simulation bin C(r) alike.
    opt = {"min_pairs_per_bird": float(cfg.run_config(lmax).min_pairs_per_bird)}
    out: dict[str, Any] = {}
    for fam in ("linear", "marginal"):
        vals = cfg.families.get(fam)
        if not vals:
            continue
        grid = np.geomspace(min(vals) / 2, max(vals) * 2, points)
        try:
            xi0 = float(_call(th.massless_correlation_length, lmax.box, dr=dr, **opt))
            if fam == "linear":
                drift = [linear_mean(nmin.N, p, T, v0) - 1.0 for p in grid]
                xi = [
                    _call(th.linear_lattice_correlation_length, p, lmax.box, J=J, dr=dr, **opt)
                    for p in grid
                ]
            else:
                # The paper's marginal P(s) of the uniform mode plus the local shift of the
                # asymmetric force (the group speed sags below v0 at every N).
                drift = [th.marginal_drift(p, T, nmin.box, J=J, v0=v0) for p in grid]
                xi = [
                    _call(
                        th.marginal_correlation_length,
                        p,
                        T,
                        lmax.box,
                        J=J,
                        v0=v0,
                        dr=dr,
                        dt=dt,
                        **opt,
                    )
                    for p in grid
                ]
        except (AttributeError, TypeError, ValueError) as exc:
            out[fam] = {"available": False, "reason": f"{type(exc).__name__}: {exc}"}
            continue
        out[fam] = {
            "available": True,
            "xi_ref_theory": xi0,
            "param": grid.tolist(),
            "drift": [float(d) for d in drift],
            "xi_ratio": [float(x) / xi0 for x in xi],
        }
    return out


def _call(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` minus the keywords that ``fn`` does not take.

    The optional refinements (``dt``, ``min_pairs_per_bird``) are dropped for a theory
    function without them.
    """
    import inspect

    params = inspect.signature(fn).parameters
    if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        kwargs = {k: v for k, v in kwargs.items() if k in params}
    return fn(*args, **kwargs)


def linear_mean(N: int, g: float, T: float, v0: float) -> float:
    """Eq. (6) mean of ``s / v0``."""
    from flockenv.theory import linear_mean_speed_moments

    return float(linear_mean_speed_moments(N, g, T, v0)[0]) / v0


# ----------------------------------------------------------------------------- files
def csv_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """``frontier.csv``: :data:`CSV_COLUMNS`, floats with 8 significant digits, NaN empty."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        cells = {}
        for k in CSV_COLUMNS:
            v = r[k]
            if isinstance(v, bool):
                cells[k] = str(v).lower()
            elif isinstance(v, float):
                cells[k] = "" if not math.isfinite(v) else f"{v:.8g}"
            else:
                cells[k] = v
        w.writerow(cells)
    return buf.getvalue()


def plot_frontier(
    cfg: FrontierConfig,
    rows: Sequence[Mapping[str, Any]],
    theory: Mapping[str, Any],
    path: str | Path,
) -> Path:
    """``frontier.png``: ``xi_ratio`` vs drift, a curve per family, theory, learned markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flockenv.io import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for fam in cfg.families:
        rs = sorted((r for r in rows if r["controller"] == fam), key=lambda r: r["param"])
        if not rs:
            continue
        pname = FAMILIES[fam][1]
        ax.errorbar(
            [r["drift"] for r in rs],
            [r["xi_ratio"] for r in rs],
            xerr=[r["drift_se"] for r in rs],
            yerr=[r["xi_ratio_se"] for r in rs],
            fmt="o-",
            ms=4,
            lw=1,
            capsize=2,
            color=COLOURS.get(fam),
            label=f"{fam} ({pname})",
        )
        for r in rs:
            ax.annotate(
                f"{r['param']:g}",
                (r["drift"], r["xi_ratio"]),
                fontsize=6,
                xytext=(3, 3),
                textcoords="offset points",
                color=COLOURS.get(fam),
            )
        th = theory.get(fam)
        if th and th.get("available"):
            ax.plot(
                th["drift"],
                th["xi_ratio"],
                "--",
                lw=1,
                color=COLOURS.get(fam),
                label=f"{fam} theory",
            )
    markers = "s^vD*pPX"
    for i, r in enumerate(r for r in rows if r["kind"] == "learned"):
        ax.errorbar(
            [r["drift"]],
            [r["xi_ratio"]],
            xerr=[r["drift_se"]],
            yerr=[r["xi_ratio_se"]],
            fmt=markers[i % len(markers)],
            ms=8,
            color="k",
            mfc="none",
            label=r["label"],
        )
    ax.axvline(0.0, color="grey", lw=0.5)
    ax.axhline(1.0, color="grey", lw=0.5, ls=":")
    n, lm = cfg.n_min_size, cfg.l_max_size
    ax.set_xlabel(f"drift  <s>/v0 - 1  at N = {n.N} ({n.label})")
    ax.set_ylabel(f"xi / xi_ref  at {lm.label}")
    ax.set_title(f"{cfg.name}: correlation vs control", fontsize=10)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def report_json(
    cfg: FrontierConfig,
    rows: Sequence[Mapping[str, Any]],
    ref: Mapping[str, Any],
    verdict: Mapping[str, Any],
    theory: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``frontier.json`` object (JSON-ready: NaN as ``null``)."""
    n, lm = cfg.n_min_size, cfg.l_max_size
    return json_safe(
        {
            "format": FORMAT,
            "name": cfg.name,
            "drift_box": {"box": list(n.box), "N": n.N},
            "xi_box": {"box": list(lm.box), "L": lm.L, "N": lm.N},
            "reference": dict(ref),
            "rows": list(rows),
            "dominance": dict(verdict),
            "theory": dict(theory),
            "config": cfg.to_dict(),
            **(extra or {}),
        }
    )


def _fmt_ranges(ranges: Sequence[Sequence[float]]) -> str:
    return ", ".join(f"[{a:.3f}, {b:.3f}]" for a, b in ranges) or "none"


def markdown(
    cfg: FrontierConfig,
    rows: Sequence[Mapping[str, Any]],
    ref: Mapping[str, Any],
    verdict: Mapping[str, Any],
) -> str:
    """``frontier.md``: the table and the verdicts in words."""
    n, lm = cfg.n_min_size, cfg.l_max_size
    ref_txt = (
        f"massless theory, xi_ref = {ref['xi_ref']:.4g}"
        if ref["kind"] == "theory"
        else f"simulated linear g = {ref['g']:g}, xi_ref = {ref['xi_ref']:.4g} "
        f"± {ref['xi_ref_se']:.2g}"
    )
    lines = [
        f"# Correlation-control frontier: {cfg.name}",
        "",
        f"Drift at N = {n.N} ({n.label}); xi at {lm.label} (L = {lm.L}); reference: {ref_txt}.",
        f"Seeds {list(cfg.seeds)}; a difference counts beyond {cfg.dominance.sigmas:g} SE.",
        "",
        "| controller | param | xi/xi_ref | xi/L | drift | Var(s)/v0^2 | stationary |",
        "|---|---|---|---|---|---|---|",
    ]

    def pm(v: float, se: float, f: str = ".4f") -> str:
        if not np.isfinite(v):
            return "-"
        return f"{v:{f}} ± {se:.2g}" if np.isfinite(se) else f"{v:{f}}"

    for r in rows:
        param = "" if not np.isfinite(r["param"]) else f"{r['param']:g}"
        name = r["label"] if r["kind"] == "learned" else r["controller"]
        lines.append(
            f"| {name} | {param} | {pm(r['xi_ratio'], r['xi_ratio_se'], '.3f')} | "
            f"{pm(r['xi_over_L'], r['xi_over_L_se'])} | {pm(r['drift'], r['drift_se'])} | "
            f"{pm(r['speed_var'], r['speed_var_se'], '.3g')} | "
            f"{'yes' if r['stationary'] else 'NO'} |"
        )
    lines += ["", "## Dominance (at equal xi/xi_ref, less |drift| wins)", ""]
    for p in verdict["pairs"]:
        if p["overlap"] is None:
            lines.append(f"- {p['a']} vs {p['b']}: {p['verdict']}")
            continue
        lo, hi = p["overlap"]
        strength = " everywhere on the shared range" if p["everywhere"] else ""
        lines.append(
            f"- {p['a']} vs {p['b']} (shared xi/xi_ref range [{lo:.3f}, {hi:.3f}]): "
            f"**{p['verdict']}**{strength}; {p['a']} better on {_fmt_ranges(p['a_better'])}, "
            f"{p['b']} better on {_fmt_ranges(p['b_better'])}"
        )
    for m in verdict["learned"]:
        parts = [f"{f}: {v['verdict']}" for f, v in m["against"].items()]
        lines.append(f"- {m['label']}: " + "; ".join(parts))
    if verdict.get("headline"):
        lines += ["", "In short: " + "; ".join(verdict["headline"]) + "."]
    crashed = [r["label"] for r in rows if r.get("terminated")]
    if crashed:
        lines += [
            "",
            "Ended by a numerical instability (averaged over the steps run): "
            + ", ".join(crashed)
            + ".",
        ]
    bad = [r for r in rows if not r["stationary"]]
    if bad:
        lines += [
            "",
            "Not stationary (first vs second half beyond "
            f"{cfg.stats.stationarity_sigmas:g} SE): "
            + ", ".join(
                r["label"] if r["kind"] == "learned" else f"{r['controller']} {r['param']:g}"
                for r in bad
            )
            + ".",
        ]
    return "\n".join(lines) + "\n"


def write_outputs(
    cfg: FrontierConfig,
    out: str | Path,
    rows: Sequence[Mapping[str, Any]],
    ref: Mapping[str, Any],
    verdict: Mapping[str, Any],
    theory: Mapping[str, Any],
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Path]:
    """Write ``frontier.csv``, ``.json``, ``.md`` and ``.png`` (atomically) into ``out``."""
    import json

    out = Path(out)
    paths = {
        "csv": out / "frontier.csv",
        "json": out / "frontier.json",
        "report": out / "frontier.md",
        "plot": out / "frontier.png",
    }
    write_atomic(paths["csv"], csv_text(rows))
    doc = report_json(cfg, rows, ref, verdict, theory, extra)
    write_atomic(paths["json"], json.dumps(doc, indent=1, allow_nan=False) + "\n")
    write_atomic(paths["report"], markdown(cfg, rows, ref, verdict))
    plot_frontier(cfg, rows, theory, paths["plot"])
    return paths


__all__ = [
    "CSV_COLUMNS",
    "FORMAT",
    "batch_mean_se",
    "combine_seeds",
    "csv_text",
    "dominance",
    "frontier_rows",
    "marker_vs_family",
    "markdown",
    "plot_frontier",
    "reference_xi",
    "report_json",
    "run_stats",
    "theory_curves",
    "theory_function",
    "verdicts",
    "write_outputs",
]
