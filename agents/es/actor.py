r"""The ``actor`` family: the PPO runs' actor network, searched by ES as one shared policy.

"Same network, same task": the family is the deterministic actor of
:class:`agents.ctde.MaskedActorPolicy` as a PPO training config builds it -- its inputs
(the env's ``features``, the columns ``actor_features`` leaves visible, the
``obs_norm: snapshots`` standardisation), its ``net_arch`` with SB3's ``tanh``
activations, its linear action head and its ``action_scale`` -- so that group-level ES
and per-bird PPO optimise the same function class on the same observations.

The policy of a parameter vector ``x`` (:class:`ActorNet`, numpy, picklable) is

.. math::

    z = m \odot (o - c) / s, \qquad h_1 = \tanh(W_1 z + b_1), \quad \dots, \quad
    F = a_{\rm scale} \, (W_{\rm out} h_L + b_{\rm out}),

with ``o`` the observation row of a bird (columns ``speed, ref_speed, *features``),
``c, s`` the per-column center and scale of
:func:`agents.train.config.observation_standardisation` (the training flocks' warm-start
rows; ``obs_norm: none``: ``c = 0``, ``s = 1``), ``m`` the actor mask and
``a_scale`` the config's ``action_scale`` (force units per action unit). This is SB3's
deterministic action (the Gaussian's mean) times the action scale; the env clips the
force to ``a_max`` as it clips PPO's (SB3 clips the action to ``a_max / action_scale``
first: the same force). The critic, ``log_std`` and gSDE parameters are not part of the
actor and are not searched.

Parameters are packed layer by layer as ``W`` (row-major, ``(out, in)`` as torch's
``nn.Linear.weight``) then ``b``, so a trained PPO actor's
``mlp_extractor.policy_net`` and ``action_net`` weights map onto ``x`` one to one
(:func:`actor_shapes`).

**Start.** ``zero``: the hidden layers at SB3's initialisation scheme (orthogonal,
gain ``sqrt(2)``, zero biases), drawn by NumPy from ``SeedSequence(0)`` (not torch's
draw), and the action head zero, so the start is zero force. A linear start is not
offered for this family (its hidden features depend on every input).

Choice: the network computes in float32, as PPO's torch forward does (float64 costs
twice as much at N = 1024, where the forward pass of this 4801-parameter network is
most of a decision's time), with NumPy's matrix products rather than torch's, so it is
the same function, not a bitwise copy of a torch model's outputs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flockenv.config import ConfigError

#: The PPO training config whose actor the family reproduces by default: the flock_v1
#: run with standardised inputs (configs/train/flock_v1_impulse_drift_norm.yaml).
DEFAULT_TRAIN_CONFIG = "configs/train/flock_v1_impulse_drift_norm.yaml"
#: Env arguments of the PPO runs that the actor's observations depend on (as
#: :data:`agents.policies.POLICY_ENV_KEYS`).
ACTOR_ENV_KEYS = ("features", "speed_obs_max", "a_max", "substeps", "obs_dtype")


def actor_shapes(n_in: int, net_arch: Sequence[int]) -> list[tuple[int, int]]:
    """``(out, in)`` of every layer of ``n_in -> net_arch... -> 1``."""
    dims = [int(n_in), *[int(h) for h in net_arch], 1]
    return [(dims[i + 1], dims[i]) for i in range(len(dims) - 1)]


def unpack(
    x: np.ndarray,
    shapes: Sequence[tuple[int, int]],
    what: str = "actor",
    detail: str | None = None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """``x`` as ``[(W, b), ...]`` (module docstring's packing; the ``mlp`` family's too).

    Args:
        x: packed parameters.
        shapes: ``(out, in)`` of every layer (:func:`actor_shapes`).
        what, detail: the family and its architecture in the error message (default
            detail: the layers).

    Raises:
        ValueError: ``x`` has the wrong length for ``shapes``.
    """
    out, i = [], 0
    for o, n in shapes:
        w = x[i : i + o * n].reshape(o, n)
        i += o * n
        out.append((w, x[i : i + o]))
        i += o
    if i != len(x):
        detail = f"layers {list(shapes)}" if detail is None else detail
        raise ValueError(f"{what}: {len(x)} parameters, expected {i} for {detail}")
    return out


class ActorNet:
    """The actor of one parameter vector (module docstring); picklable.

    Args:
        x: packed parameters.
        shapes: :func:`actor_shapes`.
        center, scale, mask: per observation column.
        action_scale: force per action unit.
        env_kwargs: the env arguments its runs need (the PPO runs' observation layout).
    """

    def __init__(
        self,
        x: np.ndarray,
        shapes: Sequence[tuple[int, int]],
        center: Sequence[float],
        scale: Sequence[float],
        mask: Sequence[float],
        action_scale: float,
        env_kwargs: dict[str, Any],
    ) -> None:
        self.x = np.asarray(x, dtype=np.float64).copy()
        # float32, weights stored transposed and contiguous: one BLAS call per layer.
        self.layers = [
            (np.ascontiguousarray(w.T, dtype=np.float32), b.astype(np.float32))
            for w, b in unpack(self.x, shapes)
        ]
        self.center = np.asarray(center, dtype=np.float32)
        # Masked columns are multiplied by 0 after the shift: fold mask / scale into one.
        gain = np.asarray(mask, dtype=np.float64) / np.asarray(scale, dtype=np.float64)
        self.gain = gain.astype(np.float32)
        self.action_scale = float(action_scale)
        self.env_kwargs = dict(env_kwargs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Forces ``(N, 1)`` from observations ``(N, k)``."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 2 or obs.shape[1] != len(self.center):
            raise ValueError(
                f"actor: observations of shape {obs.shape}, expected (N, {len(self.center)}) "
                f"(columns speed, ref_speed, {self.env_kwargs.get('features')})"
            )
        h = (obs - self.center) * self.gain
        for wt, b in self.layers[:-1]:
            h = np.tanh(h @ wt + b)
        wt, b = self.layers[-1]
        return self.action_scale * (h @ wt + b).astype(np.float64)


@dataclass
class ActorFamily:
    """The PPO actor of a training config (module docstring).

    Args:
        train_config: the PPO training YAML whose actor is reproduced.
        center, scale: the input standardisation (``None``: computed from the training
            config as PPO computes it; given, e.g. to reuse a run's ``run.json`` values).
    """

    train_config: str = DEFAULT_TRAIN_CONFIG
    center: list | None = None
    scale: list | None = None
    name: str = "actor"
    net_arch: tuple = field(init=False)
    mask: list = field(init=False)
    action_scale: float = field(init=False)
    env_kwargs: dict = field(init=False)

    def __post_init__(self) -> None:
        from agents.ctde import actor_mask
        from agents.train.config import load_config, observation_standardisation

        cfg = load_config(self.train_config)
        kwargs = dict(cfg.ppo_kwargs.get("policy_kwargs") or {})
        arch = kwargs.get("net_arch", [64, 64])
        if isinstance(arch, dict):  # SB3's {pi: [...], vf: [...]}: the actor's part
            arch = arch.get("pi", [])
        if "activation_fn" in kwargs:
            raise ConfigError(
                f"{self.train_config}: ppo.policy_kwargs.activation_fn is set; the actor "
                "family reproduces SB3's default tanh networks only"
            )
        env0 = cfg.env_configs()[0]
        feats = list(env0.features)
        self.net_arch = tuple(int(h) for h in arch)
        self.mask = actor_mask(feats, cfg.actor_features)
        self.action_scale = float(cfg.action_scale)
        env = env0.to_dict()
        self.env_kwargs = {k: env[k] for k in ACTOR_ENV_KEYS if k in env}
        self.env_kwargs["features"] = feats
        k = 2 + len(feats)
        if (self.center is None) != (self.scale is None):
            raise ConfigError("actor family: give both center and scale, or neither")
        if self.center is None:
            if cfg.obs_norm == "snapshots":
                self.center, self.scale = observation_standardisation(cfg)
            else:
                self.center, self.scale = [0.0] * k, [1.0] * k
        self.center = [float(v) for v in self.center]
        self.scale = [float(v) for v in self.scale]
        if len(self.center) != k or len(self.scale) != k:
            raise ConfigError(
                f"actor family: center/scale have {len(self.center)}/{len(self.scale)} "
                f"entries; the observation has {k} columns"
            )

    @property
    def shapes(self) -> list[tuple[int, int]]:
        """``(out, in)`` of every layer."""
        return actor_shapes(2 + len(self.env_kwargs["features"]), self.net_arch)

    @property
    def dim(self) -> int:
        """Number of parameters."""
        return sum(o * n + o for o, n in self.shapes)

    def x0(self, start: str) -> np.ndarray:
        """``zero``: SB3-style orthogonal hidden layers, zero action head (zero force).

        Raises:
            ConfigError: another start (``linear`` is not offered for this family).
        """
        if start != "zero":
            raise ConfigError(f"start={start!r}: the actor family starts from 'zero' only")
        rng = np.random.default_rng(np.random.SeedSequence(0))
        parts = []
        for o, n in self.shapes[:-1]:
            a = rng.standard_normal((max(o, n), min(o, n)))
            q, r = np.linalg.qr(a)
            q = q * np.sign(np.diag(r))  # a uniformly distributed orthogonal matrix
            w = q if o >= n else q.T
            parts += [math.sqrt(2.0) * w[:o, :n].ravel(), np.zeros(o)]
        o, n = self.shapes[-1]
        return np.concatenate([*parts, np.zeros(o * n + o)])

    def policy(self, x: np.ndarray, v0: float) -> ActorNet:
        """The network of ``x`` (its observations are already in units of ``v0``)."""
        del v0
        return ActorNet(
            x, self.shapes, self.center, self.scale, self.mask, self.action_scale, self.env_kwargs
        )

    def describe(self, x: np.ndarray) -> dict[str, Any]:
        """Architecture, inputs and parameters."""
        return {
            "family": "actor",
            "train_config": self.train_config,
            "net_arch": list(self.net_arch),
            "columns": ["speed", "ref_speed", *self.env_kwargs["features"]],
            "mask": list(self.mask),
            "center": list(self.center),
            "scale": list(self.scale),
            "action_scale": self.action_scale,
            "env": dict(self.env_kwargs),
            "params": [float(v) for v in x],
        }


__all__ = ["ACTOR_ENV_KEYS", "DEFAULT_TRAIN_CONFIG", "ActorFamily", "ActorNet", "actor_shapes"]
