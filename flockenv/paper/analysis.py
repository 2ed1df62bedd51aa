"""Tables behind the paper's Figs. 3 and 4, computed from a sweep store.

Every number is a time average over the production samples of one or more runs (seeds).
Error bars are standard errors over *time blocks*: each run's series is cut into
``n_blocks`` contiguous blocks, and the blocks of all seeds of a point are treated as
independent samples, ``sem = std(block means, ddof=1) / sqrt(n_blocks_total)``. That is
honest only when a block is longer than the correlation time of the observable; for the
group speed under linear control that time is ``1/(2g)`` (500 time units at g = 1e-3),
so each row also carries ``relax_times = t_run * 2g`` and the first-half / second-half
means, which show when a run has not reached its stationary state.

Observables (paper, Methods): ``xi`` is eq. (17) per snapshot (``flockenv.simulate``),
``s = mean_i |v_i|`` the group speed, ``P(|v_i|)`` the single-bird speed histogram.
Theory: eq. (5) ``xi_bulk = r1 sqrt(J n_c / g)`` with ``r1 = 1`` (density 1) and ``n_c``
the measured mean neighbour count; eq. (6)/(7) for linear control; the marginal ``P(s)``.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.sim import SimConfig
from flockenv.simulate import load_result
from flockenv.sweep.store import Store
from flockenv.theory import (
    linear_bulk_correlation_length,
    linear_mean_speed_moments,
    linear_typical_speed,
    marginal_mean_speed_moments,
    marginal_mean_speed_pdf,
    marginal_typical_speed,
)


@dataclass
class RunData:
    """The parts of one result file the figures use.

    Attributes:
        run_id: store id.
        law: ``("linear", g)`` or ``("marginal", lam)``.
        L: box side (first side for elongated boxes).
        N: birds.
        sim: the run's sim config (dict).
        t_run: production time (time units).
        series: ``t, s, xi, phi, nn_mean, speed_std, r0`` (production samples).
        speed_hist: single-bird speed histogram summed over the stored samples.
        speed_edges: its bin edges in units of ``v0``.
        n_hist: number of stored histogram samples (each of ``N`` birds).
        seed: the run's seed (``-1`` if unknown).
        dr: the ``C(r)`` bin width of its ``xi`` (length).
    """

    run_id: str
    law: tuple[str, float]
    L: int
    N: int
    sim: dict[str, Any]
    t_run: float
    series: dict[str, np.ndarray]
    speed_hist: np.ndarray
    speed_edges: np.ndarray
    n_hist: int = 0
    seed: int = -1
    dr: float = 0.25


def law_of(sim: Mapping[str, Any]) -> tuple[str, float]:
    """The (control, parameter) pair that names a curve: g for linear/quartic, lam for marginal."""
    control = sim["control"]
    return (control, float(sim["lam"] if control == "marginal" else sim["g"]))


def law_label(law: tuple[str, float]) -> str:
    """Legend text of a law."""
    control, value = law
    return f"marginal λ={value:g}" if control == "marginal" else f"{control} g={value:g}"


def load_store(store: str | Path) -> list[RunData]:
    """Load every indexed run of a store (series, histograms, configs).

    Args:
        store: store directory.

    Returns:
        One :class:`RunData` per indexed run.
    """
    st = Store(store)
    out = []
    for rid, entry in sorted(st.entries().items()):
        res = load_result(st.root / entry["path"])
        sim = res["meta"]["sim"]
        run = res["meta"]["run"]
        out.append(
            RunData(
                run_id=rid,
                law=law_of(sim),
                L=int(round(float(res["box"][0]))),
                N=int(res["meta"]["N"]),
                sim=sim,
                t_run=float(run["steps"]) * float(sim["dt"]),
                series={
                    k: np.asarray(res[k], dtype=np.float64)
                    for k in ("t", "s", "xi", "phi", "nn_mean", "speed_std", "r0")
                },
                speed_hist=np.asarray(res["speed_hist"], dtype=np.float64).sum(axis=0),
                speed_edges=np.asarray(res["speed_edges"], dtype=np.float64),
                n_hist=int(np.asarray(res["speed_hist"]).shape[0]),
                seed=int(run.get("seed", -1)),
                dr=float(run.get("dr", 0.25)),
            )
        )
    return out


def select_longest(runs: Iterable[RunData]) -> dict[tuple[tuple[str, float], int], list[RunData]]:
    """Group runs by (law, L), keeping for each only the runs of the longest production time.

    Why: a sweep may hold short runs for the xi panels and long runs at small N for the
    linear group speed (which relaxes in ``1/(2g)``); the longer runs are the better estimate.
    """
    groups: dict[tuple[tuple[str, float], int], list[RunData]] = defaultdict(list)
    for r in runs:
        groups[(r.law, r.L)].append(r)
    out = {}
    for key, rs in groups.items():
        longest = max(r.t_run for r in rs)
        out[key] = [r for r in rs if math.isclose(r.t_run, longest)]
    return dict(sorted(out.items(), key=lambda kv: (kv[0][0], kv[0][1])))


@dataclass
class Stat:
    """Mean, block standard error, sample std and half-run means of one observable."""

    mean: float
    sem: float
    std: float
    first: float
    second: float
    n_blocks: int
    extra: dict[str, float] = field(default_factory=dict)


def block_stat(series: list[np.ndarray], n_blocks: int = 5) -> Stat:
    """Pool a per-run observable over runs with block error bars (module doc).

    Args:
        series: one 1-D array per run (NaN samples are dropped).
        n_blocks: blocks per run.

    Returns:
        The :class:`Stat`; NaN fields when no finite sample exists.
    """
    blocks, firsts, seconds, alls = [], [], [], []
    for x in series:
        x = np.asarray(x, dtype=np.float64)
        x = x[np.isfinite(x)]
        if x.size == 0:
            continue
        alls.append(x)
        h = x.size // 2
        firsts.append(x[:h].mean() if h else x.mean())
        seconds.append(x[h:].mean())
        nb = max(1, min(n_blocks, x.size))
        blocks.extend(b.mean() for b in np.array_split(x, nb))
    if not alls:
        nan = math.nan
        return Stat(nan, nan, nan, nan, nan, 0)
    b = np.asarray(blocks)
    sem = float(b.std(ddof=1) / math.sqrt(b.size)) if b.size > 1 else math.nan
    pooled = np.concatenate(alls)
    return Stat(
        mean=float(np.mean([x.mean() for x in alls])),
        sem=sem,
        std=float(pooled.std()),
        first=float(np.mean(firsts)),
        second=float(np.mean(seconds)),
        n_blocks=int(b.size),
    )


def lattice_theory(sim: Mapping[str, Any], law: tuple[str, float], dr: float = 0.25):
    """``(xi_ref, xi_law)``: the lattice-field predictions for a run's box (length).

    ``xi_ref`` is the massless reference (:func:`flockenv.theory.massless_correlation_length`),
    ``xi_law`` the law's own prediction: the lattice ``xi`` at ``g`` for linear control,
    at the Hartree stiffness ``g_eff(lam, T)`` for marginal control; NaN for other laws.
    """
    from flockenv.theory import (
        linear_lattice_correlation_length,
        marginal_correlation_length,
        massless_correlation_length,
    )

    # The run's box as the simulator derives it (``box``, else the cube of side ``L``).
    box = tuple(int(b) for b in SimConfig.from_dict(sim).box_array)
    ref = float(massless_correlation_length(box, dr=dr))
    if law[0] == "linear":
        own = float(linear_lattice_correlation_length(law[1], box, J=sim["J"], dr=dr))
    elif law[0] == "marginal":
        own = float(
            marginal_correlation_length(law[1], sim["T"], box, J=sim["J"], v0=sim["v0"], dr=dr)
        )
    else:
        own = math.nan
    return ref, own


def xi_table(runs: list[RunData], n_blocks: int = 5) -> list[dict[str, Any]]:
    """Rows of Fig. 3a/c: xi vs L per law (plus eq. 5 for linear control).

    ``xi_ref_theory`` is the massless reference of the lattice theory for the box and
    ``xi_ratio_theory = xi / xi_ref_theory``; ``xi_theory`` is the law's own lattice
    prediction (:func:`lattice_theory`).
    """
    rows = []
    for (law, L), rs in select_longest(runs).items():
        xi = block_stat([r.series["xi"] for r in rs], n_blocks)
        nn = float(np.mean([np.nanmean(r.series["nn_mean"]) for r in rs]))
        sim = rs[0].sim
        eq5 = (
            float(linear_bulk_correlation_length(1.0, sim["J"], nn, law[1]))
            if law[0] == "linear"
            else math.nan
        )
        ref_th, own_th = lattice_theory(sim, law, rs[0].dr)
        rows.append(
            {
                "control": law[0],
                "g": law[1] if law[0] != "marginal" else math.nan,
                "lam": law[1] if law[0] == "marginal" else math.nan,
                "L": L,
                "N": rs[0].N,
                "n_runs": len(rs),
                "t_run": rs[0].t_run,
                "xi": xi.mean,
                "xi_sem": xi.sem,
                "xi_std": xi.std,
                "xi_over_L": xi.mean / L,
                "xi_first_half": xi.first,
                "xi_second_half": xi.second,
                "phi": float(np.mean([np.nanmean(r.series["phi"]) for r in rs])),
                "nn_mean": nn,
                "nn_final": float(np.mean([r.series["nn_mean"][-1] for r in rs])),
                "eq5_xi_bulk": eq5,
                "xi_ref_theory": ref_th,
                "xi_ratio_theory": xi.mean / ref_th,
                "xi_theory": own_th,
                "T": float(sim["T"]),
                "seeds": _seeds_text(rs),
            }
        )
    return rows


def _seeds_text(runs: Iterable[RunData]) -> str:
    """The seeds of a point as ``"0 1 2"`` (sorted; one CSV cell)."""
    return " ".join(str(s) for s in sorted({r.seed for r in runs}))


#: Sim parameters that must agree between a law and its reference at one size.
MATCH_KEYS = ("T", "v0", "J", "r_c", "dt")


def xi_ratio_table(
    runs: list[RunData],
    law: tuple[str, float],
    ref: tuple[str, float] = ("linear", 1e-3),
    n_blocks: int = 5,
    xi_min_L: int = 0,
) -> list[dict[str, Any]]:
    """``xi_law(L) / xi_ref(L)`` against a massless reference, from matched runs only.

    At each L the law's runs are paired with the reference's runs of the same production
    time, seeds and :data:`MATCH_KEYS` (T, v0, J, r_c, dt); of several matching groups the
    one with the most common seeds (then the longest runs) is used, with those seeds only.
    The ratio's error propagates the two block errors:
    ``ratio * sqrt((sem/xi)^2 + (sem_ref/xi_ref)^2)``.

    Why a reference: xi/L is not constant at these sizes even for a massless law (finite-size
    corrections to eq. 17), so claim (a)'s "scale-free" is judged by this ratio being 1
    (:mod:`flockenv.paper.claims`).

    Args:
        runs: loaded runs.
        law: the law under test, e.g. ``("marginal", 0.1)``.
        ref: the reference law (linear g = 1e-3: ``xi_bulk`` of eq. 5 far beyond the box).
        n_blocks: blocks per run for the error bars.
        xi_min_L: smallest L.

    Returns:
        Rows ``(L, N, t_run, T, seeds, n_runs, xi, xi_sem, xi_ref, xi_ref_sem, ratio,
        ratio_err)``, by L; sizes without a matched pair are left out.
    """

    def key(r: RunData) -> tuple:
        return (round(r.t_run, 9), *(r.sim.get(k) for k in MATCH_KEYS))

    rows = []
    for L in sorted({r.L for r in runs if r.law == law and r.L >= xi_min_L}):
        mine: dict[tuple, dict[int, RunData]] = defaultdict(dict)
        theirs: dict[tuple, dict[int, RunData]] = defaultdict(dict)
        for r in runs:
            if r.L == L and r.law in (law, ref):
                (mine if r.law == law else theirs)[key(r)].setdefault(r.seed, r)
        best = None
        for k in mine.keys() & theirs.keys():
            seeds = sorted(mine[k].keys() & theirs[k].keys())
            if seeds and (best is None or (len(seeds), k[0]) > (len(best[1]), best[0][0])):
                best = (k, seeds)
        if best is None:
            continue
        k, seeds = best
        a = block_stat([mine[k][s].series["xi"] for s in seeds], n_blocks)
        b = block_stat([theirs[k][s].series["xi"] for s in seeds], n_blocks)
        ratio = a.mean / b.mean
        err = abs(ratio) * math.sqrt((a.sem / a.mean) ** 2 + (b.sem / b.mean) ** 2)
        first = mine[k][seeds[0]]
        rows.append(
            {
                "L": L,
                "N": first.N,
                "t_run": first.t_run,
                "T": float(first.sim["T"]),
                "seeds": " ".join(str(s) for s in seeds),
                "n_runs": len(seeds),
                "xi": a.mean,
                "xi_sem": a.sem,
                "xi_ref": b.mean,
                "xi_ref_sem": b.sem,
                "ratio": ratio,
                "ratio_err": err,
            }
        )
    return rows


def speed_table(runs: list[RunData], n_blocks: int = 5) -> list[dict[str, Any]]:
    """Rows of Fig. 3b/d: group speed s/v0 vs N per law, with eq. (6)/(7) or marginal theory."""
    rows = []
    for (law, _L), rs in select_longest(runs).items():
        sim = rs[0].sim
        v0, T, N = float(sim["v0"]), float(sim["T"]), rs[0].N
        s = block_stat([r.series["s"] / v0 for r in rs], n_blocks)
        if law[0] == "linear":
            mean_th, std_th = linear_mean_speed_moments(N, law[1], T, v0)
            typ = linear_typical_speed(N, law[1], T, v0)
            relax = rs[0].t_run * 2.0 * law[1]
        elif law[0] == "marginal":
            mean_th, std_th = marginal_mean_speed_moments(N, law[1], T, v0)
            typ = marginal_typical_speed(N, law[1], T, v0)
            relax = math.nan
        else:
            mean_th = std_th = typ = relax = math.nan
        rows.append(
            {
                "control": law[0],
                "g": law[1] if law[0] != "marginal" else math.nan,
                "lam": law[1] if law[0] == "marginal" else math.nan,
                "L": rs[0].L,
                "N": N,
                "n_runs": len(rs),
                "t_run": rs[0].t_run,
                "relax_times": relax,
                "s_over_v0": s.mean,
                "s_sem": s.sem,
                "s_std_t": s.std,
                "s_first_half": s.first,
                "s_second_half": s.second,
                "theory_mean": float(mean_th) / v0,
                "theory_std": float(std_th) / v0,
                "theory_typical": float(typ) / v0,
            }
        )
    return rows


def single_speed_table(
    runs: list[RunData], laws: list[tuple[str, float]], sizes: list[int]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Fig. 4: single-bird speed densities of |v_i|/v0 and their widths.

    Args:
        runs: loaded runs.
        laws: laws to compare (e.g. linear g = 1e-3 and marginal).
        sizes: box sides L of the three panels.

    Returns:
        ``(density_rows, width_rows)``: per bin ``(control, param, L, N, v_over_v0,
        density)``; per (law, L) the mean, std and 5-95 % range of ``|v_i|/v0`` pooled over
        time and seeds, and the within-snapshot std with its block error.
    """
    groups = select_longest(runs)
    dens_rows, width_rows = [], []
    for law in laws:
        for L in sizes:
            rs = groups.get((law, L))
            if not rs:
                continue
            edges = rs[0].speed_edges
            hist = np.sum([r.speed_hist for r in rs], axis=0)
            centres = 0.5 * (edges[1:] + edges[:-1])
            width = np.diff(edges)
            total = hist.sum()
            dens = hist / (total * width) if total else hist
            mean = float((centres * hist).sum() / total)
            std = float(math.sqrt(((centres - mean) ** 2 * hist).sum() / total))
            cdf = np.cumsum(hist) / total
            q05, q95 = (float(np.interp(q, cdf, edges[1:])) for q in (0.05, 0.95))
            # The pooled std mixes the within-flock spread with the wandering of the
            # group speed over time; the within-flock part alone is the time average of the
            # per-snapshot std (speed_std series), given with a block error bar.
            snap = block_stat([r.series["speed_std"] / float(r.sim["v0"]) for r in rs])
            for c, d in zip(centres, dens, strict=True):
                dens_rows.append(
                    {
                        "control": law[0],
                        "param": law[1],
                        "L": L,
                        "N": rs[0].N,
                        "v_over_v0": float(c),
                        "density": float(d),
                    }
                )
            width_rows.append(
                {
                    "control": law[0],
                    "param": law[1],
                    "L": L,
                    "N": rs[0].N,
                    "n_runs": len(rs),
                    "t_run": rs[0].t_run,
                    "mean": mean,
                    "std": std,
                    "snapshot_std": snap.mean,
                    "snapshot_std_sem": snap.sem,
                    "q05": q05,
                    "q95": q95,
                    # Birds faster than the top edge are not in the histogram: say how many.
                    "frac_beyond_edges": float(1 - total / max(1, sum(r.N * r.n_hist for r in rs))),
                }
            )
    return dens_rows, width_rows


def marginal_ps_table(runs: list[RunData], lam: float, bins: int = 30) -> list[dict[str, Any]]:
    """Fig. 3d inset: histogram of the group speed s_t vs the marginal P(s), per N.

    Returns:
        Rows ``(L, N, s_over_styp, density_sim, density_theory)`` with ``s`` in units of the
        theory's typical speed and densities in units of ``1/s_typical``.
    """
    rows = []
    for (law, L), rs in select_longest(runs).items():
        if law != ("marginal", lam):
            continue
        sim = rs[0].sim
        v0, T, N = float(sim["v0"]), float(sim["T"]), rs[0].N
        styp = float(marginal_typical_speed(N, lam, T, v0))
        x = np.concatenate([r.series["s"] for r in rs]) / styp
        lo, hi = min(x.min(), 0.9), max(x.max(), 1.1)
        hist, edges = np.histogram(x, bins=bins, range=(lo, hi), density=True)
        centres = 0.5 * (edges[1:] + edges[:-1])
        theory = np.asarray(marginal_mean_speed_pdf(centres * styp, N, lam, T, v0)) * styp
        for c, h, th in zip(centres, hist, theory, strict=True):
            rows.append(
                {
                    "L": L,
                    "N": N,
                    "s_over_styp": float(c),
                    "density_sim": float(h),
                    "density_theory": float(th),
                }
            )
    return rows


def xi_time_table(runs: list[RunData], window: float = 25.0) -> list[dict[str, Any]]:
    """xi/L against time, averaged over seeds in windows of ``window`` time units.

    The equilibration check of the issue: a stationary run has a flat xi(t).
    """
    rows = []
    for (law, L), rs in select_longest(runs).items():
        t = rs[0].series["t"]
        edges = np.arange(0.0, t.max() + window, window)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            vals = [
                np.nanmean(r.series["xi"][(r.series["t"] > a) & (r.series["t"] <= b)])
                for r in rs
                if np.any((r.series["t"] > a) & (r.series["t"] <= b))
            ]
            if vals:
                rows.append(
                    {
                        "control": law[0],
                        "param": law[1],
                        "L": L,
                        "t_mid": 0.5 * (a + b),
                        "xi_over_L": float(np.mean(vals)) / L,
                        "s_over_v0": float(
                            np.mean(
                                [
                                    np.mean(
                                        r.series["s"][(r.series["t"] > a) & (r.series["t"] <= b)]
                                    )
                                    for r in rs
                                ]
                            )
                        )
                        / float(rs[0].sim["v0"]),
                    }
                )
    return rows
