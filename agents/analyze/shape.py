r"""The shape of a controller's force law: probe ``f(v)``, fit, classify (no flock runs).

Part of ``flockenv analyze`` (:mod:`agents.analyze`); :func:`analyze_shape` computes
the JSON object of one controller except its ``evaluation``
(:mod:`agents.analyze.report` lists the keys).

Definitions
-----------
Speeds are in units of the controller's nominal reference speed ``v0`` (the env's
``v0``, default 1); ``x = (v - v0) / v0``, ``u = v / v0``; forces in the units of the
paper's ``F_sc`` (speed per time). The probed bird has ``v0_i = v0``
(``ref_speed = 1``).

**Probe.** ``f`` is evaluated on ``probe.points`` (201) speeds ``u`` evenly spaced in
``[probe.u_min, probe.u_max] = [0.5, 1.5]``. A controller that reads only the two
mandatory columns (baselines, laws: ``features = None``) gets ``obs = [u, 1]``. A PPO
policy gets its own observation layout (``LoadedPolicy.features``, in order) with
column 0 set to ``u``, ``ref_speed = 1`` and every other column at its **typical
in-flock value**: the per-column median of the observations of all birds over a
short warm-started episode of that controller on its own env (``typical`` section:
an ``L^3`` flock warm-started from the evaluation env's marginal snapshot, ``steps``
env steps of which the first ``burn_in`` are not recorded: one
:func:`flockenv.rollout.run_episode` with :class:`~flockenv.rollout.ObservationQuantiles`).
One feature is tied to the probed speed instead of being held
(``probe.couple_speed_diff``, default true): ``speed_diff = u - n`` with ``n`` the
typical neighbour speed (the median of ``nbr_speed``, or of ``speed - speed_diff`` if
``nbr_speed`` is not observed), because ``speed_diff = speed - nbr_speed`` by
definition -- the probe is then "one bird faster or slower than typical neighbours",
not an impossible observation.

**Feature sensitivity.** For every observed column other than ``speed`` the column
is swept over 11 values spanning its observed 5-95 % range at ``u = 1 - Delta`` and
``u = 1 + Delta`` (``Delta = probe.delta = 0.2``), the rest as in the probe; reported
is ``max |f(sweep) - f(probe)| / R`` (``R`` below): 0 means ``f`` ignores the feature,
1 means the feature moves ``f`` as much as a ``0.2 v0`` speed error does.

**Fits.** Least squares of ``f(x)`` over the probe with three families:

===============  ===========================================  ==============================
model            form                                         meaning
===============  ===========================================  ==============================
``linear``       ``a0 + a1 x``                                eq. (4): ``a1 = -2 g v0``
``quartic``      ``a0 + a1 x + a2 x^2 + a3 x^3``              ``p = 2`` O(n) potential family
                                                              (slope plus curvature); the
                                                              exact quartic law
                                                              ``-g v0 (2x + 3x^2 + x^3)``
``marginal``     ``a0 + a3 x^3 + a4 x^4 + a5 x^5``            zero slope and curvature at
                                                              ``v0``: restoring force starts
                                                              at third order
===============  ===========================================  ==============================

The marginal family keeps the quartic family's four parameters, so the comparison
rests on the fit alone: the exact marginal law
``f = -8 lam v0 (1 + x) x^3 (2 + x)^3 = -8 lam v0 (8x^3 + 20x^4 + 18x^5 + 7x^6 + x^7)``
is fitted to a relative RMS residual of 0.2 % (its ``x^6, x^7`` tail) against 4 % for the
quartic family; the exact linear and quartic laws are fitted exactly by their own
families, and the parsimony penalty then picks the smallest exact family. Each fit is
scored by the Gaussian likelihood of its residuals with the ML variance floored,
``sigma^2 = max(RSS / n, sigma_floor^2)``, ``sigma_floor = probe.noise_floor * max|f|``
(``1e-6``, and at least ``1e-15``): an exact fit then has a finite likelihood (without
the floor it is ``+inf`` and every exact family ties), ``-2 ln L = n ln(2 pi sigma^2) +
RSS / sigma^2``, ``AIC = 2k - 2 ln L``, ``BIC = k ln n - 2 ln L`` with ``k`` = the
coefficients plus ``sigma``. Weights are ``exp(-Delta_m / 2)`` normalised over the three
models. ``best_model`` is the lowest BIC (``best_model_aic``: lowest AIC).

**Shape numbers** (``Delta = probe.delta v0``):

* ``f_at_v0``: ``f(v0)`` (bias; a trained policy need not hold ``v0`` exactly);
* ``slope_at_v0``: ``df/dv`` at ``v0`` (1/time; ``-2 g`` for the linear law), the
  five-point central difference with step ``probe.slope_h v0`` (exact for polynomials
  up to degree 4; evaluated off the probe grid);
* ``cubic_coefficient``: the ``x^3`` coefficient of a degree-5 least-squares polynomial
  in ``x`` over the probe (force units; ``-64 lam v0`` to leading order for the
  marginal law, ``-6.363`` instead of ``-6.4`` at ``lam = 0.1`` from its truncated
  ``x^6, x^7`` tail; ``-g v0`` for the quartic law; 0 for the linear law);
* ``restoring_force``: ``R = (f(v0 - Delta) - f(v0 + Delta)) / 2`` and ``restoring`` =
  ``R > 0``;
* ``asymmetry``: ``(|f(v0+Delta)| - |f(v0-Delta)|) / (|f(v0+Delta)| + |f(v0-Delta)|)``:
  0 for the linear law; > 0 when accelerating fluctuations are pushed back harder than
  decelerating ones, as for the marginal law (paper, *Biological significance*: 0.465
  at ``Delta = 0.2``; 0.294 for the quartic law);
* ``marginality_index``: ``M = clip(1 - |slope_at_v0| Delta / R, 0, 1)``, the share of
  the restoring force at ``|v - v0| = Delta`` not explained by the slope at ``v0``:
  0 for the linear law, 1 for the marginal law, ``Delta^2 / (2 + Delta^2) = 0.0196`` for
  the quartic law; ``null`` when ``R <= 0`` (not restoring);
* equivalent parameters, least squares over ``|x| <= probe.delta``: ``g_equivalent``
  (``f ~ 2 g (v0 - v)``) and ``lam_equivalent`` (``f ~ 8 lam v (v0^2 - v^2)^3 / v0^6``),
  with the relative RMS residual of each (``*_rel_rms``: 0 = exactly that law's shape),
  and ``g_slope = -slope_at_v0 / 2``.

Example:
    >>> from agents.analyze.config import AnalyzeConfig
    >>> from agents.policies import load_policy
    >>> res = analyze_shape(load_policy("baseline:linear:g=0.01"), AnalyzeConfig())
    >>> res["best_model"], round(res["slope_at_v0"], 6), round(res["marginality_index"], 6)
    ('linear', -0.02, 0.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from agents.analyze.config import AnalyzeConfig, ProbeSpec, load, policy_env
from agents.policies import LoadedPolicy
from flockenv.env.config import FlockEnvConfig
from flockenv.rollout import ObservationQuantiles, run_episode

#: Polynomial families compared by AIC/BIC: powers of ``x = (v - v0) / v0``.
MODELS: dict[str, tuple[int, ...]] = {
    "linear": (0, 1),
    "quartic": (0, 1, 2, 3),
    "marginal": (0, 3, 4, 5),
}

#: Quantile levels of the typical observations: ``q05``, ``median``, ``q95``.
TYPICAL_QUANTILES = (0.05, 0.5, 0.95)


# ---------------------------------------------------------------------- the probe
def _columns(policy: LoadedPolicy) -> tuple[str, ...]:
    """Observation columns the policy reads."""
    if policy.features is not None:
        return ("speed", "ref_speed", *policy.features)
    if policy.kind == "ppo":
        k = int(np.prod(policy.policy.model.observation_space.shape))
        if k != 2:
            raise ValueError(
                f"{policy.spec!r}: the PPO model observes {k} columns but no run.json names "
                "its features; cannot build probe observations"
            )
    return ("speed", "ref_speed")


def typical_env_config(policy: LoadedPolicy, cfg: AnalyzeConfig) -> FlockEnvConfig:
    """The env of the typical-value episode: the controller's env on an ``L^3`` flock.

    ``cfg.typical`` sets the cube side, the episode length (``max_cycles = steps``) and
    the snapshot seed; the rest is :func:`~agents.analyze.config.policy_env`.
    """
    t = cfg.typical
    env_kw = {
        **policy_env(cfg, policy),
        "L": int(t.L),
        "box": None,
        "max_cycles": int(t.steps),
        "warm_start_seed": int(t.seed),
        "snapshot_dir": cfg.cache_dir,
    }
    return FlockEnvConfig.from_dict(env_kw)


def typical_observations(
    policy: LoadedPolicy, cfg: AnalyzeConfig
) -> dict[str, dict[str, float]] | None:
    """Per-column median and 5/95 % quantiles of the observations in a short episode.

    One :func:`flockenv.rollout.run_episode` of ``cfg.typical.steps`` env steps on
    :func:`typical_env_config` (reset seed ``cfg.typical.seed``), with
    :class:`~flockenv.rollout.ObservationQuantiles`: the observations of all birds
    returned by steps ``k >= cfg.typical.burn_in`` (0-based) are recorded.

    Returns:
        ``{column: {"median", "q05", "q95"}}``; ``None`` for controllers that read only
        ``speed`` and ``ref_speed``.

    Raises:
        RuntimeError: the episode terminated before the burn-in ended.
    """
    cols = _columns(policy)
    if len(cols) == 2:
        return None
    from flockenv.env.flock import FlockParallelEnv

    t = cfg.typical
    env = FlockParallelEnv(typical_env_config(policy, cfg))
    try:
        rec = run_episode(
            policy,
            env,
            seed=int(t.seed),
            accumulators=[ObservationQuantiles(int(t.burn_in), TYPICAL_QUANTILES)],
        )
    finally:
        env.close()
    if rec["obs_quantiles"] is None:
        raise RuntimeError(f"{policy.spec!r}: the typical-value episode ended before recording")
    q05, q50, q95 = rec["obs_quantiles"]
    return {
        c: {"median": float(q50[j]), "q05": float(q05[j]), "q95": float(q95[j])}
        for j, c in enumerate(cols)
    }


def _template(cols: Sequence[str], typical: Mapping[str, Mapping[str, float]] | None) -> np.ndarray:
    row = np.ones(len(cols))
    if typical is not None:
        for j, c in enumerate(cols):
            row[j] = typical[c]["median"]
    row[1] = 1.0  # ref_speed: the probed bird has v0_i = v0
    return row


def _nbr_typical(cols: Sequence[str], typical: Mapping[str, Mapping[str, float]] | None) -> float:
    if typical is None:
        return 1.0
    if "nbr_speed" in cols:
        return typical["nbr_speed"]["median"]
    if "speed_diff" in cols:
        return typical["speed"]["median"] - typical["speed_diff"]["median"]
    return 1.0


def probe_observations(
    u: np.ndarray,
    cols: Sequence[str],
    typical: Mapping[str, Mapping[str, float]] | None,
    couple_speed_diff: bool = True,
) -> np.ndarray:
    """Probe observations ``(len(u), len(cols))``: ``speed = u``, the rest typical.

    Args:
        u: probed speeds ``v / v0``.
        cols: observation columns (``speed, ref_speed, features...``).
        typical: :func:`typical_observations` output (``None``: speed-only layout).
        couple_speed_diff: ``speed_diff = u - typical neighbour speed``.
    """
    u = np.asarray(u, dtype=np.float64).ravel()
    obs = np.tile(_template(cols, typical), (len(u), 1))
    obs[:, 0] = u
    if couple_speed_diff and "speed_diff" in cols:
        obs[:, list(cols).index("speed_diff")] = u - _nbr_typical(cols, typical)
    return obs


def _forces(policy: LoadedPolicy, obs: np.ndarray) -> np.ndarray:
    f = np.asarray(policy(obs), dtype=np.float64).reshape(len(obs))
    if not np.all(np.isfinite(f)):
        raise ValueError(f"{policy.spec!r}: the controller returned non-finite forces")
    return f


def feature_sensitivity(
    policy: LoadedPolicy,
    cols: Sequence[str],
    typical: Mapping[str, Mapping[str, float]] | None,
    probe: ProbeSpec,
    restoring: float,
) -> dict[str, float | None]:
    """``{feature: max |f(sweep) - f(probe)| / R}`` over the 5-95 % range (module docstring)."""
    if typical is None:
        return {}
    out: dict[str, float | None] = {}
    u = np.array([1.0 - probe.delta, 1.0 + probe.delta])
    base = probe_observations(u, cols, typical, probe.couple_speed_diff)
    f0 = _forces(policy, base)
    nbr = list(cols).index("nbr_speed") if "nbr_speed" in cols else None
    sd = list(cols).index("speed_diff") if "speed_diff" in cols else None
    for j, c in enumerate(cols):
        if c == "speed":
            continue
        lo, hi = typical[c]["q05"], typical[c]["q95"]
        values = np.linspace(lo, hi, int(probe.sweep_points))
        obs = np.repeat(base, len(values), axis=0)
        obs[:, j] = np.tile(values, len(u))
        if j == nbr and sd is not None and probe.couple_speed_diff:
            obs[:, sd] = obs[:, 0] - obs[:, j]  # speed_diff follows the neighbours
        df = np.abs(_forces(policy, obs) - np.repeat(f0, len(values)))
        out[c] = float(df.max() / restoring) if restoring > 0 else None
    return out


# --------------------------------------------------------------------------- fits
def fit_family(
    x: np.ndarray, f: np.ndarray, powers: Sequence[int], sigma_floor: float
) -> dict[str, Any]:
    """Least-squares fit of ``sum_k a_k x^k`` (``k`` in ``powers``) and its AIC/BIC.

    Returns:
        ``{"coef": {"a<k>": ..}, "rss", "rel_rms", "aic", "bic"}`` (module docstring).
    """
    x = np.asarray(x, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    n = len(x)
    design = np.stack([x**p for p in powers], axis=1)
    coef = np.linalg.lstsq(design, f, rcond=None)[0]
    resid = f - design @ coef
    rss = float(resid @ resid)
    var = max(rss / n, sigma_floor**2)
    m2loglik = n * math.log(2.0 * math.pi * var) + rss / var
    k = len(powers) + 1  # the coefficients and sigma
    scale = float(np.abs(f).max())
    return {
        "coef": {f"a{p}": float(c) for p, c in zip(powers, coef, strict=True)},
        "rss": rss,
        "rel_rms": math.sqrt(rss / n) / scale if scale > 0 else 0.0,
        "aic": 2.0 * k + m2loglik,
        "bic": k * math.log(n) + m2loglik,
    }


def _weights(scores: Mapping[str, float]) -> dict[str, float]:
    best = min(scores.values())
    w = {m: math.exp(-(s - best) / 2.0) for m, s in scores.items()}
    tot = sum(w.values())
    return {m: v / tot for m, v in w.items()}


def marginal_shape(u: np.ndarray, v0: float = 1.0) -> np.ndarray:
    """The marginal law at ``lam = 1``: ``8 v (v0^2 - v^2)^3 / v0^6`` with ``v = u v0``."""
    u = np.asarray(u, dtype=np.float64)
    return 8.0 * v0 * u * (1.0 - u * u) ** 3


def analyze_shape(
    policy: LoadedPolicy,
    cfg: AnalyzeConfig,
    typical: Mapping[str, Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """Probe, fits and shape numbers of one controller (no evaluation).

    Args:
        policy: the controller.
        cfg: the analysis config (``probe`` section; ``v0`` from ``env``).
        typical: typical in-flock observations (:func:`typical_observations`);
            required for controllers that observe more than the speed columns.

    Returns:
        The controller's JSON object without ``evaluation`` (keys:
        :mod:`agents.analyze.report`).
    """
    p = cfg.probe
    v0 = cfg.v0
    cols = _columns(policy)
    if len(cols) > 2 and typical is None:
        raise ValueError(
            f"{policy.spec!r}: observes {list(cols[2:])}; typical values are needed "
            "(typical_observations)"
        )

    def force_at(u: np.ndarray) -> np.ndarray:
        return _forces(policy, probe_observations(u, cols, typical, p.couple_speed_diff))

    u = np.linspace(p.u_min, p.u_max, int(p.points))
    f = force_at(u)
    x = u - 1.0
    h, d = p.slope_h, p.delta
    fm2, fm1, fp1, fp2, f_lo, f_v0, f_hi = force_at(
        np.array([1 - 2 * h, 1 - h, 1 + h, 1 + 2 * h, 1 - d, 1.0, 1 + d])
    )
    slope = (fm2 - 8.0 * fm1 + 8.0 * fp1 - fp2) / (12.0 * h * v0)
    restoring = 0.5 * (f_lo - f_hi)
    denom = abs(f_hi) + abs(f_lo)
    asym = (abs(f_hi) - abs(f_lo)) / denom if denom > 0 else 0.0
    is_restoring = bool(restoring > 0)
    m_index = (
        float(np.clip(1.0 - abs(slope) * d * v0 / restoring, 0.0, 1.0)) if is_restoring else None
    )

    sigma_floor = max(p.noise_floor * float(np.abs(f).max()), 1e-15)
    fits = {name: fit_family(x, f, powers, sigma_floor) for name, powers in MODELS.items()}
    poly5 = fit_family(x, f, range(6), sigma_floor)
    aic = {m: r.pop("aic") for m, r in fits.items()}
    bic = {m: r.pop("bic") for m, r in fits.items()}
    del poly5["aic"], poly5["bic"]
    fits["poly5"] = poly5

    win = np.abs(x) <= d + 1e-12
    xw, fw = x[win], f[win]
    lin = -2.0 * v0 * xw  # f = g * lin
    g_eq = float(fw @ lin / (lin @ lin))
    mar = marginal_shape(u[win], v0)
    lam_eq = float(fw @ mar / (mar @ mar))
    scale = float(np.abs(fw).max())

    def rel_rms(r: np.ndarray) -> float:
        return float(np.sqrt(np.mean(r * r)) / scale) if scale > 0 else 0.0

    feats = feature_sensitivity(policy, cols, typical, p, restoring)
    return {
        "spec": policy.spec,
        "label": policy.label,
        "kind": policy.kind,
        "features": list(policy.features) if policy.features is not None else None,
        "env_kwargs": dict(policy.env_kwargs),
        "v0": v0,
        "probe": {
            "u": u.tolist(),
            "v": (u * v0).tolist(),
            "f": f.tolist(),
            "delta": d,
            "obs": dict(zip(cols, _template(cols, typical).tolist(), strict=True)),
        },
        "typical_obs": None if typical is None else {c: dict(v) for c, v in typical.items()},
        "feature_sensitivity": feats,
        "f_at_v0": float(f_v0),
        "slope_at_v0": float(slope),
        "cubic_coefficient": poly5["coef"]["a3"],
        "restoring_force": float(restoring),
        "restoring": is_restoring,
        "asymmetry": float(asym),
        "marginality_index": m_index,
        "g_slope": float(-slope / 2.0),
        "g_equivalent": g_eq,
        "g_fit_rel_rms": rel_rms(fw - g_eq * lin),
        "lam_equivalent": lam_eq,
        "lam_fit_rel_rms": rel_rms(fw - lam_eq * mar),
        "fit": fits,
        "aic": aic,
        "bic": bic,
        "aic_weights": _weights(aic),
        "bic_weights": _weights(bic),
        "best_model": min(bic, key=bic.get),
        "best_model_aic": min(aic, key=aic.get),
        "noise_floor": sigma_floor,
        "evaluation": None,
    }


def analyze_controller(
    spec: str | LoadedPolicy, cfg: AnalyzeConfig | None = None
) -> dict[str, Any]:
    """Load (if needed), find typical observations and analyse the shape of one controller."""
    cfg = cfg or AnalyzeConfig()
    policy = spec if isinstance(spec, LoadedPolicy) else load(str(spec), v0=cfg.v0)
    return analyze_shape(policy, cfg, typical_observations(policy, cfg))


__all__ = [
    "MODELS",
    "TYPICAL_QUANTILES",
    "analyze_controller",
    "analyze_shape",
    "feature_sensitivity",
    "fit_family",
    "marginal_shape",
    "probe_observations",
    "typical_env_config",
    "typical_observations",
]
