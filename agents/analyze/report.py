r"""Outputs of the controller analysis: the JSON document, the markdown report, the figures.

Part of ``flockenv analyze`` (:mod:`agents.analyze`). :func:`check_output_paths` is
called before any computation, so a bad ``--json`` / ``--plot`` / ``--out`` fails at
once; :func:`write_json` writes atomically (:func:`flockenv.io.write_atomic`), a
killed run leaves the old file or the new one.

* :func:`write_json` -- ``analysis.json`` (below);
* :func:`markdown_report` -- ``analysis.md``: the shape table and, if evaluated, one
  table per observable and size;
* :func:`plot_forces` -- ``force.png``: ``f`` vs ``v / v0`` with linear and marginal
  references, and the shapes ``f / R``;
* :func:`plot_evaluation` -- ``evaluation.png``: ``s / v0`` vs ``N``, ``xi / L`` vs
  ``L`` and the single-bird speed distribution at ``evaluation.hist_size``.

JSON
----
``analysis.json`` is ``{"format": "flockenv-analysis/1", "version", "config",
"wall_s", "controllers": [...]}`` with one object per analysed controller (valid JSON:
NaN and inf are written as ``null``):

=========================  ===============================================================
key                        value
=========================  ===============================================================
``spec``                   the SPEC string
``label``, ``kind``        :class:`~agents.policies.LoadedPolicy` label and kind
                           (``baseline``, ``law``, ``ppo``)
``features``               observed features after ``speed, ref_speed`` (``null``: none)
``env_kwargs``             env arguments the controller brings (PPO)
``v0``                     nominal reference speed of the probe
``probe``                  ``{"u": [v / v0], "v": [v], "f": [f], "delta", "obs": {column:
                           value of the probe template}}``
``typical_obs``            ``{column: {"median", "q05", "q95"}}`` over the typical-value
                           episode, ``null`` if skipped (speed-only controllers)
``feature_sensitivity``    ``{feature: max |Delta f| / R}`` (``{}`` if none observed)
``f_at_v0``                ``f(v0)``
``slope_at_v0``            ``df/dv`` at ``v0`` (1/time)
``cubic_coefficient``      ``x^3`` coefficient of the degree-5 fit (force units)
``restoring_force``        ``R``; ``restoring``: ``R > 0``
``asymmetry``              see above
``marginality_index``      ``M`` in ``[0, 1]`` (``null`` if not restoring)
``g_slope``                ``-slope_at_v0 / 2``
``g_equivalent``           least-squares linear ``g`` over ``|x| <= delta``;
                           ``g_fit_rel_rms`` its relative RMS residual
``lam_equivalent``         least-squares marginal ``lam``; ``lam_fit_rel_rms``
``fit``                    ``{model: {"coef": {"a0": ..}, "rss", "rel_rms"}}`` for
                           ``linear``, ``quartic``, ``marginal`` and ``poly5`` (degree 5)
``aic``, ``bic``           ``{model: value}``; ``aic_weights``, ``bic_weights``
``best_model``             lowest BIC; ``best_model_aic``: lowest AIC
``noise_floor``            ``sigma_floor`` (force units)
``evaluation``             ``null`` with ``--no-eval``, else ``{"env", "protocol",
                           "speed_bins", "results": [{"label", "spec", "role"
                           ("subject"/"baseline"), "sizes": [row, ...]}]}``; a row has
                           ``size, N, L, seeds, steps, s_over_v0, s_over_v0_sd, s_std,
                           xi_over_L, xi_over_L_sd, polarization, reward, reward_sd,
                           drift_penalty, speed_mean, speed_std, speed_hist, s_eq7,
                           terminated``
=========================  ===============================================================
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.analyze.config import AnalyzeConfig
from agents.analyze.shape import marginal_shape
from flockenv.config import ConfigError
from flockenv.env.config import FlockEnvConfig
from flockenv.env.rewards import reward_formula
from flockenv.io import json_safe, save_figure, write_atomic
from flockenv.rollout import SPEED_BINS

#: The ``format`` tag of ``analysis.json``.
FORMAT = "flockenv-analysis/1"


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    x = float(x)
    if not math.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    if abs(x) < 10 ** (-digits + 1) or abs(x) >= 1e4:
        return f"{x:.2e}"
    return f"{x:.{digits}f}"


def markdown_report(results: Sequence[Mapping[str, Any]], cfg: AnalyzeConfig, wall: float) -> str:
    """The markdown report: the shape table and, if evaluated, the evaluation tables."""
    d = cfg.probe.delta
    lines = [
        "# Speed-controller analysis",
        "",
        f"Force probed over v/v0 in [{cfg.probe.u_min:g}, {cfg.probe.u_max:g}] "
        f"({cfg.probe.points} points); Delta = {d:g} v0; fits in x = (v - v0)/v0: linear "
        "a0+a1x, quartic a0+a1x+a2x²+a3x³, marginal a0+a3x³+a4x⁴+a5x⁵ (BIC weights). "
        "M = clip(1 - |f'(v0)| Delta / R, 0, 1): 0 linear, 1 marginal. "
        f"Wall time {wall:.0f} s.",
        "",
        "| controller | kind | best (BIC) | w_BIC | M | f'(v0) | cubic | asymmetry | R | f(v0) "
        "| g_eq | lam_eq | max feature sens. |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        sens = r["feature_sensitivity"]
        top = max(sens, key=lambda k: sens[k] or 0.0) if sens else None
        sens_txt = f"{top} {_fmt(sens[top], 3)}" if top else "-"
        flag = "" if r["restoring"] else " (not restoring)"
        lines.append(
            f"| {r['label']} | {r['kind']} | {r['best_model']} | "
            f"{_fmt(r['bic_weights'][r['best_model']], 3)} | "
            f"{_fmt(r['marginality_index'], 3)}{flag} | {_fmt(r['slope_at_v0'])} | "
            f"{_fmt(r['cubic_coefficient'])} | {_fmt(r['asymmetry'], 3)} | "
            f"{_fmt(r['restoring_force'])} | {_fmt(r['f_at_v0'])} | {_fmt(r['g_equivalent'])} | "
            f"{_fmt(r['lam_equivalent'])} | {sens_txt} |"
        )
    evals = []
    for r in results:
        ev = r.get("evaluation")
        if ev is not None and ev not in evals:
            evals.append(ev)
    for k, ev in enumerate(evals):
        pr = ev["protocol"]
        env = FlockEnvConfig.from_dict({kk: v for kk, v in ev["env"].items()})
        ws = pr["warm_start"]
        lines += [
            "",
            f"## Evaluation{f' (physics {k + 1})' if len(evals) > 1 else ''}",
            "",
            f"T = {env.T:g}, J = {env.J:g}, dt = {env.dt:g}, substeps = {env.substeps}, "
            f"a_max = {env.a_max:g}; warm start {_warm_text(ws)} shared by all controllers, "
            f"burn-in {pr['burn_in_time']:g} t.u. discarded, {pr['measure_time']:g} t.u. measured; "
            f"seeds {pr['seeds']}. Reward: {reward_formula(env)} per step.",
        ]
        sizes = pr["sizes"]
        for key, title in (
            ("s_over_v0", "s/v0 (eq. 7 for linear in brackets)"),
            ("xi_over_L", "xi/L"),
            ("speed_std", "single-bird speed std (units of v0_i)"),
            ("polarization", "polarization Phi"),
            ("reward", "mean reward"),
        ):
            lines += [
                "",
                f"### {title}",
                "",
                "| controller | " + " | ".join(sizes) + " |",
                "|---|" + "---:|" * len(sizes),
            ]
            for res in ev["results"]:
                cells = {row["size"]: row for row in res["sizes"]}
                txt = []
                for z in sizes:
                    row = cells.get(z)
                    if row is None:
                        txt.append("")
                        continue
                    cell = _fmt(row[key])
                    if key == "s_over_v0" and row.get("s_eq7") is not None:
                        cell += f" ({row['s_eq7']:.4f})"
                    if row["terminated"]:
                        cell += " unstable"
                    txt.append(cell)
                star = " **(analysed)**" if res["role"] == "subject" else ""
                lines.append(f"| {res['label']}{star} | " + " | ".join(txt) + " |")
    lines.append("")
    return "\n".join(lines)


def _warm_text(ws: Mapping[str, Any]) -> str:
    law = ws.get("warm_start", "none")
    if law == "none":
        return "none (lattice)"
    par = {"marginal": f" lam={ws.get('warm_start_lam'):g}", "zero": ""}.get(
        law, f" g={ws.get('warm_start_g'):g}"
    )
    return f"{law}{par} for {ws.get('warm_start_time'):g} t.u."


def _style(spec: str) -> str:
    if spec.startswith("baseline:linear"):
        return "--"
    if spec.startswith("baseline:marginal"):
        return ":"
    if spec.startswith("baseline:"):
        return "-."
    return "-"


def plot_forces(results: Sequence[Mapping[str, Any]], cfg: AnalyzeConfig, path: Path) -> Path:
    """Two panels: ``f`` vs ``v / v0`` with linear and marginal references; ``f / R`` shapes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v0, d = cfg.v0, cfg.probe.delta
    u = np.linspace(cfg.probe.u_min, cfg.probe.u_max, int(cfg.probe.points))
    g_ref = cfg.plot.linear_g
    if g_ref is None:
        r0 = results[0]["restoring_force"] if results else 0.0
        g_ref = r0 / (2.0 * d * v0) if r0 and r0 > 0 else 0.01
    lam_ref = cfg.plot.marginal_lam
    f_lin = 2.0 * g_ref * v0 * (1.0 - u)
    f_mar = lam_ref * marginal_shape(u, v0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    ax, ax2 = axes
    for i, r in enumerate(results):
        m = r["marginality_index"]
        lab = f"{r['label']} (M={m:.2f}, {r['best_model']})" if m is not None else r["label"]
        fu = np.asarray(r["probe"]["f"], dtype=float)
        # One colour per controller in both panels: a law that is not restoring has no
        # shape curve, and the colour cycle would otherwise shift in the second panel.
        col = f"C{i % 10}"
        ax.plot(r["probe"]["u"], fu, "-", lw=1.8, color=col, label=lab)
        if r["restoring"]:
            ax2.plot(
                r["probe"]["u"], fu / r["restoring_force"], "-", lw=1.8, color=col, label=r["label"]
            )
    ax.plot(u, f_lin, "k--", lw=1, label=f"linear g={g_ref:.3g}")
    ax.plot(u, f_mar, "k:", lw=1.3, label=f"marginal lam={lam_ref:g}")
    r_lin, r_mar = 2.0 * d * v0, 0.5 * (marginal_shape(1 - d, v0) - marginal_shape(1 + d, v0))
    ax2.plot(u, (1.0 - u) * v0 * 2.0 / r_lin, "k--", lw=1, label="linear")
    ax2.plot(u, marginal_shape(u, v0) / r_mar, "k:", lw=1.3, label="marginal")
    fs = np.concatenate([np.asarray(r["probe"]["f"], dtype=float) for r in results] + [f_lin])
    lim = 1.15 * float(np.abs(fs).max()) or 1.0
    ax.set_ylim(-lim, lim)
    ax2.set_ylim(-6, 6)
    for a, title in (
        (ax, "speed-control force"),
        (ax2, f"shape: f / R (R = restoring at ±{d:g} v0)"),
    ):
        a.axhline(0, color="0.6", lw=0.6)
        a.axvline(1, color="0.6", lw=0.6)
        for s in (1 - d, 1 + d):
            a.axvline(s, color="0.85", lw=0.6)
        a.set_xlabel("v / v0")
        a.set_title(title, fontsize=10)
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    ax.set_ylabel("f (force along v)")
    ax2.set_ylabel("f / R")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_evaluation(
    results: Sequence[Mapping[str, Any]], cfg: AnalyzeConfig, path: Path
) -> Path | None:
    """Three panels: ``s / v0`` vs ``N``, ``xi / L`` vs ``L``, ``P(|v_i| / v0_i)`` at one size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = []
    for r in results:
        ev = r.get("evaluation")
        if ev is not None and ev not in evals:
            evals.append(ev)
    if not evals:
        return None
    hist_label = cfg.evaluation.hist_label
    bins = np.asarray(SPEED_BINS)
    centres, width = 0.5 * (bins[1:] + bins[:-1]), bins[1] - bins[0]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    all_x: set[int] = set()
    for k, ev in enumerate(evals):
        tag = f" [phys {k + 1}]" if len(evals) > 1 else ""
        for res in ev["results"]:
            tag_res = tag if (res["role"] == "subject" or k > 0) else ""
            rows = res["sizes"]
            if not rows:
                continue
            style = _style(res["spec"])
            lw = 2.0 if res["role"] == "subject" else 1.2
            lab = res["label"] + tag_res
            # Cubes joined by a line; elongated boxes as open markers of the same colour.
            cubes = [r for r in rows if "x" not in r["size"]]
            boxes = [r for r in rows if "x" in r["size"]]
            color = None
            for ax, xkey, ykey, mk in (
                (axes[0], "N", "s_over_v0", "o"),
                (axes[1], "L", "xi_over_L", "s"),
            ):
                cs = sorted(cubes, key=lambda r, xk=xkey: r[xk])
                h = ax.errorbar(
                    [r[xkey] for r in cs],
                    [r[ykey] for r in cs],
                    yerr=[r[ykey + "_sd"] for r in cs],
                    fmt=style + mk,
                    ms=4,
                    lw=lw,
                    capsize=2,
                    color=color,
                    label=lab,
                )
                color = h.lines[0].get_color()
                if boxes:
                    ax.errorbar(
                        [r[xkey] for r in boxes],
                        [r[ykey] for r in boxes],
                        yerr=[r[ykey + "_sd"] for r in boxes],
                        fmt="D",
                        mfc="none",
                        ms=6,
                        capsize=2,
                        color=color,
                    )
                all_x.update(r[xkey] for r in rows if xkey == "N")
            row = next((r for r in rows if r["size"] == hist_label), None)
            if row is not None:
                h = np.asarray(row["speed_hist"], dtype=float)
                if h.sum() > 0:
                    axes[2].plot(
                        centres, h / (h.sum() * width), style, lw=lw, color=color, label=lab
                    )
    axes[0].set(xscale="log", xlabel="N", ylabel="s / v0", title="group speed")
    ticks = sorted(all_x)
    axes[0].set_xticks(ticks, [str(int(t)) for t in ticks])
    axes[0].minorticks_off()
    axes[1].set(xlabel="L (longest side)", ylabel="xi / L", title="speed correlation length")
    if any("x" in r["size"] for ev in evals for res in ev["results"] for r in res["sizes"]):
        axes[1].plot([], [], "kD", mfc="none", label="elongated box")
        axes[1].legend(fontsize=7)
    axes[2].set(
        xlabel="|v_i| / v0_i", ylabel="P", title=f"single-bird speed, {hist_label}", xlim=(0.7, 1.4)
    )
    for a in axes:
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def write_json(
    results: Sequence[Mapping[str, Any]], cfg: AnalyzeConfig, path: Path, wall: float
) -> Path:
    """Write the analysis JSON atomically (strict: NaN and inf become ``null``)."""
    from flockenv.provenance import __version__

    doc = {
        "format": FORMAT,
        "version": __version__,
        "config": cfg.to_dict(),
        "wall_s": wall,
        "controllers": list(results),
    }
    text = json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n"
    return write_atomic(path, text)


def _check_parents(what: str, path: Path) -> None:
    for parent in path.parents:  # the nearest existing ancestor must be a writable folder
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(f"{what} {str(path)!r}: {str(parent)!r} is not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError(f"{what} {str(path)!r}: {str(parent)!r} is not writable")
            return


def check_output_paths(files: Mapping[str, str | Path], folder: str | Path | None = None) -> None:
    """Fail before the analysis on output paths that cannot be written.

    Args:
        files: ``{what: path}`` of the files to write (``what`` names the file in the
            message, e.g. ``"JSON output"``).
        folder: the output folder, created if missing.

    Raises:
        ConfigError: a file path is an existing directory, the folder is an existing
            file, or the nearest existing parent of a path is a file or not writable
            (the message names the path).
    """
    if folder is not None:
        folder = Path(folder)
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"output folder {str(folder)!r} exists and is not a directory")
        if not folder.exists():
            _check_parents("output folder", folder)
    for what, path in files.items():
        path = Path(path)
        if path.is_dir():
            raise ConfigError(f"{what} {str(path)!r} is a directory: give a file path")
        _check_parents(what, path)


__all__ = [
    "FORMAT",
    "check_output_paths",
    "markdown_report",
    "plot_evaluation",
    "plot_forces",
    "write_json",
]
