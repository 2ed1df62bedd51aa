"""PNG figures mirroring the paper's Fig. 3 (a-d, plus P(s) and an equilibration panel) and Fig. 4.

Plots only what :mod:`flockenv.paper.analysis` tabulates (the CSVs beside the PNGs hold
every plotted point with its error bar). Matplotlib's ``Agg`` backend: no display needed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.io import save_figure
from flockenv.theory import linear_mean_speed_moments, linear_typical_speed, marginal_typical_speed

#: Colours in the paper's spirit: dark red (g = 1e-3) ... light yellow (g = 1), blue (marginal).
LINEAR_COLOURS = {1e-3: "#7f0000", 1e-2: "#d7301f", 1e-1: "#fc8d59", 1.0: "#e6c619"}
MARGINAL_COLOUR = "#3690c0"


def _colour(control: str, value: float) -> str:
    if control == "marginal":
        return MARGINAL_COLOUR
    for g, c in LINEAR_COLOURS.items():
        if math.isclose(g, value, rel_tol=1e-9):
            return c
    return "grey"


def _log_x(ax: Any) -> None:
    """Log x axis without the crowded minor-tick labels (2x10^1, 3x10^1, ...)."""
    from matplotlib.ticker import NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_minor_formatter(NullFormatter())


def _rows(rows: list[dict[str, Any]], control: str, key: str, value: float) -> list[dict]:
    return [r for r in rows if r["control"] == control and math.isclose(r[key], value)]


def eq5_lines(
    xi_rows: list[dict[str, Any]], gs: list[float], ylim: tuple[float, float]
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """Eq. (5) bulk ξ per linear g, split into those inside ``ylim`` and those off scale.

    Returns:
        ``(inside, off_scale)``, each a list of ``(g, xi_bulk)`` (the largest L's value).
    """
    inside, off = [], []
    lo, hi = ylim
    for g in gs:
        rows = sorted(_rows(xi_rows, "linear", "g", g), key=lambda r: r["L"])
        if not rows or not np.isfinite(rows[-1]["eq5_xi_bulk"]):
            continue
        xi5 = float(rows[-1]["eq5_xi_bulk"])
        (inside if lo <= xi5 <= hi else off).append((g, xi5))
    return inside, off


def fig3(*args: Any, path: Path, **kwargs: Any) -> Path:
    """Write the Fig. 3 PNG (panels a-d as in the paper, e: marginal P(s), f: xi/L vs t).

    Arguments as :func:`fig3_figure`, plus the output ``path``.
    """
    fig = fig3_figure(*args, **kwargs)
    return save_figure(fig, path, dpi=80)


def fig3_figure(
    xi_rows: list[dict[str, Any]],
    speed_rows: list[dict[str, Any]],
    ps_rows: list[dict[str, Any]],
    time_rows: list[dict[str, Any]],
    *,
    gs: list[float],
    lam: float,
    T: float,
    v0: float,
    xi_min_L: int,
    title: str,
) -> Any:
    """The Fig. 3 matplotlib figure (panels a-f; :func:`fig3` writes it).

    Panel a draws the eq. (5) bulk ξ of a g as a dotted line (with a legend entry) only
    where it falls inside the data's axes; values off scale are written in the panel
    instead. Panel c draws a linear fit with its Pearson r only for at least
    :data:`flockenv.paper.claims.MIN_SIZES` sizes (two points always give r = 1).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flockenv.paper.claims import MIN_SIZES

    fig, axes = plt.subplots(2, 3, figsize=(13.5, 8.0))
    (a, b, e), (c, d, f) = axes
    n_grid = np.geomspace(
        min(r["N"] for r in speed_rows) * 0.8, max(r["N"] for r in speed_rows) * 1.25, 200
    )
    # (a) linear xi vs L, eq. (5) bulk values as dotted lines where they fit the axes.
    ymax = 0.0
    for g in gs:
        rows = [r for r in _rows(xi_rows, "linear", "g", g) if r["L"] >= xi_min_L]
        if not rows:
            continue
        L = [r["L"] for r in rows]
        y = [r["xi"] for r in rows]
        ymax = max(ymax, max(y))
        a.errorbar(
            L,
            y,
            yerr=[r["xi_sem"] for r in rows],
            fmt="o-",
            ms=4,
            capsize=2,
            color=_colour("linear", g),
            label=f"linear g={g:g}",
        )
    ylim_a = a.get_ylim()
    inside, off = eq5_lines(xi_rows, gs, ylim_a) if ymax > 0 else ([], [])
    for g, xi5 in inside:
        a.axhline(
            xi5, ls=":", color=_colour("linear", g), lw=1, label=f"eq. (5) g={g:g}: ξ={xi5:.2f}"
        )
    a.set_ylim(*ylim_a)
    if off:
        a.text(
            0.98,
            0.03,
            "\n".join(["eq. (5) bulk ξ (off scale):", *(f"g={g:g}: ξ = {x:.3g}" for g, x in off)]),
            transform=a.transAxes,
            ha="right",
            va="bottom",
            fontsize=6.5,
        )
    a.set(
        xlabel="L",
        ylabel="ξ (eq. 17)",
        title="a  linear: ξ vs L" + (" (dotted: eq. 5 bulk ξ)" if inside else ""),
    )
    a.legend(fontsize=7, loc="upper left")
    # (b) linear s/v0 vs N with eq. (6) mean (solid) and eq. (7) typical (dashed).
    for g in gs:
        rows = _rows(speed_rows, "linear", "g", g)
        if not rows:
            continue
        col = _colour("linear", g)
        b.errorbar(
            [r["N"] for r in rows],
            [r["s_over_v0"] for r in rows],
            yerr=[r["s_sem"] for r in rows],
            fmt="o",
            ms=4,
            capsize=2,
            color=col,
            label=f"g={g:g}",
        )
        mean_th, _ = linear_mean_speed_moments(n_grid, g, T, v0)
        b.plot(n_grid, np.asarray(mean_th) / v0, "-", color=col, lw=1)
        b.plot(
            n_grid, np.asarray(linear_typical_speed(n_grid, g, T, v0)) / v0, "--", color=col, lw=0.8
        )
    _log_x(b)
    b.set(xlabel="N", ylabel="s / v0", title="b  linear: s vs N (— eq. 6 mean, -- eq. 7)")
    b.legend(fontsize=7)
    ylim_b = b.get_ylim()
    # (c) marginal xi vs L with a linear fit through the points.
    rows = [r for r in _rows(xi_rows, "marginal", "lam", lam) if r["L"] >= xi_min_L]
    if rows:
        L = np.array([r["L"] for r in rows], dtype=float)
        y = np.array([r["xi"] for r in rows])
        c.errorbar(
            L,
            y,
            yerr=[r["xi_sem"] for r in rows],
            fmt="o",
            ms=5,
            capsize=2,
            color=MARGINAL_COLOUR,
            label=f"marginal λ={lam:g}",
        )
        if L.size >= MIN_SIZES:
            k, q = np.polyfit(L, y, 1)
            rp = float(np.corrcoef(L, y)[0, 1])
            c.plot(
                L,
                k * L + q,
                "-",
                color=MARGINAL_COLOUR,
                lw=1,
                label=f"fit ξ={k:.3f}L{q:+.2f}, r={rp:.3f}",
            )
        ref = [r for r in _rows(xi_rows, "linear", "g", min(gs)) if r["L"] >= xi_min_L]
        if ref:
            c.plot(
                [r["L"] for r in ref],
                [r["xi"] for r in ref],
                "s--",
                ms=3,
                lw=0.8,
                color=_colour("linear", min(gs)),
                alpha=0.6,
                label=f"linear g={min(gs):g}",
            )
    c.set(xlabel="L", ylabel="ξ (eq. 17)", title="c  marginal: ξ vs L")
    c.legend(fontsize=7)
    # (d) marginal s/v0 vs N on panel b's y range, inset zoomed with the theory argmax.
    rows = _rows(speed_rows, "marginal", "lam", lam)
    if rows:
        N = [r["N"] for r in rows]
        s = [r["s_over_v0"] for r in rows]
        err = [r["s_sem"] for r in rows]
        d.errorbar(
            N,
            s,
            yerr=err,
            fmt="o",
            ms=5,
            capsize=2,
            color=MARGINAL_COLOUR,
            label=f"marginal λ={lam:g}",
        )
        th = np.asarray(marginal_typical_speed(n_grid, lam, T, v0)) / v0
        d.plot(n_grid, th, "-", color=MARGINAL_COLOUR, lw=1, label="theory s_typical")
        d.set_ylim(*ylim_b)
        ins = d.inset_axes([0.45, 0.45, 0.52, 0.5])
        ins.errorbar(N, s, yerr=err, fmt="o", ms=3, capsize=2, color=MARGINAL_COLOUR)
        ins.plot(n_grid, th, "-", color=MARGINAL_COLOUR, lw=1)
        _log_x(ins)
        ins.tick_params(labelsize=6)
    _log_x(d)
    d.set(xlabel="N", ylabel="s / v0", title="d  marginal: s vs N (inset: zoom)")
    d.legend(fontsize=7, loc="upper left")
    # (e) marginal P(s) from the time series vs the paper's P(s), in units of s_typical.
    for i, Lv in enumerate(sorted({r["L"] for r in ps_rows})):
        rr = [r for r in ps_rows if r["L"] == Lv]
        col = plt.cm.viridis(i / max(1, len({r["L"] for r in ps_rows}) - 1))
        e.step(
            [r["s_over_styp"] for r in rr],
            [r["density_sim"] for r in rr],
            where="mid",
            color=col,
            lw=1,
            label=f"N={rr[0]['N']}",
        )
        e.plot(
            [r["s_over_styp"] for r in rr], [r["density_theory"] for r in rr], ":", color=col, lw=1
        )
    e.set(
        xlabel="s / s_typical",
        ylabel="P(s) s_typical",
        title="e  marginal P(s): sim (steps) vs theory (dotted)",
    )
    if e.get_legend_handles_labels()[1]:
        e.legend(fontsize=7)
    # (f) equilibration: xi/L vs time at the largest L of every law.
    for law in {(r["control"], r["param"]) for r in time_rows}:
        rr = [r for r in time_rows if (r["control"], r["param"]) == law]
        Lmax = max(r["L"] for r in rr)
        rr = [r for r in rr if r["L"] == Lmax]
        f.plot(
            [r["t_mid"] for r in rr],
            [r["xi_over_L"] for r in rr],
            "-",
            color=_colour(*law),
            lw=1,
            label=("marginal" if law[0] == "marginal" else f"g={law[1]:g}") + f", L={Lmax}",
        )
    f.set(xlabel="t (production, 1/J)", ylabel="ξ / L", title="f  equilibration: ξ/L vs time")
    if f.get_legend_handles_labels()[1]:
        f.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def fig4(
    dens_rows: list[dict[str, Any]],
    width_rows: list[dict[str, Any]],
    *,
    sizes: list[int],
    title: str,
    path: Path,
) -> Path:
    """Write the Fig. 4 PNG: single-bird speed densities at three N, linear vs marginal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.6), squeeze=False)
    for ax, L in zip(axes[0], sizes, strict=True):
        for law in sorted({(r["control"], r["param"]) for r in dens_rows}):
            rr = [r for r in dens_rows if (r["control"], r["param"]) == law and r["L"] == L]
            if not rr:
                continue
            w = next(x for x in width_rows if (x["control"], x["param"]) == law and x["L"] == L)
            name = "marginal" if law[0] == "marginal" else f"linear g={law[1]:g}"
            ax.fill_between(
                [r["v_over_v0"] for r in rr],
                [r["density"] for r in rr],
                step="mid",
                alpha=0.35,
                color=_colour(*law),
            )
            ax.step(
                [r["v_over_v0"] for r in rr],
                [r["density"] for r in rr],
                where="mid",
                color=_colour(*law),
                lw=1,
                label=f"{name}: std {w['std']:.3f}",
            )
            N = rr[0]["N"]
        ws = [x for x in width_rows if x["L"] == L]
        lo = min((x["q05"] for x in ws), default=0.7) - 0.3
        hi = max((x["q95"] for x in ws), default=1.3) + 0.4
        ax.set(xlabel="|v_i| / v0", ylabel="P(|v_i|)", title=f"N = {N}", xlim=(max(0, lo), hi))
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi=80)
