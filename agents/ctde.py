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
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class MaskedFlatten(BaseFeaturesExtractor):
    """Flatten, then multiply by a fixed 0/1 mask (a buffer, not a parameter)."""

    def __init__(self, observation_space: spaces.Box, mask: Sequence[float]) -> None:
        k = int(spaces.utils.flatdim(observation_space))
        if len(mask) != k:
            raise ValueError(f"actor_mask: expected {k} entries (one per column), got {len(mask)}")
        super().__init__(observation_space, k)
        self.register_buffer("mask", torch.as_tensor([float(m) for m in mask]))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """``flatten(obs) * mask``."""
        return torch.flatten(observations, start_dim=1) * self.mask


class MaskedActorPolicy(ActorCriticPolicy):
    """Actor sees ``obs * actor_mask``; critic sees ``obs * critic_mask``.

    Args:
        actor_mask: one 0/1 per observation column (1: the actor sees it); default all.
        critic_mask: the same for the critic; default all.
        *args, **kwargs: as ``ActorCriticPolicy`` (``share_features_extractor`` is
            forced to ``False``).
    """

    def __init__(
        self,
        *args: Any,
        actor_mask: Sequence[float] | None = None,
        critic_mask: Sequence[float] | None = None,
        **kwargs: Any,
    ):
        kwargs["share_features_extractor"] = False
        super().__init__(*args, **kwargs)
        k = int(spaces.utils.flatdim(self.observation_space))
        self.actor_mask = [1.0] * k if actor_mask is None else [float(m) for m in actor_mask]
        self.critic_mask = [1.0] * k if critic_mask is None else [float(m) for m in critic_mask]
        # The flatten extractors have no parameters: swapping them after the
        # optimizer was built leaves the optimizer's parameter list intact.
        self.pi_features_extractor = MaskedFlatten(self.observation_space, self.actor_mask)
        self.vf_features_extractor = MaskedFlatten(self.observation_space, self.critic_mask)
        self.features_extractor = self.pi_features_extractor

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_mask"] = self.actor_mask
        data["critic_mask"] = self.critic_mask
        data.pop("share_features_extractor", None)
        return data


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
