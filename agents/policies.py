r"""One loader for every kind of speed controller: baselines, searched laws, PPO models.

:func:`load_policy` accepts

====================================  ===================================================
spec                                  controller
====================================  ===================================================
``baseline:linear:g=0.001``           :class:`baselines.controllers.LinearController`
``baseline:marginal:lam=1``           :class:`baselines.controllers.MarginalController`
``baseline:quartic:g=0.1``            :class:`baselines.controllers.QuarticController`
``baseline:zero``                     :class:`baselines.controllers.ZeroController`
``path/to/law.json``                  a law of :mod:`agents.laws` (``search-law`` output)
``path/to/run`` or ``.../model.zip``  an SB3 PPO model written by :mod:`agents.train`
``runs/es/x`` (``summary.json``)      the best validated incumbent of an ES run
                                      (:mod:`agents.es`, :func:`load_es`)
====================================  ===================================================

and returns a :class:`LoadedPolicy`: the batch policy (observations ``(N, k)`` to
forces ``(N, 1)``), the observation features it expects (``None``: only the two
mandatory columns, so any env layout works) and the env arguments it was trained
with (a PPO policy must see the observation layout it was trained on).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from baselines.controllers import parse_baseline  # noqa: F401  (its home before 0.3)
from flockenv.rollout import stack_key

#: Env arguments a PPO policy depends on (its observation layout, action bounds, timing).
POLICY_ENV_KEYS = ("features", "speed_obs_max", "a_max", "substeps", "obs_dtype")


@dataclass
class LoadedPolicy:
    """A controller ready to drive the env's array path.

    Attributes:
        policy: ``obs (N, k) -> forces (N, 1)`` float64, deterministic.
        label: short human-readable name (plots, tables).
        kind: ``"baseline"``, ``"law"`` or ``"ppo"``.
        features: optional observation features the policy expects after
            ``speed, ref_speed`` (``None``: it reads only those two columns).
        env_kwargs: env arguments the policy was trained with (PPO: ``features``,
            ``a_max``, ``substeps``, ...); an evaluation env must use them.
        spec: the string it was loaded from.
        meta: provenance (training/search config, code version), if any.
    """

    policy: Callable[[np.ndarray], np.ndarray]
    label: str
    kind: str
    features: tuple[str, ...] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    spec: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` for observations ``(N, k)``."""
        return self.policy(obs)

    def stack_key(self) -> Any:
        """The wrapped policy's lock-step stacking key (:func:`flockenv.rollout.stack_key`)."""
        key = stack_key(self.policy)
        return None if key is None else ("loaded", key)

    def stack_forces(
        self, policies: Sequence[LoadedPolicy], obs: Sequence[np.ndarray]
    ) -> list[np.ndarray]:
        """The wrapped policies' stacked forces (what their calls return, bitwise)."""
        return self.policy.stack_forces([p.policy for p in policies], obs)

    def check_env(self, env: Any) -> None:
        """The wrapped policy's ``check_env(env)``, if it has one (a baseline controller).

        Raises:
            ValueError: the controller acts for another ``v0`` than ``env``
                (``baselines.check_controller``).
        """
        check = getattr(self.policy, "check_env", None)
        if callable(check):
            check(env)


class PPOPolicy:
    """Deterministic force of an SB3 model.

    The Gaussian mean, clipped to the action bounds, times the ``action_scale`` the
    model was trained with (``run.json``).
    """

    def __init__(self, model: Any, action_scale: float = 1.0) -> None:
        self.model = model
        self.action_scale = float(action_scale)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` float64: ``action_scale`` times the clipped mean action."""
        obs = np.asarray(obs, dtype=self.model.observation_space.dtype)
        action, _ = self.model.predict(obs, deterministic=True)
        return self.action_scale * np.asarray(action, dtype=np.float64).reshape(len(obs), 1)


def _ppo_paths(path: Path) -> tuple[Path, Path]:
    """(model zip, run directory) for a run directory or a model file."""
    if path.is_dir():
        for name in ("model.zip", "final_model.zip"):
            if (path / name).exists():
                return path / name, path
        raise ValueError(f"{path}: a run directory must hold model.zip (agents/train/run.py)")
    return path, path.parent


def load_ppo(path: str | Path, v0: float = 1.0) -> LoadedPolicy:
    """Load a PPO model and the env arguments saved beside it (``run.json``)."""
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)  # inference of a small MLP: one thread is fastest here
    zip_path, run_dir = _ppo_paths(Path(path))
    model = PPO.load(zip_path, device="cpu")
    meta: dict[str, Any] = {}
    env_kwargs: dict[str, Any] = {}
    run_json = run_dir / "run.json"
    if run_json.exists():
        meta = json.loads(run_json.read_text())
        env = dict(meta.get("env") or {})
        env_kwargs = {k: env[k] for k in POLICY_ENV_KEYS if k in env}
    features = tuple(env_kwargs["features"]) if "features" in env_kwargs else None
    k = int(np.prod(model.observation_space.shape))
    if features is not None and k != 2 + len(features):
        raise ValueError(
            f"{zip_path}: the model observes {k} columns but run.json lists features "
            f"{list(features)} ({2 + len(features)} columns)"
        )
    return LoadedPolicy(
        PPOPolicy(model, float(meta.get("action_scale", 1.0))),
        label=f"PPO {run_dir.name}",
        kind="ppo",
        features=features,
        env_kwargs=env_kwargs,
        spec=str(path),
        meta=meta,
    )


def load_es(path: str | Path, v0: float = 1.0) -> LoadedPolicy:
    """The best validated incumbent (``best_x``) of an ES run folder (``summary.json``).

    The family and its options come from the run's config (in ``summary.json``); a
    family whose policies carry ``env_kwargs`` (``actor``: the PPO runs' observation
    layout) passes them on. ``best_x`` was chosen on the run's validation seeds, so only
    an evaluation on other seeds scores it (``meta`` records the choice).

    Raises:
        ValueError: the summary lacks ``best_x`` or its config.
    """
    from agents.es.fitness import make_family

    run_dir = Path(path)
    summ = json.loads((run_dir / "summary.json").read_text())
    cfg = summ.get("config") or {}
    if "best_x" not in summ or "family" not in cfg:
        raise ValueError(f"{run_dir}/summary.json: no best_x or config (not an ES run summary)")
    family = make_family(cfg["family"], cfg.get("family_options") or {})
    policy = family.policy(np.asarray(summ["best_x"], dtype=np.float64), v0)
    keys = ("generations", "converged", "stopping_reason", "best_generation", "best_validated")
    env_kwargs = dict(getattr(policy, "env_kwargs", {}) or {})
    # The observation layout, as a PPO model's run.json gives it: what `flockenv analyze`
    # probes (speed swept, the other columns at their typical in-flock values).
    features = tuple(env_kwargs["features"]) if "features" in env_kwargs else None
    return LoadedPolicy(
        policy,
        label=f"es {run_dir.name}",
        kind="es",
        features=features,
        env_kwargs=env_kwargs,
        spec=str(path),
        meta={k: summ.get(k) for k in keys},
    )


def load_policy(spec: str | Path, v0: float = 1.0) -> LoadedPolicy:
    """Load any controller (see the module docstring).

    Args:
        spec: ``baseline:...``, a law ``.json`` or a PPO run directory / ``.zip``.
        v0: nominal reference speed of the env the policy will drive.

    Raises:
        ValueError: unknown baseline or malformed spec.
        FileNotFoundError: the path does not exist.
    """
    from baselines.controllers import controller_label, make_controller

    s = str(spec)
    if s.startswith("baseline:"):
        params = parse_baseline(s)
        ctrl = make_controller(params, v0=v0)
        return LoadedPolicy(ctrl, label=controller_label(params), kind="baseline", spec=s)
    path = Path(s)
    if not path.exists():
        raise FileNotFoundError(
            f"{s!r}: no such file or directory (expected baseline:NAME:..., a law .json "
            "or a PPO run directory)"
        )
    if path.is_dir() and (path / "summary.json").is_file():
        return load_es(path, v0=v0)
    if path.suffix == ".json":
        from agents.laws import load_law

        law = load_law(path)
        if law.v0 != v0:
            law.v0 = float(v0)
        return LoadedPolicy(
            law,
            label=f"law {law.family} {path.stem}",
            kind="law",
            spec=s,
            meta=getattr(law, "meta", {}),
        )
    return load_ppo(path, v0=v0)


def describe(policy: LoadedPolicy | Mapping[str, Any]) -> str:
    """One-line description (for logs)."""
    if isinstance(policy, LoadedPolicy):
        return f"{policy.label} ({policy.kind}, features={policy.features})"
    return str(policy)
