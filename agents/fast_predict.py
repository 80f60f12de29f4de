"""Deterministic actions of an SB3 actor-critic model (PPO, A2C) without SB3's per-call overhead.

The benchmark and the validation episodes ask a policy for an action every second. SB3's `predict` walks every
module to set eval mode and builds the action distribution on each call (~1.4 ms for 20 observations with gSDE),
to return its mode. `DeterministicActions.predict(obs, deterministic=True)` computes that mode directly:
features -> actor latent -> `action_net` -> tanh when the policy squashes (gSDE with squash_output), then SB3's
own rescaling (`unscale_action`) or clip to the action space, the same torch operations in the same order (the
project's BoundedMeanPolicy keeps its bound inside `action_net`), so the
actions are bit for bit SB3's (tests/test_fast_predict.py). Anything else (stochastic actions, other policy
classes, non-Box spaces) goes to the model's own `predict`. `deterministic_actions(policy)` is what the episode
scorers (agents/validation.py, agents/held_out.py) and the agent loader call: the wrapper for an eligible SB3
model, anything else (rules, wrapped models) unchanged.
"""

from __future__ import annotations

import numpy as np


def _eligible(model) -> bool:
    from gymnasium import spaces
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    from .bounded_policy import BoundedMeanPolicy

    policy = getattr(model, "policy", None)
    return (type(policy) in (ActorCriticPolicy, BoundedMeanPolicy) and isinstance(policy.action_space, spaces.Box)
            and isinstance(policy.observation_space, spaces.Box) and len(policy.observation_space.shape) == 1
            and isinstance(policy.action_dist, DiagGaussianDistribution | StateDependentNoiseDistribution)
            and isinstance(policy.pi_features_extractor, FlattenExtractor))


class DeterministicActions:
    """`model` with a fast deterministic `predict` (same signature and result as SB3's); every other attribute is
    the model's."""

    def __init__(self, model):
        self.model, self.fast = model, _eligible(model)

    def __getattr__(self, name: str):
        if name == "model" or name.startswith("__"):   # not set yet (unpickling, copying): no recursion
            raise AttributeError(name)
        return getattr(self.model, name)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        if not (deterministic and self.fast):
            return self.model.predict(observation, state=state, episode_start=episode_start,
                                      deterministic=deterministic)
        import torch as th

        policy = self.model.policy
        if policy.training:
            policy.set_training_mode(False)   # as SB3's predict does; a no-op walk saved when already in eval
        obs = np.asarray(observation)
        n_obs = policy.observation_space.shape[0]
        if obs.shape[-1:] != (n_obs,) or obs.ndim > 2:   # SB3's predict raises its own error on it
            return self.model.predict(observation, state=state, episode_start=episode_start, deterministic=True)
        vectorized = obs.ndim == 2
        with th.no_grad():
            tensor = th.as_tensor(obs.reshape(-1, n_obs), device=policy.device).float()
            latent_pi = policy.mlp_extractor.forward_actor(policy.pi_features_extractor(tensor))
            actions = policy.action_net(latent_pi)
            if policy.squash_output:
                actions = th.tanh(actions)
        actions = actions.cpu().numpy().reshape((-1, *policy.action_space.shape))
        if policy.squash_output:
            actions = policy.unscale_action(actions)
        else:
            actions = np.clip(actions, policy.action_space.low, policy.action_space.high)
        return (actions if vectorized else actions.squeeze(axis=0)), None


def deterministic_actions(policy):
    """`DeterministicActions(policy)` for an eligible SB3 model; any other policy (a rule, a wrapped model) as it
    is."""
    return policy if isinstance(policy, DeterministicActions) or not _eligible(policy) else DeterministicActions(policy)
