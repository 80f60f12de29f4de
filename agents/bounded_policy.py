"""An SB3 actor-critic policy whose Gaussian mean is bounded: `mean = mean_bound * tanh(raw)`.

Why: with the env's actions in [-1, 1], a heater's "full power" and "off" are the edges. SB3's clipped Gaussian lets
the mean run past an edge (the preheat agents' mean reached +3 with std 0.4: every sample clipped to full power),
and the tanh-squashed gSDE Gaussian saturates the same way in its pre-tanh space (the v4 `all` agent at 25 degC:
battery-heater pre-tanh mean +6.4, std 0.13, every sampled action 1.000). Either way no sampled action differs from
"full power", the advantage of heating less is never seen, and the policy stays there. Here the mean stays within
+-mean_bound (just past the edge, so "full power" and "off" are still the deterministic actions) and the state-
independent std has a floor (`min_std`), so a share of the samples always lies inside the range: at mean = 1.2 and
std 0.3, 25 % of the samples heat less than full power. Without the floor PPO shrank the std (0.37 -> 0.11 in 1 M
decisions on preheat) and the trap came back at the "off" edge (-20 degC: mean -1.18, 6 % of the samples above off).

Measured (docs/training.md, "A bounded mean against the heat-for-nothing floor"): on preheat the bound removes the
25 degC trap but the agents heat less at -20 degC, or collapse to "off" with the floor at 0.3; on `all` the policy
is unsaturated at 25 degC and still heats. No shipped agent uses it; it is an option for agent configs.

Everything else is SB3's ActorCriticPolicy with a DiagGaussian (use_sde=False, squash_output=False): actions are
clipped to the space before the env, log-probabilities are of the unclipped sample, as for MlpPolicy.
"""

from __future__ import annotations

import math

import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

MEAN_BOUND_DEFAULT = 1.2   # action units: 1.0 is the space's edge
MIN_STD_DEFAULT = 0.3      # action units


class BoundedTanh(nn.Module):
    """x -> bound * tanh(x) (no parameters)."""

    def __init__(self, bound: float):
        super().__init__()
        self.bound = float(bound)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.bound * th.tanh(x)


class BoundedMeanPolicy(ActorCriticPolicy):
    """ActorCriticPolicy with `action_net = Sequential(Linear, BoundedTanh(mean_bound))` and the Gaussian's std
    floored at `min_std` (see the module docstring). `mean_bound` > 1 and `min_std` > 0 in action units; needs
    use_sde=False (a plain DiagGaussian)."""

    def __init__(self, *args, mean_bound: float = MEAN_BOUND_DEFAULT, min_std: float = MIN_STD_DEFAULT, **kwargs):
        if kwargs.get("use_sde"):
            raise ValueError("BoundedMeanPolicy bounds a plain Gaussian's mean: use_sde must be False")
        if not mean_bound > 1.0:
            raise ValueError(f"mean_bound = {mean_bound!r}: must exceed 1 (the action space's edge), so the "
                             "edges stay reachable as deterministic actions")
        if not min_std > 0.0:
            raise ValueError(f"min_std = {min_std!r}: must be > 0 (the floor that keeps samples off the edges)")
        self.mean_bound, self.min_std = float(mean_bound), float(min_std)
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)   # the Linear keeps SB3's init (gain 0.01) and is in the optimizer already
        self.action_net = nn.Sequential(self.action_net, BoundedTanh(self.mean_bound))

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor):
        log_std = th.clamp(self.log_std, min=math.log(self.min_std))   # no gradient below the floor
        return self.action_dist.proba_distribution(self.action_net(latent_pi), log_std)

    def _get_constructor_parameters(self) -> dict:
        return {**super()._get_constructor_parameters(), "mean_bound": self.mean_bound, "min_std": self.min_std}


# config name -> class: `policy = "BoundedMeanPolicy"` in an agent config's [ppo] table
PROJECT_POLICIES = {"BoundedMeanPolicy": BoundedMeanPolicy}
