"""An environment of K GDs seen as one of ``k_max`` (issue #24): the compiled environment's padding, for one env.

:class:`PadGDs` wraps :class:`~uav_secure_env.env.DualUAVSecureEnv` so that a policy built for ``k_max`` GDs (the
padded observation and action of :class:`~uav_secure_env.jax_env.DualUAVSecureJaxEnv` with ``k_max``) plays a
scenario of any K <= ``k_max``: observations are padded by :func:`~uav_secure_env.transition.pad_observation` (the
padded GDs' entries zero, as the compiled environment shows them), actions unpadded by
:func:`~uav_secure_env.transition.unpad_action` (the padded GDs' scores dropped; they could never be scheduled).
The episode, its rewards, ``info`` and :meth:`episode_plan` are the inner environment's.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import actions, transition
from .env import DualUAVSecureEnv, observation_bounds, observation_layout

__all__ = ["PadGDs", "padded_spaces"]


def padded_spaces(env: DualUAVSecureEnv, k_max: int) -> tuple[spaces.Box, spaces.Box]:
    """The observation and action spaces of ``env`` padded to ``k_max`` GDs (its position bounds)."""
    cfg = env.config
    layout = observation_layout(k_max, cfg.residual_to != "none", cfg.observe_scenario)
    low, high = observation_bounds(layout, env._position_bound)
    return (spaces.Box(low, high, dtype=np.float32),
            spaces.Box(-1.0, 1.0, (actions.action_size(k_max),), dtype=np.float32))


class PadGDs(gym.Wrapper):
    """``env`` (K GDs) with the observation and action of ``k_max`` GDs (module docstring)."""

    def __init__(self, env: DualUAVSecureEnv, k_max: int):
        super().__init__(env)
        inner = env.unwrapped
        k = inner.scenario.n_gds
        if isinstance(k_max, bool) or not isinstance(k_max, (int, np.integer)) or k_max < k:
            raise ValueError(f"k_max: must be an integer >= the scenario's K = {k}, got {k_max!r}")
        self.k, self.k_max = k, int(k_max)
        self.observation_space, self.action_space = padded_spaces(inner, self.k_max)
        self._index = transition.pad_index(k, self.k_max, inner.config.residual_to != "none",
                                           inner.config.observe_scenario)  # made once: pad() runs every step

    def pad(self, observation: np.ndarray) -> np.ndarray:
        """:func:`~uav_secure_env.transition.pad_observation` of ``observation``."""
        return transition.pad_placed(observation, self._index, self.observation_space.shape[0])

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        if self.env.unwrapped.scenario.n_gds != self.k:
            raise ValueError("PadGDs: the scenario's K changed at the reset; wrap an environment of each K")
        return self.pad(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(transition.unpad_action(action, self.k, self.k_max))
        return self.pad(obs), reward, terminated, truncated, info
