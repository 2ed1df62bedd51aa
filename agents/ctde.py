r"""Centralised critic, decentralised actor for SB3's PPO (``MaskedActorPolicy``).

The team reward depends on the group speed ``s`` (drift penalty) and on ``xi``,
which a bird's local observation cannot tell. A value function of local features
alone then explains little of the return, and PPO's advantages are mostly noise
shared by all birds. The usual remedy in cooperative MARL (centralised training
with decentralised execution, as in MAPPO) is a critic that sees global state
while the actor, which is what gets deployed and analysed, sees only local
features. The critic may also be denied the local features: a value function
of a bird's own speed, trained on a reward that does not depend on it, still
learns its correlation with the group speed, and bootstrapping through that
dependence can credit each bird for its own speed change. A critic of the
global features alone gives every bird of a flock the same advantage: the
unbiased (but noisy) team gradient. Measured on the flock task (README, "Does
learning find marginal control?"): the choice made no difference there -- both
critics let PPO's force bias random-walk (-0.0062 vs -0.0064 after 2.5e6 steps).

:class:`MaskedActorPolicy` is SB3's ``ActorCriticPolicy`` with separate feature
extractors, each of which multiplies the observation by a fixed 0/1 mask
(``actor_mask``, ``critic_mask``; default: all ones). Columns masked for the actor
(e.g. the global ``mean_speed`` and ``polarization`` features) cannot influence the
action -- exactly, since their inputs are zero whatever their values (tested); the
same holds for the critic's value. The
layer sizes are unchanged (a column of zeros just carries no information), so the
policy is saved and loaded by SB3 like any other (``PPO.load`` imports this class).

Optionally both extractors standardise the observation with fixed per-column constants
(``obs_center``, ``obs_scale``; the trainer's ``obs_norm: snapshots`` takes them from the
training flocks' warm-start states, :func:`snapshot_standardisation`). The speed column
varies by ~0.1 around 1 and the neighbour count by ~1 around 7: raw, a restoring force of
the paper's size needs a slope of ~10 action units per unit of ``|v|/v0`` from weights
initialised for O(1) inputs, while the constant columns dominate the first layer.

**Exploration shared by a flock** (``noise_groups``; the trainer's ``exploration:
flock``). With gSDE (``ppo.use_sde``; Raffin, Kober & Stulp, CoRL 2021) a bird's
exploration noise is ``latent(obs) @ W``, a linear function of the actor's last hidden
layer with a random matrix ``W`` drawn every ``sde_sample_freq`` steps. SB3 draws one
``W`` per slot, i.e. per bird. Given ``noise_groups`` (one group id per slot: its flock),
one ``W`` is drawn per group and shared by its slots, so all birds of a flock explore the
same perturbation of the law while ``W`` is held: parameter-space noise for the whole
flock (Plappert et al., ICLR 2018). That moves the team reward by O(1), where each
bird's independent noise moves it by O(1/N). PPO's log-probabilities stay SB3's
per-bird ones (its gSDE approximation already ignores that ``W`` is held over time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class MaskedFlatten(BaseFeaturesExtractor):
    """Flatten, optionally standardise, then multiply by a fixed 0/1 mask (buffers).

    With ``center`` and ``scale`` (one per column) the output is
    ``(flatten(obs) - center) / scale * mask``: fixed constants, not running statistics,
    so the saved policy maps raw observations to forces by itself. Without them it is
    ``flatten(obs) * mask`` (and the module has no such buffers: older saved policies
    load unchanged).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        mask: Sequence[float],
        center: Sequence[float] | None = None,
        scale: Sequence[float] | None = None,
    ) -> None:
        k = int(spaces.utils.flatdim(observation_space))
        if len(mask) != k:
            raise ValueError(f"actor_mask: expected {k} entries (one per column), got {len(mask)}")
        super().__init__(observation_space, k)
        self.register_buffer("mask", torch.as_tensor([float(m) for m in mask]))
        self.standardise = center is not None or scale is not None
        if self.standardise:
            center, scale = check_standardisation(center, scale, k)
            self.register_buffer("center", torch.as_tensor(center, dtype=torch.float32))
            self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """``(flatten(obs) - center) / scale * mask`` (without standardisation: ``* mask``)."""
        x = torch.flatten(observations, start_dim=1)
        if self.standardise:
            x = (x - self.center) / self.scale
        return x * self.mask


def check_standardisation(
    center: Sequence[float] | None, scale: Sequence[float] | None, k: int
) -> tuple[list[float], list[float]]:
    """``center`` and ``scale`` as lists of ``k`` finite numbers (``scale > 0``).

    Raises:
        ValueError: one is missing, has the wrong length, or a bad value (naming it).
    """
    if center is None or scale is None:
        raise ValueError("obs_center and obs_scale: give both or neither")
    c, s = [float(v) for v in center], [float(v) for v in scale]
    for name, vals in (("obs_center", c), ("obs_scale", s)):
        if len(vals) != k:
            raise ValueError(f"{name}: expected {k} entries (one per column), got {len(vals)}")
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"{name}: {vals}: every entry must be finite")
    if not all(v > 0 for v in s):
        raise ValueError(f"obs_scale: {s}: every entry must be > 0")
    return c, s


class MaskedActorPolicy(ActorCriticPolicy):
    """Actor sees ``obs * actor_mask``; critic sees ``obs * critic_mask``.

    Args:
        actor_mask: one 0/1 per observation column (1: the actor sees it); default all.
        critic_mask: the same for the critic; default all.
        obs_center, obs_scale: optional per-column constants; both networks then see
            ``(obs - obs_center) / obs_scale`` (before the masks; :class:`MaskedFlatten`).
        *args, **kwargs: as ``ActorCriticPolicy`` (``share_features_extractor`` is
            forced to ``False``).
    """

    def __init__(
        self,
        *args: Any,
        actor_mask: Sequence[float] | None = None,
        critic_mask: Sequence[float] | None = None,
        obs_center: Sequence[float] | None = None,
        obs_scale: Sequence[float] | None = None,
        **kwargs: Any,
    ):
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)
        k = int(spaces.utils.flatdim(self.observation_space))
        self.actor_mask = [1.0] * k if actor_mask is None else [float(m) for m in actor_mask]
        self.critic_mask = [1.0] * k if critic_mask is None else [float(m) for m in critic_mask]
        self.obs_center = None if obs_center is None else [float(v) for v in obs_center]
        self.obs_scale = None if obs_scale is None else [float(v) for v in obs_scale]
        # The flatten extractors have no parameters: swapping them after the
        # optimizer was built leaves the optimizer's parameter list intact.
        norm = (self.obs_center, self.obs_scale)
        self.pi_features_extractor = MaskedFlatten(self.observation_space, self.actor_mask, *norm)
        self.vf_features_extractor = MaskedFlatten(self.observation_space, self.critic_mask, *norm)
        self.features_extractor = self.pi_features_extractor
        #: Slot -> exploration group (a ``(n_slots,)`` int64 tensor), or ``None``: SB3's
        #: gSDE, one matrix per slot. Set by the trainer for each run (and after a
        #: resume); not saved with the policy, which does not need it to act.
        self.noise_groups: torch.Tensor | None = None

    def reset_noise(self, n_envs: int = 1) -> None:
        """Draw new gSDE exploration matrices: one per group of ``noise_groups``, else per slot.

        With ``noise_groups`` set and ``n_envs`` equal to its length (the rollout's
        call), ``exploration_matrices[s]`` is the matrix of slot ``s``'s group, so the
        slots of one group get the same noise function. Any other call (SB3 also
        resets the noise for its training minibatches, whose noise it does not use)
        draws one matrix per row, as SB3 does.
        """
        groups = self.noise_groups
        if groups is None or n_envs != groups.shape[0]:
            super().reset_noise(n_envs)
            return
        super().reset_noise(int(groups.max()) + 1)
        dist = self.action_dist
        dist.exploration_matrices = dist.exploration_matrices[groups]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_mask"] = self.actor_mask
        data["critic_mask"] = self.critic_mask
        if self.obs_center is not None:
            data["obs_center"] = self.obs_center
            data["obs_scale"] = self.obs_scale
        data.pop("share_features_extractor", None)
        return data


def snapshot_standardisation(
    observations: Sequence[Any], floor: float = 1e-6
) -> tuple[list[float], list[float]]:
    """Per-column ``center`` (median) and ``scale`` of pooled observation rows.

    ``scale`` is half the 16--84 % quantile range (the standard deviation of a Gaussian,
    robust to the clipped tails), or the standard deviation where that range is 0 (an
    integer column with one dominant value); a column that does not vary at all
    (``ref_speed`` = 1) gets scale 1, so it passes shifted to 0.

    Args:
        observations: arrays ``(n_b, k)`` (e.g. the reset observations of each training
            flock over several seeds).
        floor: scales below this count as "does not vary".
    """
    import numpy as np

    rows = np.concatenate([np.asarray(o, dtype=np.float64) for o in observations])
    center = np.median(rows, axis=0)
    q16, q84 = np.quantile(rows, [0.16, 0.84], axis=0)
    scale = 0.5 * (q84 - q16)
    scale = np.where(scale > floor, scale, rows.std(axis=0))
    scale = np.where(scale > floor, scale, 1.0)
    return center.tolist(), scale.tolist()


def actor_mask(features: Sequence[str], actor_features: Sequence[str] | None) -> list[float]:
    """0/1 mask over the columns ``speed, ref_speed, *features`` for the actor.

    Args:
        features: the env's optional features, in order.
        actor_features: the optional features the actor may see (``None``: all);
            ``speed`` and ``ref_speed`` are always visible.

    Raises:
        ValueError: an actor feature that the env does not observe.
    """
    if actor_features is None:
        return [1.0] * (2 + len(features))
    return [1.0, 1.0] + column_mask(features, actor_features, "actor_features")[2:]


def column_mask(features: Sequence[str], visible: Sequence[str], what: str) -> list[float]:
    """0/1 mask over ``speed, ref_speed, *features``: 1 for the columns named in ``visible``.

    Raises:
        ValueError: a name that is not a column of the observation.
    """
    columns = ["speed", "ref_speed", *features]
    unknown = sorted(set(visible) - set(columns))
    if unknown:
        raise ValueError(f"{what} {unknown} are not observed by the env (columns={columns})")
    return [1.0 if c in visible else 0.0 for c in columns]
