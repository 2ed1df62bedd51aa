"""``flockenv reproduce fig3|fig4|all --scale quick|medium|paper``: run the sweep, draw, tabulate.

The configs live in ``configs/paper/<scale>.yaml``: one sweep (both figures share it, so
the second figure costs nothing) with an ``analysis:`` section naming the laws, the
marginal amplitude, the three Fig. 4 sizes and the block count. The sweep is idempotent:
rerunning skips finished runs and resumes interrupted ones; ``--no-run`` only analyses
what the store holds.

Outputs (``--out``, default ``<store>/figures``): ``fig3.png`` / ``fig4.png``, CSVs of
every plotted point with error bars (``fig3_xi.csv``, ``fig3_speed.csv``,
``fig3_marginal_ps.csv``, ``fig3_xi_time.csv``, ``fig4_speed_dist.csv``,
``fig4_widths.csv``) and ``claims.md`` / ``claims.json`` with claims (a)-(d) measured.
"""

from __future__ import annotations

import argparse
import csv
import json
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from flockenv.config import add_deprecated_aliases
from flockenv.io import check_writable_dir, json_safe, write_atomic

SCALES = ("quick", "medium", "paper")
FIGURES = ("fig3", "fig4", "all")


def default_config(scale: str) -> Path:
    """``configs/paper/<scale>.yaml``: in the working directory, else the shipped copy.

    Raises:
        ConfigError: neither exists (:func:`flockenv.config.resolve_config`).
    """
    from flockenv.config import resolve_config

    return resolve_config(f"configs/paper/{scale}.yaml")


def write_csv(path: Path, rows: list[dict[str, Any]], header: str | None = None) -> Path:
    """Write rows (dicts with the same keys) as CSV; floats with 6 significant digits.

    ``header``: a line written before the column names (e.g. a ``#`` comment).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0]) if rows else []
    with open(path, "w", newline="") as fh:
        if header is not None:
            fh.write(header + "\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


def projected_cost(spec: Any) -> dict[str, float]:
    """Particle-steps of a sweep and runs (for the printed estimate)."""
    ps = sum(p.sim.N * (p.run.steps + p.run.thermalize) for p in spec.points)
    return {"runs": len(spec.points), "particle_steps": float(ps)}


def analyse(
    store: Path,
    out: Path,
    analysis: dict[str, Any],
    figures: Sequence[str] = ("fig3", "fig4"),
    title: str = "",
) -> dict[str, Any]:
    """Tables, figures and claims from a store.

    Args:
        store: the sweep store.
        out: output directory.
        analysis: the config's ``analysis:`` section (keys ``lam``, ``gs``, ``fig4_L``,
            ``n_blocks``, ``xi_min_L``).
        figures: which figures to draw.
        title: figure super-title (parameters and scale).

    Returns:
        The claims dict (also written to ``claims.json``).
    """
    from flockenv.paper import analysis as an
    from flockenv.paper import claims as cl
    from flockenv.paper import figures as fg

    runs = an.load_store(store)
    if not runs:
        raise RuntimeError(f"store {store} holds no finished run")
    lam = float(analysis.get("lam", 0.1))
    gs = [float(g) for g in analysis.get("gs", [1e-3, 1e-2, 1e-1, 1.0])]
    n_blocks = int(analysis.get("n_blocks", 5))
    xi_min_L = int(analysis.get("xi_min_L", 4))
    sizes = [int(x) for x in analysis.get("fig4_L", [4, 8, 12])]
    out.mkdir(parents=True, exist_ok=True)
    xi_rows = an.xi_table(runs, n_blocks)
    speed_rows = an.speed_table(runs, n_blocks)
    dens_rows, width_rows = an.single_speed_table(
        runs, [("linear", min(gs)), ("marginal", lam)], sizes
    )
    # Claim (a) is judged against the massless reference (linear g = 1e-3) run for run.
    ratio_rows = an.xi_ratio_table(runs, ("marginal", lam), ("linear", 1e-3), n_blocks, xi_min_L)
    sim0 = runs[0].sim
    T, v0 = float(sim0["T"]), float(sim0["v0"])
    written = []
    if "fig3" in figures:
        ps_rows = an.marginal_ps_table(runs, lam)
        time_rows = an.xi_time_table(runs, window=float(analysis.get("time_window", 25.0)))
        written += [
            write_csv(out / "fig3_xi.csv", xi_rows),
            write_csv(out / "fig3_speed.csv", speed_rows),
            write_csv(out / "fig3_marginal_ps.csv", ps_rows),
            write_csv(out / "fig3_xi_time.csv", time_rows),
            write_csv(out / "fig3_xi_ratio.csv", ratio_rows),
            fg.fig3(
                xi_rows,
                speed_rows,
                ps_rows,
                time_rows,
                gs=gs,
                lam=lam,
                T=T,
                v0=v0,
                xi_min_L=xi_min_L,
                title=title,
                path=out / "fig3.png",
            ),
        ]
    if "fig4" in figures:
        written += [
            write_csv(out / "fig4_speed_dist.csv", dens_rows),
            write_csv(out / "fig4_widths.csv", width_rows),
            fg.fig4(dens_rows, width_rows, sizes=sizes, title=title, path=out / "fig4.png"),
        ]
    claims = cl.evaluate_claims(
        xi_rows,
        speed_rows,
        width_rows,
        lam=lam,
        g_small=min(gs),
        g_large=max(gs),
        xi_min_L=xi_min_L,
        ratio_rows=ratio_rows,
    )
    write_atomic(out / "claims.json", json.dumps(json_safe(claims), indent=1))
    (out / "claims.md").write_text(cl.claims_markdown(claims, f"Claims measured: {title}"))
    for p in written:
        print(f"wrote {p}")
    return claims


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv reproduce`` (deprecated spellings: :mod:`flockenv.config`)."""
    p = argparse.ArgumentParser(
        prog="flockenv reproduce",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("figure", choices=FIGURES)
    p.add_argument("--scale", choices=SCALES, default="quick")
    p.add_argument("--config", help="sweep YAML (default configs/paper/<scale>.yaml)")
    p.add_argument("--store", help="store directory (overrides the config's store:)")
    p.add_argument("--out", help="output directory (default <store>/figures)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--address", help="Ray cluster address (ray backend)")
    p.add_argument("--threads", type=int, default=1, help="numba threads per run (per worker)")
    p.add_argument(
        "--no-run", action="store_true", help="analyse the store as it is (no run is started)"
    )
    p.add_argument("--quiet", action="store_true")
    add_deprecated_aliases(p)  # --output, --threads-per-worker
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``flockenv reproduce``.

    Returns:
        0 on success, 1 if runs failed (or none finished), 2 on bad input: a bad config,
        an output folder or store that cannot be written (checked before the sweep
        runs), or ``--no-run`` on a store without a finished run.
    """
    args = build_parser().parse_args(argv)

    from flockenv.config import ConfigError, resolve_config
    from flockenv.sweep import load_sweep, run_sweep
    from flockenv.sweep.store import Store

    try:
        cfg = resolve_config(args.config) if args.config else default_config(args.scale)
        spec = load_sweep(cfg, store=args.store)
        out = Path(args.out) if args.out else spec.store / "figures"
        # Before any run: where the results and the figures go.
        if not args.no_run:
            check_writable_dir(spec.store, "the sweep store (store: / --store)")
        check_writable_dir(out, "--out (figures, tables and claims)")
    except (ConfigError, OSError) as exc:
        print(f"flockenv reproduce: configuration error: {exc}", file=sys.stderr)
        return 2
    if args.no_run and not Store(spec.store).entries():
        print(
            f"flockenv reproduce: store {spec.store} holds no finished run; drop --no-run "
            "to run the sweep first",
            file=sys.stderr,
        )
        return 2
    cost = projected_cost(spec)
    print(
        f"{spec.name}: {cost['runs']} runs, {cost['particle_steps']:.3g} particle-steps "
        f"(store {spec.store})"
    )
    rc = 0
    if not args.no_run:
        t0 = time.time()
        report = run_sweep(
            spec,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            threads_per_worker=args.threads,
            progress=not args.quiet,
            handle_signals=True,
        )
        if report.stopped:
            name = signal.Signals(report.stopped_by).name
            print(
                f"flockenv reproduce: stopped by {name}; {report.ran} runs finished; rerun the "
                "same command to resume",
                file=sys.stderr,
            )
            return 130
        print(
            f"sweep: {report.ran} ran, {report.skipped + report.reindexed} already done, "
            f"{len(report.failed or {})} failed, {time.time() - t0:.1f} s"
        )
        rc = 0 if report.ok else 1
    sim0 = spec.points[0].sim
    title = (
        f"{spec.name} ({cfg.name}): J={sim0.J:g}, v0={sim0.v0:g}, "
        f"T={sim0.T:g} (T/v0²={sim0.T / sim0.v0**2:g}), r_c={sim0.r_c:g}, "
        f"marginal λ={spec.analysis.get('lam', 0.1):g}"
    )
    figures = ("fig3", "fig4") if args.figure == "all" else (args.figure,)
    if not Store(spec.store).entries():  # every run failed: nothing to analyse
        print(f"flockenv reproduce: store {spec.store} holds no finished run", file=sys.stderr)
        return 1
    claims = analyse(spec.store, out, spec.analysis, figures, title)
    print((out / "claims.md").read_text())
    return rc if claims else 1


if __name__ == "__main__":
    raise SystemExit(main())
