"""Regime map: where linear and marginal control can be scale-free and speed-flat at once.

A speed-control law meets the paper's two requirements in a range of flock sizes
``N_min ... N_max`` when

* **scale-free** at the largest box: ``R = xi_law / xi_ref >= ratio_min`` (default 0.95),
  ``xi_ref`` the massless reference of the same box
  (:func:`flockenv.theory.massless_correlation_length`);
* **speed-flat** at the smallest flock: ``|<s>/v0 - 1| <= drift_max`` (default 2 %).

For linear control (``F = 2 g v_hat (v0 - |v|)``) these are the two sides of the paper's
eq. (10) made quantitative: the drift of the mean of eq. (6) at ``N_min``
(:func:`flockenv.theory.linear_mean_speed_moments`) falls with ``g``, so speed-flat means
``g >= g_lo``; the lattice ``xi`` at ``g``
(:func:`flockenv.theory.linear_lattice_correlation_length`) falls with ``g``, so scale-free
means ``g <= g_hi``. The window is open where
``g_lo <= g_hi``. Its marginal counterpart (``F = 8 lam / v0^6 v (v0^2 - v^2)^3``) uses the
marginal ``P(s)`` of the paper for the drift (:func:`flockenv.theory.marginal_mean_speed_moments`,
``lam >= lam_lo``) and the Hartree stiffness ``g_eff(lam, T)`` of the largest box for the
correlation (:func:`flockenv.theory.marginal_xi_ratio`, ``lam <= lam_hi``).

Both families depend on ``T`` and ``v0`` only through ``tau = T / v0^2`` (the symmetry
``v -> a v, v0 -> a v0, T -> a^2 T``); the map is drawn over ``tau`` (``J = 1``) and the
longest side ``L_max`` of the largest box. The margin ``log10(hi / lo)`` is positive where
the family can do both; the figure shades it and draws the boundary of each family.

The marginal drift is the paper's uniform-mode ``P(s)`` plus the local shift of the
asymmetric force (:func:`flockenv.theory.marginal_speed_shift`, ``~ -2.5 W tau``: the
group speed sags below ``v0`` at every ``N``, about 3 % at ``tau = 0.05``), so its drift need
not be monotone in ``lam`` and the speed-flat set is found on a grid. The map colours
``best_ratio``, the largest ``xi / xi_ref`` of a speed-flat law (the family is open where it
reaches ``ratio_min``); :func:`plot_map` can overlay measured points.

``python -m flockenv.paper.regime [--out docs/studies/correlation_vs_control/figures]``
writes ``regime_map.csv`` and ``regime_map.png``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Scale-free: ``xi_law / xi_ref`` at the largest box at least this.
RATIO_MIN = 0.95
#: Speed-flat: ``|<s>/v0 - 1|`` at the smallest flock at most this.
DRIFT_MAX = 0.02
#: Bracket of the parameter searches (1 / time).
PARAM_RANGE = (1e-9, 1e3)


@dataclass(frozen=True)
class Window:
    """The feasible parameter interval of one family at one ``(tau, box)``.

    Attributes:
        lo: smallest parameter that is speed-flat at ``N_min`` (1 / time).
        hi: largest parameter that is scale-free in the largest box (1 / time).
    """

    lo: float
    hi: float

    @property
    def open(self) -> bool:
        """Both requirements can be met (``lo <= hi``)."""
        return bool(self.lo <= self.hi)

    @property
    def margin(self) -> float:
        """``log10(hi / lo)``: > 0 open, < 0 shut (decades; ``-inf``: nothing speed-flat)."""
        return float(math.log10(self.hi / self.lo)) if math.isfinite(self.lo) else -math.inf


def _threshold(f: Callable[[float], float], target: float) -> float:
    """Parameter ``p`` where the falling function ``f(p)`` crosses ``target``.

    Log-bisection on :data:`PARAM_RANGE` to a relative ``1e-6``. A target at or above
    ``f`` of the lower end gives the lower end, at or below ``f`` of the upper end the
    upper end (the window is then bounded by the search range).
    """
    lo, hi = (math.log(x) for x in PARAM_RANGE)
    if target >= f(math.exp(lo)):
        return math.exp(lo)
    if target <= f(math.exp(hi)):
        return math.exp(hi)
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        if f(math.exp(mid)) > target:
            lo = mid
        else:
            hi = mid
    return math.exp(0.5 * (lo + hi))


def _check(tau: float, n_min: int, box: Sequence[int], ratio_min: float, drift_max: float):
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"tau={tau!r}: must be a finite number > 0 (tau = T / v0^2)")
    if int(n_min) < 2:
        raise ValueError(f"n_min={n_min!r}: the smallest flock needs at least 2 birds")
    if len(box) != 3:
        raise ValueError(f"box={box!r}: needs three integer sides")
    if not 0 < ratio_min < 1:
        raise ValueError(f"ratio_min={ratio_min!r}: must be in (0, 1)")
    if not drift_max > 0:
        raise ValueError(f"drift_max={drift_max!r}: must be > 0")


def linear_window(
    tau: float,
    box: Sequence[int],
    n_min: int = 27,
    *,
    J: float = 1.0,
    ratio_min: float = RATIO_MIN,
    drift_max: float = DRIFT_MAX,
    dr: float = 0.25,
) -> Window:
    """``[g_lo, g_hi]`` of linear control (eq. 10 made quantitative; module doc).

    Args:
        tau: ``T / v0^2`` (1 / time).
        box: the largest box, three integer sides (lattice spacings).
        n_min: the smallest flock (birds).
        J: alignment strength (1 / time).
        ratio_min: scale-free threshold of ``xi / xi_ref``.
        drift_max: speed-flat threshold of ``|<s>/v0 - 1|``.
        dr: ``C(r)`` bin width of ``xi`` (length).
    """
    from flockenv.theory import (
        linear_lattice_correlation_length,
        linear_mean_speed_moments,
        massless_correlation_length,
    )

    _check(tau, n_min, box, ratio_min, drift_max)
    ref = massless_correlation_length(tuple(box), dr=dr)
    lo = _threshold(
        lambda g: float(linear_mean_speed_moments(n_min, g, tau, 1.0)[0]) - 1.0, drift_max
    )
    hi = _threshold(
        lambda g: linear_lattice_correlation_length(g, tuple(box), J=J, dr=dr) / ref, ratio_min
    )
    return Window(lo, hi)


def marginal_drift(lam: float, tau: float, n_min: int = 27, *, J: float = 1.0) -> float:
    """``<s>/v0 - 1`` of marginal control at ``n_min`` birds (dimensionless).

    :func:`flockenv.theory.marginal_drift` (the paper's uniform-mode ``P(s)`` plus the local
    shift of the asymmetric force) on the cube of ``n_min`` birds, at ``v0 = 1``, ``T = tau``.
    """
    from flockenv.theory import marginal_drift as drift

    side = round(n_min ** (1 / 3))
    if side**3 != int(n_min) or side < 3:
        raise ValueError(f"n_min={n_min!r}: must be a cube L^3 with L >= 3 (the drift flock)")
    return drift(lam, tau, (side,) * 3, J=J)


#: The marginal amplitudes scanned by :func:`marginal_window` (its drift need not be
#: monotone: the uniform mode pushes ``s`` up, the local shift pulls it down).
LAM_GRID = tuple(float(x) for x in np.geomspace(1e-5, 10.0, 37))


def marginal_window(
    tau: float,
    box: Sequence[int],
    n_min: int = 27,
    *,
    J: float = 1.0,
    ratio_min: float = RATIO_MIN,
    drift_max: float = DRIFT_MAX,
    dr: float = 0.25,
) -> Window:
    """``[lam_lo, lam_hi]`` of marginal control (module doc); arguments as :func:`linear_window`.

    ``lam_lo``: the smallest speed-flat ``lam`` of :data:`LAM_GRID` (drift from
    :func:`marginal_drift`); ``lam_hi``: the largest scale-free one (bisection, the ratio
    falls with ``lam``). No speed-flat ``lam`` at all gives ``lo = inf`` (shut).
    """
    from flockenv.theory import marginal_xi_ratio

    _check(tau, n_min, box, ratio_min, drift_max)
    flat = [lam for lam in LAM_GRID if abs(marginal_drift(lam, tau, n_min, J=J)) <= drift_max]
    lo = min(flat) if flat else math.inf
    hi = _threshold(
        lambda lam: float(marginal_xi_ratio(lam, tau, tuple(box), J=J, dr=dr)), ratio_min
    )
    return Window(lo, hi)


def best_ratio(window: Window, ratio_at: Callable[[float], float]) -> float:
    """The largest ``xi / xi_ref`` of a speed-flat parameter: ``ratio_at(lo)`` (0 if none)."""
    return float(ratio_at(window.lo)) if math.isfinite(window.lo) else 0.0


def elongated_box(length: int, width: int = 4) -> tuple[int, int, int]:
    """``(L, w, w)`` (``w = 4``: real flocks are elongated; long ``L`` at modest ``N``)."""
    return (int(length), int(width), int(width))


def regime_map(
    taus: Sequence[float],
    lengths: Sequence[int],
    n_min: int = 27,
    *,
    width: int = 4,
    ratio_min: float = RATIO_MIN,
    drift_max: float = DRIFT_MAX,
    dr: float = 0.25,
) -> list[dict[str, Any]]:
    """One row per ``(tau, L_max)``: both families' windows (box ``L_max x w x w``).

    Returns:
        Rows with ``tau, L_max, box, N_max, n_min, linear_g_lo, linear_g_hi,
        linear_margin, linear_open, linear_best_ratio, marginal_lam_lo, marginal_lam_hi,
        marginal_margin, marginal_open, marginal_best_ratio`` (``*_best_ratio``: the
        largest ``xi / xi_ref`` in ``L_max`` of a law that is speed-flat at ``n_min``).
    """
    if not taus or not lengths:
        raise ValueError("regime_map: taus and lengths must be non-empty")
    from flockenv.theory import (
        linear_lattice_correlation_length,
        marginal_xi_ratio,
        massless_correlation_length,
    )

    rows = []
    ref: dict[tuple[int, int, int], float] = {}
    for length in lengths:
        box = elongated_box(length, width)
        ref[box] = float(massless_correlation_length(box, dr=dr))
        for tau in taus:
            lin = linear_window(tau, box, n_min, ratio_min=ratio_min, drift_max=drift_max, dr=dr)
            mar = marginal_window(tau, box, n_min, ratio_min=ratio_min, drift_max=drift_max, dr=dr)
            lin_best = best_ratio(
                lin, lambda g, b=box: linear_lattice_correlation_length(g, b, dr=dr) / ref[b]
            )
            mar_best = best_ratio(
                mar, lambda lam, b=box, t=tau: float(marginal_xi_ratio(lam, t, b, dr=dr))
            )
            rows.append(
                {
                    "tau": float(tau),
                    "L_max": int(length),
                    "box": "x".join(str(b) for b in box),
                    "N_max": int(np.prod(box)),
                    "n_min": int(n_min),
                    "linear_g_lo": lin.lo,
                    "linear_g_hi": lin.hi,
                    "linear_margin": lin.margin,
                    "linear_open": lin.open,
                    "linear_best_ratio": lin_best,
                    "marginal_lam_lo": mar.lo,
                    "marginal_lam_hi": mar.hi,
                    "marginal_margin": mar.margin,
                    "marginal_open": mar.open,
                    "marginal_best_ratio": mar_best,
                }
            )
    return rows


HEADER = (
    "# Regime map (flockenv.paper.regime): per (tau = T/v0^2, L_max), the parameter window "
    "of each family that is scale-free (xi/xi_ref >= {ratio_min:g} in the box L_max x {w} x {w}) "
    "and speed-flat (|<s>/v0 - 1| <= {drift_max:g} at N = {n_min}); margin = log10(hi/lo), "
    "open = margin >= 0; best_ratio = the largest xi/xi_ref of a speed-flat law (open iff "
    ">= {ratio_min:g}). Theory only: lattice Gaussian field (xi); eq. (6) and, for marginal, "
    "the paper's P(s) plus the local shift -2.5 <delta^2>/v0^2 (drift). J = 1, dr = 0.25."
)


def write_map(rows: list[dict[str, Any]], path: Path, header: str) -> Path:
    """CSV with a ``#`` header line; floats with 6 significant digits (the reproduction's)."""
    from flockenv.paper.reproduce import write_csv

    return write_csv(path, rows, header=header)


def plot_map(
    rows: list[dict[str, Any]],
    path: Path,
    *,
    points: Sequence[dict[str, Any]] = (),
    title: str = "",
) -> Path:
    """Two panels (linear, marginal): margin over (tau, L_max), the open boundary, points.

    ``points``: measured ``{"tau", "L_max", "family", "both": bool}`` markers (filled where
    the measured family met both requirements).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flockenv.io import save_figure

    taus = sorted({r["tau"] for r in rows})
    lengths = sorted({r["L_max"] for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for ax, fam in zip(axes, ("linear", "marginal"), strict=True):
        m = np.array(
            [
                [
                    next(r for r in rows if r["tau"] == t and r["L_max"] == L)[f"{fam}_best_ratio"]
                    for t in taus
                ]
                for L in lengths
            ]
        )
        pc = ax.pcolormesh(taus, lengths, m, cmap="viridis", vmin=0, vmax=1, shading="nearest")
        if len(taus) > 1 and len(lengths) > 1:
            ax.contour(taus, lengths, m, levels=[RATIO_MIN], colors="w", linewidths=1.5)
        for p in points:
            if p.get("family") == fam:
                ax.plot(
                    p["tau"],
                    p["L_max"],
                    "o",
                    ms=8,
                    mec="r",
                    mfc="r" if p.get("both") else "none",
                )
        ax.set_xscale("log")
        ax.set_yscale("log", base=2)
        ax.set_xlabel("τ = T / v0²")
        ax.set_title(f"{fam}: best ξ/ξ_ref of a speed-flat law")
        fig.colorbar(pc, ax=ax)
    axes[0].set_ylabel("L_max (box L_max × 4 × 4)")
    fig.suptitle(title or "scale-free (ξ/ξ_ref ≥ 0.95) and speed-flat (|drift| ≤ 2 %) at N = 27")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def frontier_points(path: str | Path) -> list[dict[str, Any]]:
    """Measured map points from a ``flockenv frontier`` output (``frontier.json``).

    Per family: its ``tau`` and ``L_max``, the best measured ``xi_ratio`` of a speed-flat
    parameter (``|drift| <= DRIFT_MAX``; 0 if none) and ``both`` (that ratio reaches
    :data:`RATIO_MIN`).
    """
    import json

    data = json.loads(Path(path).read_text())
    sim = data["config"]["sim"]
    tau = float(sim["T"]) / float(sim["v0"]) ** 2
    length = int(data["xi_box"]["L"])
    points = []
    for fam in ("linear", "marginal"):
        rows = [r for r in data["rows"] if r.get("controller") == fam]
        if not rows:
            continue
        flat = [float(r["xi_ratio"]) for r in rows if abs(float(r["drift"])) <= DRIFT_MAX]
        best = max(flat, default=0.0)
        points.append(
            {
                "family": fam,
                "tau": tau,
                "L_max": length,
                "best_ratio": best,
                "both": best >= RATIO_MIN,
            }
        )
    return points


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m flockenv.paper.regime``: write ``regime_map.csv`` and ``regime_map.png``."""
    p = argparse.ArgumentParser(
        prog="python -m flockenv.paper.regime", description=__doc__.split("\n")[0]
    )
    p.add_argument(
        "--out", default="docs/studies/correlation_vs_control/figures", help="output folder"
    )
    p.add_argument("--n-min", type=int, default=27, help="smallest flock (birds)")
    p.add_argument("--taus", type=float, nargs="+", default=None, help="tau = T/v0^2 values")
    p.add_argument("--lengths", type=int, nargs="+", default=None, help="L_max values")
    p.add_argument(
        "--frontier", default=None, help="frontier.json of a `flockenv frontier` run to overlay"
    )
    args = p.parse_args(argv)
    taus = args.taus or [float(x) for x in np.geomspace(1e-3, 0.2, 12)]
    lengths = args.lengths or [8, 12, 16, 24, 32, 48, 64]
    rows = regime_map(taus, lengths, args.n_min)
    out = Path(args.out)
    header = HEADER.format(ratio_min=RATIO_MIN, w=4, drift_max=DRIFT_MAX, n_min=args.n_min)
    write_map(rows, out / "regime_map.csv", header)
    points = frontier_points(args.frontier) if args.frontier else []
    for pt in points:
        print(
            f"measured {pt['family']}: tau = {pt['tau']:g}, L_max = {pt['L_max']}: best "
            f"speed-flat xi/xi_ref = {pt['best_ratio']:.3f}"
        )
    plot_map(rows, out / "regime_map.png", points=points)
    print(f"wrote {out / 'regime_map.csv'} and {out / 'regime_map.png'} ({len(rows)} cells)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
