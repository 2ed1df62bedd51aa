"""The validated parameter set of the flock environment (:class:`FlockEnvConfig`).

Every keyword argument of :func:`flockenv.env.flock.parallel_env` is a field here
and a YAML key of ``configs/env/*.yaml``; unknown keys and impossible values raise
:class:`flockenv.config.ConfigError` naming the field.

The physics fields are not re-declared: they are generated from
:class:`flockenv.sim.SimConfig` (same names, types, order, meaning and checks), less
:data:`SIM_ONLY_FIELDS`, with SimConfig's defaults except those in
:data:`ENV_PHYSICS_DEFAULTS`, the one place where the RL task departs from the
simulator. They are forwarded to SimConfig (with ``control="external"``), which
validates them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flockenv.config import ConfigError, dataclass_from_dict, load_yaml_mapping, parse_overrides
from flockenv.env.spaces import DEFAULT_FEATURES, ObservationLayout
from flockenv.sim import SimConfig
from flockenv.sim.config import NEIGHBOUR_METHODS

#: SimConfig fields the env does not expose, and why.
SIM_ONLY_FIELDS = {
    "control": "always 'external': the agents' actions are the speed-control force",
    "g": "no built-in law acts in an episode (warm_start_g: stiffness of the warm-start law)",
    "lam": "no built-in law acts in an episode (warm_start_lam: the warm-start amplitude)",
    "adaptive_skin": "only the engine's speed: the env keeps SimConfig's default (True)",
}

#: The env's physics defaults where they differ from SimConfig's; every other physics
#: field has SimConfig's default.
ENV_PHYSICS_DEFAULTS: dict[str, Any] = {
    # N = 8^3 = 512 birds keeps env steps cheap enough for training and law searches
    # (SimConfig: L = 16, N = 4096, the engine's paper-scale flock).
    "L": 8,
    # The RL task's regime (README: baseline ranking, learning experiment): a quieter,
    # more ordered flock, polarization ~0.997 (SimConfig: T = 0.05, polarization ~0.987).
    "T": 0.01,
    # An env-only value: the env picks the method (today "verlet"); trajectories are
    # bitwise identical for every method (SimConfig: "verlet").
    "neighbours": "auto",
}

#: The ``flock_v1`` task: ``flock_v0``'s env with these arguments as its defaults (any of
#: them can still be passed). Chosen from the regime map and the correlation-control
#: frontier (README, "Correlation versus control"), not from the outcome of a baseline
#: ranking; each value with its reason.
FLOCK_V1_DEFAULTS: dict[str, Any] = {
    # tau = T / v0^2 = 0.05, the regime of the frontier: in the map's largest box
    # (64 x 4 x 4) with N_min = 27 neither family can be both scale-free and speed-flat,
    # so the trade-off decides, and at equal xi/xi_ref linear control drifts ~5x more
    # than marginal. v0 = 0.1 keeps rewiring weak (the lattice stays intact, as in the
    # paper's flocks with n_c ~ 6); the velocity statistics are those of v0 = 1, T = 0.05.
    "v0": 0.1,
    "T": 5.0e-4,
    # The map's largest box: where the families separate in correlation (the frontier's
    # drift end, N = 27, is a second size of the task's evaluation and training mix).
    "box": (64, 4, 4),
    # Forces scale with v0 (v -> a v is a symmetry): flock_v0's bound of 5 v0 / time.
    "a_max": 0.5,
    # xi / xi_ref: 1 means as correlated as a flock without speed control, in every box.
    "corr_norm": "reference",
    # The drift of the mean speed rather than its per-step spread: a 50-unit average keeps
    # ~tau_s / (tau_s + 50) of Var(s), ~1/4 for a speed relaxation time 1/(2 g) <= 17
    # (linear g >= 0.03; marginal's Hartree stiffness at N = 27). Measured afterwards:
    # marginal's group speed at N = 27 relaxes more slowly than that, and the average
    # still moved by 7-8 % (README, "The flock_v1 task").
    "drift_tau": 50.0,
    # The frontier's two axes at the exchange rate of the map's tolerances: losing 5 % of
    # xi/xi_ref (the scale-free threshold 0.95) costs as much as a 2 % drift (the
    # speed-flat threshold), and the cost is proportional to each: 1 * 0.05 = 2.5 * 0.02.
    # (A squared penalty would instead charge the wide marginal P(s) of small flocks.)
    "w_corr": 1.0,
    "w_drift": 2.5,
    "drift_power": 1,
    # xi every time unit; episodes of 200 time units (4 drift_tau).
    "corr_every": 100,
    "max_cycles": 20_000,
}


def episode_steps(n: int, min_steps: int, max_steps: int, particle_steps: float) -> int:
    """Env steps of an episode of ``n`` birds: ``clip(round(particle_steps / n), min, max)``.

    The rule of the evaluation's ``episode:`` section
    (:class:`baselines.eval_config.EpisodeSpec`) and of ``flock_v2``'s ``max_cycles``: a
    budget of ``particle_steps`` bird-decisions per episode, so that small flocks (whose
    group speed relaxes slowly) run longer, within ``[min_steps, max_steps]``.

    Args:
        n: number of birds ``N``.
        min_steps: shortest episode (env steps).
        max_steps: longest episode (env steps).
        particle_steps: the budget ``N x steps``.

    Returns:
        The episode length in env steps.
    """
    return int(min(max_steps, max(min_steps, round(particle_steps / n))))


#: Physics steps per decision of ``flock_v2``: one decision every 0.1 time units at
#: ``dt = 0.01``, the decision interval of the task's PPO training, law search and analysis
#: configs (``configs/train/flock_v1_*.yaml``, ``configs/search/flock_v1.yaml``,
#: ``configs/analyze/flock_v1.yaml``). ``flock_v1``'s default, 1, costs one Python call per
#: physics step.
FLOCK_V2_SUBSTEPS = 10

#: ``flock_v2``'s episode length per flock size (:func:`episode_steps`, env steps of
#: ``FLOCK_V2_SUBSTEPS`` physics steps): the protocol of ``configs/eval/flock_v1.yaml``
#: (``clip(2.05e7 / N, 20000, 200000)`` steps of one physics step) in steps of ten: 2000 time
#: units at N = 27 (the group speed of small flocks relaxes slowly), 200.2 at N = 1024
#: (``xi`` relaxes in ~100).
FLOCK_V2_EPISODE: dict[str, Any] = {
    "min_steps": 2_000,
    "max_steps": 20_000,
    "particle_steps": 2.05e6,
}

#: ``flock_v2``'s warm-start lengths (time units; ``configs/eval/flock_v1.yaml``'s
#: ``thermalize:``): a built-in law thermalises for ``max(min_time, relax_factor / (2 g))``
#: (linear, quartic) or ``marginal_time`` (marginal), capped at ``max_particle_steps / N``
#: physics steps but never below ``min_time``; a policy that is not a built-in law starts
#: from the task's snapshot and burns in under itself for ``max(min_time, marginal_time)``.
FLOCK_V2_THERMALIZE: dict[str, Any] = {
    "min_time": 100.0,
    "marginal_time": 200.0,
    "relax_factor": 3.0,
    "max_particle_steps": 3.0e7,
}

#: The ``flock_v2`` task: ``flock_v1``'s physics, reward and weights
#: (:data:`FLOCK_V1_DEFAULTS`) with the protocol it is evaluated and trained under as its
#: defaults, so that ``flock_v2.parallel_env()`` *is* the task.
FLOCK_V2_DEFAULTS: dict[str, Any] = {
    **FLOCK_V1_DEFAULTS,
    # A decision every 0.1 time units (FLOCK_V2_SUBSTEPS), xi every time unit as in v1.
    "substeps": FLOCK_V2_SUBSTEPS,
    "corr_every": 10,
    # All-pairs C(r), as the evaluation and training configs ask (what "auto" picks up to
    # N = 8192, so the same numbers at the task's sizes; exact above too).
    "corr_method": "exact",
    # Episodes start from a thermalised flock: the task's reference law (marginal,
    # lam = 0.01) for marginal_time, one snapshot per warm_start_seed (the evaluation
    # thermalises one per seed).
    "warm_start": "marginal",
    "warm_start_lam": 0.01,
    "warm_start_time": FLOCK_V2_THERMALIZE["marginal_time"],
    # The default box's episode (200.2 time units); other sizes follow the box
    # (with_task: FLOCK_V2_EPISODE) unless max_cycles is given.
    "max_cycles": episode_steps(64 * 4 * 4, **FLOCK_V2_EPISODE),
}

#: Named tasks: the defaults each versioned entry point puts under the caller's arguments.
TASKS: dict[str, dict[str, Any]] = {
    "flock_v0": {},
    "flock_v1": FLOCK_V1_DEFAULTS,
    "flock_v2": FLOCK_V2_DEFAULTS,
}

#: Evaluation protocols of the named tasks that carry one (``episode``: the
#: :func:`episode_steps` rule that also sets their ``max_cycles`` per size; ``thermalize``:
#: warm-start lengths); :class:`baselines.eval_config.EvalConfig` takes a section it is not
#: given from here. ``flock_v0`` and ``flock_v1`` have none (their evaluation configs spell
#: theirs out, and their ``max_cycles`` is one number).
TASK_PROTOCOLS: dict[str, dict[str, dict[str, Any]]] = {
    "flock_v2": {"episode": FLOCK_V2_EPISODE, "thermalize": FLOCK_V2_THERMALIZE},
}


def task_defaults(task: str) -> dict[str, Any]:
    """The defaults of a named task (``"flock_v0"``: none; ``"flock_v1"``, ``"flock_v2"``).

    Raises:
        ConfigError: an unknown task name.
    """
    if task not in TASKS:
        raise ConfigError(f"task={task!r}: must be one of {sorted(TASKS)}")
    return dict(TASKS[task])


def task_protocol(task: str) -> dict[str, dict[str, Any]]:
    """The evaluation protocol of a named task (:data:`TASK_PROTOCOLS`; ``{}``: none).

    Raises:
        ConfigError: an unknown task name.
    """
    task_defaults(task)
    return {k: dict(v) for k, v in TASK_PROTOCOLS.get(task, {}).items()}


def _birds(data: Mapping[str, Any]) -> int | None:
    """``N`` of a config mapping (``box`` wins over ``L``); ``None`` if it is malformed."""
    box, side = data.get("box"), data.get("L", ENV_PHYSICS_DEFAULTS["L"])
    try:
        sides = [int(v) for v in box] if box is not None else [int(side)] * 3
    except (TypeError, ValueError):
        return None  # FlockEnvConfig names the field
    return sides[0] * sides[1] * sides[2] if all(v > 0 for v in sides) else None


def with_task(task: str, data: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` over the task's defaults, as :meth:`FlockEnvConfig.from_dict` input.

    A cube side ``L`` in ``data`` without a ``box`` replaces the task's default box (``box``
    would otherwise win over ``L``: ``flock_v1`` with ``L=3`` must be a 3^3 flock, not its
    default 64 x 4 x 4). For a task with an episode rule (:data:`TASK_PROTOCOLS`:
    ``flock_v2``), ``max_cycles`` follows the flock unless ``data`` gives it:
    ``clip(round(particle_steps / N), min_steps, max_steps)`` (:func:`episode_steps`; 20000
    env steps = 2000 time units at N = 27, 2002 = 200.2 at N = 1024).
    """
    out = task_defaults(task)
    if "L" in data and "box" not in data:
        out.pop("box", None)
    out.update(data)
    rule = TASK_PROTOCOLS.get(task, {}).get("episode")
    if rule is not None and "max_cycles" not in data:
        n = _birds(out)
        if n is not None:
            out["max_cycles"] = episode_steps(n, **rule)
    return out


def _physics_fields() -> list[tuple[str, Any, Any]]:
    """``(name, type, field)`` of SimConfig's fields, less the sim-only ones, env defaults."""
    names = {f.name for f in dataclasses.fields(SimConfig)}
    stale = sorted((set(ENV_PHYSICS_DEFAULTS) | set(SIM_ONLY_FIELDS)) - names)
    if stale:
        raise TypeError(f"{stale} are not SimConfig fields; update flockenv/env/config.py")
    return [
        (f.name, f.type, dataclasses.field(default=ENV_PHYSICS_DEFAULTS.get(f.name, f.default)))
        for f in dataclasses.fields(SimConfig)
        if f.name not in SIM_ONLY_FIELDS
    ]


#: The physics part of :class:`FlockEnvConfig`, generated from SimConfig.
EnvPhysics = dataclasses.make_dataclass(
    "EnvPhysics",
    _physics_fields(),
    frozen=True,
    namespace={
        "__module__": __name__,
        "__doc__": "The env's physics fields: SimConfig's, less SIM_ONLY_FIELDS, with "
        "SimConfig's defaults except ENV_PHYSICS_DEFAULTS.",
    },
)

#: Names of the physics fields (forwarded to SimConfig; ``neighbours="auto"`` mapped).
PHYSICS_FIELDS = tuple(f.name for f in dataclasses.fields(EnvPhysics))
#: The physics fields forwarded unchanged.
SIM_FIELDS = tuple(n for n in PHYSICS_FIELDS if n != "neighbours")
WARM_LAWS = ("none", "linear", "marginal", "quartic", "zero")
RENDER_MODES = (None, "human", "rgb_array")
NEIGHBOUR_CHOICES = ("auto", *NEIGHBOUR_METHODS)
#: ``corr_method="auto"`` computes C(r) over all pairs up to this many birds (the FFT
#: estimator above); re-exported by :mod:`flockenv.env.flock`.
EXACT_XI_MAX_N = 8192
#: Values of ``credit`` (who gets which reward, :mod:`flockenv.env.rewards`).
CREDITS = ("team", "difference", "impulse")
#: Values of ``corr_norm`` (what ``xi`` is divided by in the correlation term).
CORR_NORMS = ("L", "reference")
#: Reward fields added after the first release, omitted from :meth:`FlockEnvConfig.to_dict`
#: at these defaults so that configs (and the snapshot/run hashes built from them) written
#: before they existed serialise as they did.
LATE_DEFAULTS: dict[str, Any] = {
    "credit": "team",
    "corr_norm": "L",
    "drift_tau": 0.0,
    "drift_power": 2,
}


@dataclass(frozen=True)
class FlockEnvConfig(EnvPhysics):
    """All arguments of the flock environment (see the table in :mod:`flockenv.env.flock`).

    Physics: the fields of :class:`~flockenv.sim.SimConfig` (documented there) except
    ``control``, ``g``, ``lam`` and ``adaptive_skin`` (:data:`SIM_ONLY_FIELDS`): ``L,
    box, J, interaction, r_c, n_c, v0, v0_spread, T, dt, init, init_file, neighbours,
    skin, max_speed_factor``,
    generated from SimConfig's fields, with SimConfig's defaults except those in
    :data:`ENV_PHYSICS_DEFAULTS` (each with its reason). Units: lengths in lattice
    spacings at density 1, time in units of ``1/J``. Three differ in meaning:

    Attributes:
        L: the cube side (``N = L^3``) without a ``box``; with a ``box``, its longest side
            ``max(L1, L2, L3)`` (the ``L`` of ``xi / L``), whatever ``L`` was given (the
            physics ignores it then, as SimConfig does).
        neighbours: also ``"auto"`` (the env picks the method); only speed changes,
            trajectories are identical.
        max_speed_factor: a speed above this multiple of ``max(v0)`` terminates the
            episode (numerical instability).

    Episode, actions and observations:

    Attributes:
        substeps: physics steps per env step, the action held fixed
            (sample-and-hold); one env step lasts ``substeps * dt``.
        max_cycles: env steps before truncation.
        a_max: actions are clipped to ``[-a_max, a_max]`` (force units, like the
            paper's ``F_sc``).
        features: optional observation features after ``speed, ref_speed``.
        speed_obs_max: clip bound of speed-like observations (units of ``v0_i``).
        obs_dtype: ``"float32"`` or ``"float64"``.

    Reward (shared team term minus an optional per-bird term):

    Attributes:
        w_corr: weight of the correlation term ``xi / L`` (``corr_norm="L"``) or
            ``xi / xi_ref`` (``corr_norm="reference"``).
        w_drift: weight of the group-speed penalty ``((s - v0) / v0)^2`` (``drift_tau =
            0``) or ``((s_bar - v0) / v0)^2`` with ``s_bar`` the moving average of ``s``
            over ``drift_tau``.
        corr_norm: ``"L"``: the correlation term is ``xi / L`` (``L`` the longest box
            side); ``"reference"``: ``xi / xi_ref``, with ``xi_ref`` the massless reference
            of the same box (:func:`flockenv.theory.massless_correlation_length`, bins
            ``corr_dr``), so that 1 means "as correlated as a flock without speed
            control" in every box and sizes weigh alike.
        drift_tau: ``0``: the drift penalty is charged on the instantaneous group speed
            (its episode mean is drift squared plus ``Var(s)``); ``> 0``: on an
            exponential moving average of ``s`` with this time constant (time units), so
            it charges the drift of the mean speed and a fraction
            ``~ tau_s / (tau_s + drift_tau)`` of its variance (``tau_s`` the correlation
            time of ``s``; not small for slowly relaxing laws in small flocks).
        drift_power: ``2``: the penalty is the squared relative deviation; ``1``: its
            absolute value, proportional to the drift (a 4 % drift costs twice a 2 %
            one).
        w_ind: weight of the per-bird penalty ``((|v_i| - v0_i) / v0_i)^2``.
        corr_every: env steps between refreshes of ``xi`` (held in between).
        corr_dr: bin width of ``C(r)`` (length).
        corr_min_pairs: bins with fewer than ``corr_min_pairs * N`` ordered pairs are
            treated as empty (the sparse bins below the nearest-neighbour distance;
            without this a noisy negative first bin gives ``xi = 0``).
        corr_method: ``"exact"``, ``"fast"`` (see :mod:`flockenv.observables.correlation`)
            or ``"auto"``: exact up to ``N = 8192``, fast above.
        credit: ``"team"`` (every bird gets the team reward ``G``) or
            ``"difference"``: bird ``i`` gets ``N D_i = N [G(z) - G(z_-i)]``, the
            difference reward against the flock without bird ``i``
            (:mod:`flockenv.env.rewards`); needs the exact ``C(r)`` (``corr_method``
            ``"exact"``, or ``"auto"`` up to ``N = 8192``). ``"impulse"``: the same
            correlation part, and a drift part against the flock without bird ``i``'s
            control impulse (group speed ``s - J_i / N``, ``J_i = sum_t f_i h``; first
            order in ``f``, see :func:`flockenv.env.rewards.impulse_drift_credit`), for
            the credit of a speed change that alignment spreads over the flock within
            a fraction of a time unit. Omitted from
            :meth:`to_dict` when ``"team"`` (configs written before it existed are
            unchanged).
        unstable_penalty: subtracted from the reward of the step that terminates
            on a numerical instability.

    Warm start (cached pre-thermalised snapshots, see :mod:`flockenv.env.snapshots`):

    Attributes:
        warm_start: built-in law that thermalises the snapshot (``"none"``: no warm
            start, reset from ``init``; ``"zero"``: thermalise without speed control).
        warm_start_time: thermalisation time (time units, ``steps = time / dt``).
        warm_start_g: stiffness of a linear/quartic warm-start law.
        warm_start_lam: amplitude of a marginal warm-start law.
        warm_start_seed: seed of the first snapshot (snapshot ``k`` uses ``seed + k``).
        n_snapshots: size of the snapshot pool a reset draws from.
        snapshot_dir: cache folder (default ``$FLOCKENV_CACHE`` or
            ``~/.cache/flockenv/snapshots``).

    Rendering:

    Attributes:
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``.
        render_size: image side in pixels.
    """

    # episode / spaces
    substeps: int = 1
    max_cycles: int = 1000
    a_max: float = 5.0
    features: tuple[str, ...] = DEFAULT_FEATURES
    speed_obs_max: float = 4.0
    obs_dtype: str = "float32"
    # reward
    w_corr: float = 1.0
    w_drift: float = 3.0
    w_ind: float = 0.0
    corr_every: int = 50
    corr_dr: float = 0.25
    corr_min_pairs: float = 0.1
    corr_method: str = "auto"
    credit: str = "team"
    corr_norm: str = "L"
    drift_tau: float = 0.0
    drift_power: int = 2
    unstable_penalty: float = 1.0
    # warm start
    warm_start: str = "none"
    warm_start_time: float = 100.0
    warm_start_g: float = 1.0
    warm_start_lam: float = 1.0
    warm_start_seed: int = 0
    n_snapshots: int = 1
    snapshot_dir: str | None = None
    # rendering
    render_mode: str | None = None
    render_size: int = 320

    def __post_init__(self) -> None:
        if isinstance(self.features, str):
            raise ConfigError(f"features={self.features!r}: must be a list of feature names")
        object.__setattr__(self, "features", tuple(self.features))
        if hasattr(self.box, "__len__") and not isinstance(self.box, str | tuple | Mapping):
            object.__setattr__(self, "box", tuple(self.box))  # a list; SimConfig checks it
        self._report_box_side()
        self._check()

    def _report_box_side(self) -> None:
        # With a box, L reads its longest side (the L of xi / L), never a stale cube side
        # (flock_v1's 64 x 4 x 4 read L = 8). The physics ignores L when a box is given, so
        # no trajectory changes; a malformed box is left to SimConfig's check.
        def whole(v: Any) -> bool:
            return (
                not isinstance(v, bool)
                and isinstance(v, int | float)
                and math.isfinite(v)
                and v == int(v)
            )

        box = self.box
        if not isinstance(box, tuple) or len(box) != 3 or not all(whole(v) for v in box):
            return  # SimConfig names the field
        if self.L is None or whole(self.L):  # a malformed L: SimConfig names it
            object.__setattr__(self, "L", int(max(box)))

    def _check(self) -> None:
        def bad(name: str, msg: str) -> ConfigError:
            return ConfigError(f"{name}={getattr(self, name)!r}: {msg}")

        for name in ("substeps", "max_cycles", "corr_every", "n_snapshots", "render_size"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int) or val < 1:
                raise bad(name, "must be a positive integer")
        if isinstance(self.warm_start_seed, bool) or not isinstance(self.warm_start_seed, int):
            raise bad("warm_start_seed", "must be an integer")
        for name in (
            "a_max",
            "w_corr",
            "w_drift",
            "w_ind",
            "corr_dr",
            "corr_min_pairs",
            "unstable_penalty",
            "warm_start_time",
            "warm_start_g",
            "warm_start_lam",
            "speed_obs_max",
            "drift_tau",
        ):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                raise bad(name, "must be a finite number")
        if self.a_max <= 0:
            raise bad("a_max", "action bound must be > 0")
        for name in (
            "w_corr",
            "w_drift",
            "w_ind",
            "corr_min_pairs",
            "unstable_penalty",
            "warm_start_time",
            "drift_tau",
        ):
            if getattr(self, name) < 0:
                raise bad(name, "must be >= 0")
        if self.corr_dr <= 0:
            raise bad("corr_dr", "bin width must be > 0")
        if self.corr_method not in ("auto", "exact", "fast"):
            raise bad("corr_method", "must be 'auto', 'exact' or 'fast'")
        if self.credit not in CREDITS:
            raise bad("credit", f"must be one of {CREDITS}")
        if isinstance(self.drift_power, bool) or self.drift_power not in (1, 2):
            raise bad("drift_power", "must be 1 (|drift|) or 2 (drift squared)")
        if self.corr_norm not in CORR_NORMS:
            raise bad("corr_norm", f"must be one of {CORR_NORMS}")
        if self.warm_start not in WARM_LAWS:
            raise bad("warm_start", f"must be one of {WARM_LAWS}")
        if self.warm_start in ("linear", "quartic") and self.warm_start_g <= 0:
            raise bad("warm_start_g", "stiffness must be > 0")
        if self.warm_start == "marginal" and self.warm_start_lam <= 0:
            raise bad("warm_start_lam", "amplitude must be > 0")
        if self.render_mode not in RENDER_MODES:
            raise bad("render_mode", f"must be one of {RENDER_MODES}")
        if self.neighbours not in NEIGHBOUR_CHOICES:
            raise bad("neighbours", f"must be one of {NEIGHBOUR_CHOICES}")
        try:
            ObservationLayout.build(self.features, self.speed_obs_max, self.obs_dtype)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        sim = self.sim_config()  # physics checks (raise ConfigError naming the field)
        if self.corr_norm == "reference" and min(sim.box_array) < 3:
            raise ConfigError(
                f"corr_norm='reference' with box {tuple(int(b) for b in sim.box_array)}: the "
                "massless reference is defined on a lattice with every side >= 3 (6 "
                "neighbours); use a larger box or corr_norm='L'"
            )
        if self.credit in ("difference", "impulse"):
            self._check_difference_credit()
        if self.warm_start not in ("none",):
            self.warm_sim_config()

    def _check_difference_credit(self) -> None:
        n = self.N
        if n < 3:
            raise ConfigError(f"credit={self.credit!r}: needs N >= 3 birds, got N = {n}")
        fast = self.corr_method == "fast" or (self.corr_method == "auto" and n > EXACT_XI_MAX_N)
        if fast:
            raise ConfigError(
                f"credit={self.credit!r} with corr_method={self.corr_method!r} (N = {n}): its "
                "correlation part needs the exact all-pairs C(r), not the FFT estimator; "
                "set corr_method='exact' (O(N^2) per xi refresh) or credit='team'"
            )

    # ---------------------------------------------------------------- derived
    @property
    def N(self) -> int:  # noqa: N802 - the paper's symbol
        """Number of birds."""
        return self.sim_config().N

    @property
    def layout(self) -> ObservationLayout:
        """The observation layout."""
        return ObservationLayout.build(self.features, self.speed_obs_max, self.obs_dtype)

    def sim_config(self) -> SimConfig:
        """The physics of the env: these fields with ``control="external"``."""
        data = {k: getattr(self, k) for k in PHYSICS_FIELDS}
        if data["neighbours"] == "auto":
            data["neighbours"] = "verlet"
        return SimConfig.from_dict({**data, "control": "external"})

    def warm_sim_config(self) -> SimConfig:
        """The physics of the warm-start thermalisation (a built-in law)."""
        law = {"zero": "none"}.get(self.warm_start, self.warm_start)
        return self.sim_config().replace(
            control=law, g=float(self.warm_start_g), lam=float(self.warm_start_lam)
        )

    @property
    def warm_start_steps(self) -> int:
        """Thermalisation steps ``round(warm_start_time / dt)``."""
        return int(round(self.warm_start_time / self.dt))

    # ------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FlockEnvConfig:
        """Build from a mapping (YAML-like); unknown keys raise :class:`ConfigError`."""
        data = dict(data)
        feats = data.get("features")
        if feats is not None and not isinstance(feats, str | tuple):
            if not isinstance(feats, Sequence):
                raise ConfigError(f"features={feats!r}: must be a list")
            data["features"] = tuple(feats)
        return dataclass_from_dict(cls, data)  # box: checked by SimConfig

    @classmethod
    def from_yaml(
        cls, path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
    ) -> FlockEnvConfig:
        """Load a YAML mapping (optionally under an ``env:`` key) plus ``key=value`` overrides."""
        data: dict[str, Any] = {}
        if path is not None:
            data = load_yaml_mapping(path)
            if "env" in data and isinstance(data["env"], Mapping):
                data = dict(data["env"])
        data.update(parse_overrides(overrides))
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (YAML/JSON-serialisable)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["features"] = list(out["features"])
        for name, default in LATE_DEFAULTS.items():
            if out[name] == default:
                del out[name]  # keeps the serialisation of configs written before it
        if out["box"] is not None:
            out["box"] = list(out["box"])
        return out

    def replace(self, **changes: Any) -> FlockEnvConfig:
        """A validated copy with some fields changed."""
        return FlockEnvConfig.from_dict({**self.to_dict(), **changes})
