r"""Is a speed controller marginal? Shape of its force law and its flock on the paper's axes.

``flockenv analyze SPEC [SPEC ...]`` (or ``python -m agents.analyze``) takes any
controller that :func:`agents.policies.load_policy` reads -- a PPO run directory or
``model.zip``, a searched law ``.json`` (:mod:`agents.laws`) or a baseline by name
(``baseline:linear:g=0.01``, ``baseline:marginal:lam=0.1``, ``baseline:quartic:g=0.1``,
``baseline:zero``) -- and measures

1. the **force law** ``f(v)`` it applies along a bird's velocity, probed over
   ``v in [0.5, 1.5] v0`` with the other observation features at their typical in-flock
   values, and how much ``f`` depends on those other features;
2. its **shape**: which of three polynomial families (linear, quartic, marginal)
   describes ``f`` best (AIC/BIC), its slope at ``v0``, its cubic coefficient, its
   asymmetry and a **marginality index** in ``[0, 1]``;
3. (unless ``--no-eval``) the flock it produces, next to baselines run on the same
   env: the group speed ``s / v0`` vs ``N``, the correlation length ``xi / L`` vs ``L``
   and the single-bird speed distribution, at flock sizes not used in training.

CLI
---
::

    python -m agents.analyze SPEC [SPEC ...] [--config YAML] [key=value ...]
                             [--json PATH] [--plot PATH] [--out DIR] [--no-eval] [--quiet]

``--config`` defaults to ``configs/analyze/default.yaml``; ``key=value`` overrides are
dotted for sections (``workers=1``, ``evaluation.seeds=[0]``, ``env.T=0.02``,
``probe.points=401``). ``--out`` (default: the config's ``output``, ``runs/analyze``)
receives ``analysis.json``, ``analysis.md``, ``force.png`` and, with the evaluation,
``evaluation.png``; ``--json`` / ``--plot`` put the JSON / force figure elsewhere. The
markdown report is printed. Exit status 0; 2 for a bad config or a spec that cannot be
loaded (the message names the spec).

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
env steps of which the first ``burn_in`` are not recorded). One feature is tied to
the probed speed instead of being held (``probe.couple_speed_diff``, default true):
``speed_diff = u - n`` with ``n`` the typical neighbour speed (the median of
``nbr_speed``, or of ``speed - speed_diff`` if ``nbr_speed`` is not observed), because
``speed_diff = speed - nbr_speed`` by definition -- the probe is then "one bird
faster or slower than typical neighbours", not an impossible observation.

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

Evaluation
----------
Each analysed controller runs on its env: the config's ``env`` with the controller's
``LoadedPolicy.env_kwargs`` on top (a PPO policy brings its ``features``, ``substeps``,
``a_max``, ...). The ``evaluation.baselines`` run on the same physics (identical env
minus the observation-only keys ``features``, ``speed_obs_max``, ``obs_dtype``; runs
shared between controllers with the same physics are done once). For every size of
``evaluation.sizes`` (default ``5^3, 7^3, 10^3`` and the elongated ``40x5x5``: none
of them a training size; the law search and PPO both train on ``3^3, 4^3`` and
``32x4x4``) and seed of
``evaluation.seeds``:

1. **Same start for everyone**: the env's warm start (default: the marginal law
   ``lam = 0.1`` for ``warm_start_time = 100`` time units, cached on disk), snapshot
   seed = the run's seed, so all controllers of a (size, seed) start from one state.
2. **Burn-in**: ``burn_in_time`` time units (100; ``>= 2 / (2 g)`` for ``g >= 0.01``)
   under the controller, discarded. Then ``measure_time`` (200) time units, continued
   from the burned-in state (``reset(options={"state": ...})``, the noise stream goes
   on; a policy that observes ``time`` sees its clock restart), measured with
   :func:`agents.rollout.run_episode`: episode means of the reward, ``s / v0``,
   ``Phi``, the drift penalty, ``xi / L`` (refreshes every ``corr_every`` steps) and the
   histogram of single-bird speeds ``|v_i| / v0_i`` every ``speed_every`` env steps
   (bins :data:`agents.rollout.SPEED_BINS`).

Per (controller, size) the seeds are averaged (``*_sd``: their standard deviation) and
the histograms summed; ``speed_std`` is the histogram's standard deviation with
Sheppard's correction (``- w^2 / 12``, ``w`` the bin width). For linear baselines
``s_eq7`` is the eq. (7) typical speed ``(v0 / 2)(1 + sqrt(1 + 4 T / (N g v0^2)))``
(fixed-network theory, single physics step; a guide, not a fit). Jobs run in
``workers`` spawned processes (``threads_per_worker`` numba threads each); PPO models
are loaded inside the workers (one torch thread).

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

Example:
    >>> from agents.policies import load_policy
    >>> res = analyze_shape(load_policy("baseline:linear:g=0.01"), AnalyzeConfig())
    >>> res["best_model"], round(res["slope_at_v0"], 6), round(res["marginality_index"], 6)
    ('linear', -0.02, 0.0)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.policies import LoadedPolicy, load_policy
from agents.rollout import SPEED_BINS, run_episode
from baselines.evaluate import SizeSpec
from flockenv.env.config import FlockEnvConfig
from flockenv.parallel import spawn_pool
from flockenv.sim import ConfigError
from flockenv.sim.config import (
    apply_overrides,
    dataclass_from_dict,
    load_yaml_mapping,
)

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "analyze" / "default.yaml"
FORMAT = "flockenv-analysis/1"

#: Env arguments that change only the observations, not the dynamics.
OBS_ONLY_KEYS = ("features", "speed_obs_max", "obs_dtype")

#: Polynomial families compared by AIC/BIC: powers of ``x = (v - v0) / v0``.
MODELS: dict[str, tuple[int, ...]] = {
    "linear": (0, 1),
    "quartic": (0, 1, 2, 3),
    "marginal": (0, 3, 4, 5),
}


# --------------------------------------------------------------------------- config
def _listify(v: Any) -> Any:
    return list(v) if isinstance(v, tuple) else v


@dataclass(frozen=True)
class ProbeSpec:
    """Where and how finely ``f`` is probed.

    Attributes:
        u_min: lowest probed speed (units of ``v0``).
        u_max: highest probed speed.
        points: probe points (odd keeps ``v0`` on the grid).
        delta: ``Delta / v0`` of the asymmetry, restoring force and marginality index.
        slope_h: step of the five-point derivative at ``v0`` (units of ``v0``).
        noise_floor: ``sigma_floor / max|f|`` of the fit likelihoods.
        couple_speed_diff: set ``speed_diff = u - typical neighbour speed``.
        sweep_points: values per feature in the sensitivity sweep.
    """

    u_min: float = 0.5
    u_max: float = 1.5
    points: int = 201
    delta: float = 0.2
    slope_h: float = 0.01
    noise_floor: float = 1e-6
    couple_speed_diff: bool = True
    sweep_points: int = 11

    def __post_init__(self) -> None:
        if not 0 < self.u_min < 1 < self.u_max:
            raise ConfigError(f"probe: need 0 < u_min < 1 < u_max, got {self.u_min}, {self.u_max}")
        if int(self.points) < 11:
            raise ConfigError(f"probe.points={self.points!r}: must be >= 11")
        if not 0 < self.delta < min(1 - self.u_min, self.u_max - 1) + 1e-12:
            raise ConfigError(f"probe.delta={self.delta!r}: must lie inside the probe range")
        if not 0 < self.slope_h <= 0.1:
            raise ConfigError(f"probe.slope_h={self.slope_h!r}: must be in (0, 0.1]")
        if not 0 <= self.noise_floor < 1:
            raise ConfigError(f"probe.noise_floor={self.noise_floor!r}: must be in [0, 1)")
        if int(self.sweep_points) < 2:
            raise ConfigError(f"probe.sweep_points={self.sweep_points!r}: must be >= 2")


@dataclass(frozen=True)
class TypicalSpec:
    """The short episode whose observations give the typical in-flock feature values.

    Attributes:
        L: cube side of its flock.
        steps: env steps.
        burn_in: first steps not recorded.
        seed: reset seed (and snapshot seed).
    """

    L: int = 6
    steps: int = 100
    burn_in: int = 20
    seed: int = 0

    def __post_init__(self) -> None:
        if int(self.L) < 3 or int(self.steps) < 1 or not 0 <= int(self.burn_in) < int(self.steps):
            raise ConfigError(
                f"typical: need L >= 3, steps >= 1, 0 <= burn_in < steps; got {asdict(self)}"
            )


@dataclass(frozen=True)
class EvalSpec:
    """Evaluation on the paper's axes (see the module docstring).

    Attributes:
        sizes: cube sides or boxes (:class:`baselines.evaluate.SizeSpec` forms).
        seeds: seeds (snapshot and episode), shared by all controllers.
        burn_in_time: discarded time units after the warm start.
        measure_time: measured time units.
        speed_every: env steps between single-bird speed histograms.
        baselines: baseline specs run on every controller's physics.
        hist_size: size whose speed distribution is plotted (default: the largest cube).
    """

    sizes: tuple = (5, 7, 10, (40, 5, 5))
    seeds: tuple = (100, 101)
    burn_in_time: float = 100.0
    measure_time: float = 200.0
    speed_every: int = 10
    baselines: tuple = (
        "baseline:linear:g=0.01",
        "baseline:linear:g=0.1",
        "baseline:marginal:lam=0.1",
    )
    hist_size: Any = None

    def __post_init__(self) -> None:
        if not self.sizes:
            raise ConfigError("evaluation.sizes: at least one size is needed")
        object.__setattr__(
            self,
            "sizes",
            tuple(
                v if isinstance(v, SizeSpec) else SizeSpec.parse(_listify(v)) for v in self.sizes
            ),
        )
        seeds = self.seeds
        if not seeds or any(isinstance(v, bool) or not isinstance(v, int) for v in seeds):
            raise ConfigError(f"evaluation.seeds={list(seeds)!r}: a non-empty list of integers")
        if self.burn_in_time < 0 or self.measure_time <= 0:
            raise ConfigError("evaluation: need burn_in_time >= 0 and measure_time > 0")
        if int(self.speed_every) < 1:
            raise ConfigError(f"evaluation.speed_every={self.speed_every!r}: must be >= 1")
        for spec in self.baselines:
            if not str(spec).startswith("baseline:"):
                raise ConfigError(f"evaluation.baselines: {spec!r} is not a baseline:... spec")
        if self.hist_size is not None:
            SizeSpec.parse(_listify(self.hist_size))

    @property
    def hist_label(self) -> str:
        """Size label of the plotted speed distribution."""
        if self.hist_size is not None:
            return SizeSpec.parse(_listify(self.hist_size)).label
        cubes = [s for s in self.sizes if len(set(s.box)) == 1] or list(self.sizes)
        return max(cubes, key=lambda s: s.N).label


@dataclass(frozen=True)
class PlotSpec:
    """Reference laws overlaid on the force plot.

    Attributes:
        linear_g: ``g`` of the linear reference; ``None``: the ``g`` whose restoring
            force at ``Delta`` equals that of the first analysed controller
            (``R / (2 Delta v0)``), 0.01 if that one is not restoring.
        marginal_lam: ``lam`` of the marginal reference.
    """

    linear_g: float | None = None
    marginal_lam: float = 0.1


@dataclass(frozen=True)
class AnalyzeConfig:
    """An analysis (see the module docstring; YAML ``configs/analyze/*.yaml``).

    Attributes:
        env: :class:`~flockenv.env.config.FlockEnvConfig` arguments of the evaluation
            env (a controller's own ``env_kwargs`` go on top; sizes, ``max_cycles`` and
            the snapshot seed are set per run).
        probe: :class:`ProbeSpec`.
        typical: :class:`TypicalSpec`.
        evaluation: :class:`EvalSpec`.
        plot: :class:`PlotSpec`.
        workers: parallel processes of the evaluation (2 cores: keep <= 2).
        threads_per_worker: numba threads per process.
        output: output folder.
        cache_dir: snapshot cache (``None``: the env's default cache).
    """

    env: dict = field(default_factory=dict)
    probe: ProbeSpec = ProbeSpec()
    typical: TypicalSpec = TypicalSpec()
    evaluation: EvalSpec = EvalSpec()
    plot: PlotSpec = PlotSpec()
    workers: int = 2
    threads_per_worker: int = 1
    output: str = "runs/analyze"
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not 1 <= int(self.workers) <= 64:
            raise ConfigError(f"workers={self.workers!r}: must be an integer >= 1")
        if int(self.threads_per_worker) < 1:
            raise ConfigError(f"threads_per_worker={self.threads_per_worker!r}: must be >= 1")
        FlockEnvConfig.from_dict(dict(self.env))  # raises ConfigError early

    @property
    def v0(self) -> float:
        """Nominal reference speed of the env."""
        return float(self.env.get("v0", 1.0))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AnalyzeConfig:
        """Build from a mapping; unknown keys (also nested) raise :class:`ConfigError`."""
        data = dict(data)
        for key, sub in (
            ("probe", ProbeSpec),
            ("typical", TypicalSpec),
            ("evaluation", EvalSpec),
            ("plot", PlotSpec),
        ):
            if key in data:
                section = dict(data[key] or {})
                for k in ("sizes", "seeds", "baselines"):
                    if k in section and section[k] is not None:
                        section[k] = tuple(section[k])
                data[key] = dataclass_from_dict(sub, section)
        if "env" in data:
            data["env"] = dict(data["env"] or {})
        return dataclass_from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        out = asdict(self)
        out["evaluation"]["sizes"] = [list(s.box) for s in self.evaluation.sizes]
        return _jsonable(out)


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> AnalyzeConfig:
    """Read an analysis YAML plus ``key=value`` overrides (dotted keys reach sections)."""
    data = load_yaml_mapping(path) if path is not None else {}
    apply_overrides(data, overrides)
    return AnalyzeConfig.from_dict(data)


# ---------------------------------------------------------------------- the probe
def load(spec: str, v0: float = 1.0) -> LoadedPolicy:
    """:func:`~agents.policies.load_policy` with errors that name ``spec``.

    Raises:
        ValueError: the spec cannot be loaded (message starts with the spec).
    """
    try:
        return load_policy(spec, v0=v0)
    except (ValueError, FileNotFoundError, OSError, KeyError) as exc:
        msg = str(exc)
        raise ValueError(msg if repr(str(spec)) in msg else f"{spec!r}: {msg}") from exc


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


def _policy_env(cfg: AnalyzeConfig, policy: LoadedPolicy) -> dict[str, Any]:
    """The controller's env: the config's env with its own ``env_kwargs`` on top."""
    env = {**cfg.env, **policy.env_kwargs}
    if policy.features is not None:
        env["features"] = list(policy.features)
    elif "features" not in policy.env_kwargs:
        env["features"] = []
    return env


def typical_observations(
    policy: LoadedPolicy, cfg: AnalyzeConfig
) -> dict[str, dict[str, float]] | None:
    """Per-column median and 5/95 % quantiles of the observations in a short episode.

    ``None`` for controllers that read only ``speed`` and ``ref_speed``.
    """
    cols = _columns(policy)
    if len(cols) == 2:
        return None
    from flockenv.env.flock import FlockParallelEnv

    t = cfg.typical
    env_kw = {
        **_policy_env(cfg, policy),
        "L": int(t.L),
        "box": None,
        "max_cycles": int(t.steps),
        "warm_start_seed": int(t.seed),
        "snapshot_dir": cfg.cache_dir,
    }
    env = FlockParallelEnv(FlockEnvConfig.from_dict(env_kw))
    obs, _ = env.reset_array(seed=int(t.seed))
    rows = []
    for k in range(int(t.steps)):
        obs, _, term, trunc, _ = env.step_array(policy(obs))
        if k >= int(t.burn_in):
            rows.append(np.asarray(obs, dtype=np.float64))
        if term or trunc:
            break
    env.close()
    if not rows:
        raise RuntimeError(f"{policy.spec!r}: the typical-value episode ended before recording")
    data = np.concatenate(rows)
    q05, q50, q95 = np.quantile(data, [0.05, 0.5, 0.95], axis=0)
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
        The controller's JSON object without ``evaluation`` (module docstring).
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


# --------------------------------------------------------------------- evaluation
def _physics_key(env: Mapping[str, Any]) -> str:
    return json.dumps(
        {k: v for k, v in sorted(env.items()) if k not in OBS_ONLY_KEYS},
        sort_keys=True,
        default=str,
    )


def _run_env(
    base: Mapping[str, Any], size: SizeSpec, seed: int, cache_dir: str | None
) -> dict[str, Any]:
    env = {**base, **size.env_kwargs(), "warm_start_seed": int(seed), "snapshot_dir": cache_dir}
    return FlockEnvConfig.from_dict(env).to_dict()


def _steps(env: Mapping[str, Any], t: float) -> int:
    cfg = FlockEnvConfig.from_dict(env)
    return int(round(t / (cfg.dt * cfg.substeps)))


def plan_evaluation(
    cfg: AnalyzeConfig, policies: Sequence[LoadedPolicy]
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The evaluation's groups (one per distinct physics) and its episode jobs.

    Returns:
        ``(groups, jobs)``: a group is ``{"env", "members": [(spec, label, role)],
        "subjects": [controller index]}``; a job is one (controller, size, seed) run.
    """
    e = cfg.evaluation
    groups: dict[str, dict[str, Any]] = {}
    for idx, pol in enumerate(policies):
        env = _policy_env(cfg, pol)
        key = _physics_key(env)
        grp = groups.setdefault(key, {"env": env, "members": {}, "subjects": []})
        grp["subjects"].append(idx)
        grp["members"].setdefault(pol.spec, {"spec": pol.spec, "label": pol.label, "env": env})
    for grp in groups.values():
        for spec in e.baselines:
            bl = load(str(spec), v0=cfg.v0)
            benv = {**grp["env"], "features": []}
            grp["members"].setdefault(bl.spec, {"spec": bl.spec, "label": bl.label, "env": benv})
    jobs = []
    for gi, grp in enumerate(groups.values()):
        for m in grp["members"].values():
            burn = _steps(m["env"], e.burn_in_time)
            measure = max(1, _steps(m["env"], e.measure_time))
            for size in e.sizes:
                for seed in e.seeds:
                    env = _run_env(m["env"], size, seed, cfg.cache_dir)
                    n = size.N
                    jobs.append(
                        {
                            "group": gi,
                            "spec": m["spec"],
                            "label": m["label"],
                            "v0": cfg.v0,
                            "size": size.label,
                            "L": size.L,
                            "N": n,
                            "seed": int(seed),
                            "env": env,
                            "burn_steps": burn,
                            "measure_steps": measure,
                            "speed_every": int(e.speed_every),
                            "cost": n * (burn + measure) * env["substeps"],
                        }
                    )
    jobs.sort(key=lambda j: -j["cost"])  # longest first: load balance
    return list(groups.values()), jobs


_POLICY_CACHE: dict[tuple[str, float], LoadedPolicy] = {}


def _worker_policy(spec: str, v0: float) -> LoadedPolicy:
    key = (spec, v0)
    if key not in _POLICY_CACHE:
        _POLICY_CACHE[key] = load(spec, v0=v0)
    return _POLICY_CACHE[key]


def snapshot_job(env: Mapping[str, Any]) -> str:
    """Thermalise (or read from the cache) the warm-start snapshot of one run's env."""
    from flockenv.env.flock import FlockParallelEnv

    cfg = FlockEnvConfig.from_dict(env)
    if cfg.warm_start != "none":
        FlockParallelEnv(cfg).snapshot(0)
    return cfg.warm_start


def episode_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One (controller, size, seed) run: burn-in, then the measured episode."""
    from flockenv.env.flock import FlockParallelEnv

    policy = _worker_policy(job["spec"], float(job["v0"]))
    t0 = time.perf_counter()
    env = FlockParallelEnv(FlockEnvConfig.from_dict(job["env"]))
    seed = int(job["seed"])
    options = None
    rec = None
    if job["burn_steps"] > 0:
        env.max_cycles = int(job["burn_steps"])
        rec = run_episode(policy, env, seed=seed, speed_every=int(job["speed_every"]))
        options = {"state": env.sim.get_state()}
    if rec is None or not rec["terminated"]:
        env.max_cycles = int(job["measure_steps"])
        rec = run_episode(
            policy, env, seed=seed, options=options, speed_every=int(job["speed_every"])
        )
    env.close()
    out = {k: job[k] for k in ("group", "spec", "label", "size", "L", "N", "seed")}
    out.update(rec)
    out["speed_hist"] = np.asarray(rec["speed_hist"]).tolist()
    out["wall"] = time.perf_counter() - t0
    return out


def _init_torch() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is installed with the train extra
        pass


def _map(cfg: AnalyzeConfig, fn: Any, items: Sequence[Any], progress: bool, desc: str) -> list:
    """``[fn(x) for x in items]`` in ``cfg.workers`` spawned processes (order not kept)."""
    from tqdm import tqdm

    out = []
    bar = tqdm(total=len(items), desc=desc, unit="run", disable=not progress, file=sys.stderr)
    workers = min(int(cfg.workers), max(1, len(items)))
    try:
        if workers == 1:
            for item in items:
                out.append(fn(item))
                bar.update(1)
            return out
        pool = spawn_pool(workers, cfg.threads_per_worker, initializer=_init_torch)
        with pool:
            for res in pool.imap_unordered(fn, items, chunksize=1):
                out.append(res)
                bar.update(1)
        return out
    finally:
        bar.close()


def _hist_stats(hist: np.ndarray) -> tuple[float | None, float | None]:
    tot = hist.sum()
    if tot == 0:
        return None, None
    centres = 0.5 * (SPEED_BINS[1:] + SPEED_BINS[:-1])
    w = float(SPEED_BINS[1] - SPEED_BINS[0])
    mean = float(centres @ hist / tot)
    var = float(((centres - mean) ** 2) @ hist / tot) - w * w / 12.0
    return mean, math.sqrt(max(var, 0.0))


def _eq7(spec: str, n: int, env: Mapping[str, Any]) -> float | None:
    from agents.policies import parse_baseline
    from flockenv.theory.linear import linear_typical_speed

    if not spec.startswith("baseline:"):
        return None
    params = parse_baseline(spec)
    if params["name"] != "linear" or params.get("g", 0) <= 0:
        return None
    cfg = FlockEnvConfig.from_dict(env)
    return float(linear_typical_speed(n, params["g"], cfg.T, cfg.v0) / cfg.v0)


def aggregate_runs(
    records: Sequence[Mapping[str, Any]], sizes: Sequence[SizeSpec]
) -> list[dict[str, Any]]:
    """Rows per size (in ``sizes`` order) of one controller's runs: seed means and histograms."""
    rows = []
    for size in sizes:
        rs = sorted((r for r in records if r["size"] == size.label), key=lambda r: r["seed"])
        if not rs:
            continue
        row: dict[str, Any] = {
            "size": size.label,
            "N": size.N,
            "L": size.L,
            "seeds": len(rs),
            "steps": int(rs[0]["steps"]),
        }
        for key in ("s_over_v0", "s_std", "xi_over_L", "polarization", "reward", "drift_penalty"):
            vals = np.array([r[key] for r in rs], dtype=float)
            row[key] = float(vals.mean())
            if key in ("s_over_v0", "xi_over_L", "reward"):
                row[key + "_sd"] = float(vals.std(ddof=1)) if len(vals) > 1 else 0.0
        hist = np.sum([np.asarray(r["speed_hist"], dtype=np.int64) for r in rs], axis=0)
        row["speed_mean"], row["speed_std"] = _hist_stats(hist)
        row["speed_hist"] = hist.tolist()
        row["terminated"] = any(bool(r["terminated"]) for r in rs)
        rows.append(row)
    return rows


def evaluate(
    cfg: AnalyzeConfig, policies: Sequence[LoadedPolicy], progress: bool = True
) -> list[dict[str, Any]]:
    """Run the evaluation; returns one ``evaluation`` object per policy (module docstring)."""
    groups, jobs = plan_evaluation(cfg, policies)
    snaps = list({json.dumps(j["env"], sort_keys=True): j["env"] for j in jobs}.values())
    _map(cfg, snapshot_job, snaps, progress, "warm starts")
    records = _map(cfg, episode_job, jobs, progress, "analyze")
    e = cfg.evaluation
    protocol = {
        "warm_start": {
            k: v
            for k, v in jobs[0]["env"].items()
            if k.startswith("warm_start") and k != "warm_start_seed"
        },
        "burn_in_time": e.burn_in_time,
        "measure_time": e.measure_time,
        "seeds": list(e.seeds),
        "speed_every": e.speed_every,
        "sizes": [s.label for s in e.sizes],
    }
    out: list[dict[str, Any]] = [None] * len(policies)  # type: ignore[list-item]
    for gi, grp in enumerate(groups):
        results = []
        subject_specs = {policies[i].spec for i in grp["subjects"]}
        for m in grp["members"].values():
            recs = [r for r in records if r["group"] == gi and r["spec"] == m["spec"]]
            rows = aggregate_runs(recs, e.sizes)
            for row in rows:
                row["s_eq7"] = _eq7(m["spec"], row["N"], m["env"])
            results.append(
                {
                    "label": m["label"],
                    "spec": m["spec"],
                    "role": "subject" if m["spec"] in subject_specs else "baseline",
                    "sizes": rows,
                }
            )
        ev = {
            "env": {k: v for k, v in grp["env"].items()},
            "protocol": protocol,
            "speed_bins": SPEED_BINS.tolist(),
            "results": results,
        }
        for i in grp["subjects"]:
            out[i] = ev
    return out


# ----------------------------------------------------------------------- reports
def _jsonable(obj: Any) -> Any:
    """Plain-JSON copy: numpy scalars/arrays to Python, NaN/inf to ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, SizeSpec):
        return list(obj.box)
    return obj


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
            f"seeds {pr['seeds']}. Reward: {env.w_corr:g} xi/L - {env.w_drift:g} "
            "((s - v0)/v0)^2 per step.",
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
    for r in results:
        m = r["marginality_index"]
        lab = f"{r['label']} (M={m:.2f}, {r['best_model']})" if m is not None else r["label"]
        fu = np.asarray(r["probe"]["f"], dtype=float)
        ax.plot(r["probe"]["u"], fu, "-", lw=1.8, label=lab)
        if r["restoring"]:
            ax2.plot(r["probe"]["u"], fu / r["restoring_force"], "-", lw=1.8, label=r["label"])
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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_json(
    results: Sequence[Mapping[str, Any]], cfg: AnalyzeConfig, path: Path, wall: float
) -> Path:
    """Write the analysis JSON (strict: no NaN)."""
    from flockenv import __version__

    doc = {
        "format": FORMAT,
        "version": __version__,
        "config": cfg.to_dict(),
        "wall_s": wall,
        "controllers": list(results),
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_jsonable(doc), indent=1, allow_nan=False) + "\n")
    tmp.replace(path)
    return path


# ------------------------------------------------------------------------ driver
def analyze(
    specs: Sequence[str],
    cfg: AnalyzeConfig | None = None,
    evaluate_flock: bool = True,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Analyse several controllers (shape, then optionally the evaluation).

    Args:
        specs: controller specs (module docstring).
        cfg: the config (default: :class:`AnalyzeConfig` defaults).
        evaluate_flock: run the evaluation on the paper's axes.
        progress: progress bars on stderr.

    Returns:
        One JSON-ready object per controller (module docstring).

    Raises:
        ValueError: a spec cannot be loaded (the message names it).
    """
    cfg = cfg or AnalyzeConfig()
    policies = [load(str(s), v0=cfg.v0) for s in specs]
    results = [analyze_shape(p, cfg, typical_observations(p, cfg)) for p in policies]
    if evaluate_flock:
        for r, ev in zip(results, evaluate(cfg, policies, progress=progress), strict=True):
            r["evaluation"] = ev
    return [_jsonable(r) for r in results]


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv analyze SPEC [SPEC ...] [options]``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="flockenv analyze",
        description="Is a speed controller marginal? Probe, classify and evaluate its force law.",
    )
    parser.add_argument(
        "specs",
        nargs="+",
        help="controllers: PPO run dir / model.zip, law .json, baseline:linear:g=0.01, ... "
        "(key=value items are config overrides)",
    )
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="analysis YAML")
    parser.add_argument("--json", help="JSON output path (default OUT/analysis.json)")
    parser.add_argument("--plot", help="force-law figure path (default OUT/force.png)")
    parser.add_argument("--out", help="output folder (default: the config's output)")
    parser.add_argument("--no-eval", action="store_true", help="shape analysis only")
    parser.add_argument("--quiet", action="store_true", help="no progress bars or report")
    args = parser.parse_intermixed_args(argv)
    # key=value items are overrides unless they name a baseline or an existing path.
    is_override = [
        "=" in s and not s.startswith("baseline:") and not Path(s).exists() for s in args.specs
    ]
    specs = [s for s, o in zip(args.specs, is_override, strict=True) if not o]
    overrides = [s for s, o in zip(args.specs, is_override, strict=True) if o]
    if not specs:
        print("flockenv analyze: give at least one controller spec", file=sys.stderr)
        return 2
    try:
        cfg = load_config(args.config, overrides)
    except (ConfigError, OSError) as exc:
        print(f"flockenv analyze: configuration error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out or cfg.output)
    t0 = time.perf_counter()
    try:
        results = analyze(specs, cfg, evaluate_flock=not args.no_eval, progress=not args.quiet)
    except ValueError as exc:
        print(f"flockenv analyze: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        write_json(results, cfg, Path(args.json) if args.json else out / "analysis.json", wall),
        plot_forces(results, cfg, Path(args.plot) if args.plot else out / "force.png"),
    ]
    if not args.no_eval:
        p = plot_evaluation(results, cfg, out / "evaluation.png")
        if p is not None:
            paths.append(p)
    md = out / "analysis.md"
    md.write_text(markdown_report(results, cfg, wall))
    paths.append(md)
    if not args.quiet:
        print(md.read_text().rstrip())
        print(f"\nwrote {', '.join(str(p) for p in paths)}")
    return 0


__all__ = [
    "MODELS",
    "AnalyzeConfig",
    "EvalSpec",
    "PlotSpec",
    "ProbeSpec",
    "TypicalSpec",
    "analyze",
    "analyze_controller",
    "analyze_shape",
    "evaluate",
    "fit_family",
    "load_config",
    "main",
    "markdown_report",
    "plot_evaluation",
    "plot_forces",
    "probe_observations",
    "typical_observations",
    "write_json",
]

if __name__ == "__main__":
    raise SystemExit(main())
