"""Stable-Baselines3 on the native vector environment: an adapter from Gymnasium's VectorEnv API to SB3's VecEnv."""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uav_secure_env import Scenario
from uav_secure_env.vector_env import DualUAVSecureVectorEnv

__all__ = ["SB3VectorEnv"]


class SB3VectorEnv(VecEnv):
    """SB3's ``VecEnv`` over one :class:`~uav_secure_env.vector_env.DualUAVSecureVectorEnv`.

    It behaves like ``DummyVecEnv([Monitor(gym.make("DualUAVSecure-v0")) ...])`` seeded with
    ``seed + i``: an ended episode's last observation is in ``infos[i]["terminal_observation"]``,
    the environment is reset in the same step (SB3's convention), ``"TimeLimit.truncated"`` is set
    and ``infos[i]["episode"]`` carries the Monitor's ``r``, ``l`` and ``t``. The per-slot physics
    and reward components stay in the vector environment's batched info (``last_infos``), which
    costs nothing to keep; SB3 does not read them.
    """

    def __init__(self, scenario: Scenario | None, num_envs: int, **env_kwargs: Any):
        self.venv = DualUAVSecureVectorEnv(num_envs, scenario=scenario, autoreset_mode=AutoresetMode.DISABLED,
                                           **env_kwargs)
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(num_envs)
        self._lengths = np.zeros(num_envs, dtype=np.int64)
        self._start = time.time()
        self.last_infos: dict[str, Any] = {}

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.venv.reset(seed=seeds)
        obs = np.ascontiguousarray(obs)  # C order, as DummyVecEnv's buffer (torch's matmul rounds by layout)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, self.last_infos = self.venv.step(self._actions)
        obs = np.ascontiguousarray(obs)  # C order, as DummyVecEnv's buffer (torch's matmul rounds by layout)
        dones = terminated | truncated
        self._returns += rewards
        self._lengths += 1
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": bool(t and not d)}
                                       for t, d in zip(truncated, terminated)]
        if dones.any():
            elapsed = round(time.time() - self._start, 6)
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["episode"] = {"r": round(float(self._returns[i]), 6), "l": int(self._lengths[i]), "t": elapsed}
            first, _ = self.venv.reset(options={"reset_mask": dones})
            obs[dones] = first[dones]
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ---------------------------------------------------------------- per-environment access
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector environment's attribute, once per requested environment (they share it)."""
        value = self.render_mode if attr_name == "render_mode" else getattr(self.venv, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"set_attr({attr_name!r}): the environments of SB3VectorEnv share one batched state; "
                             f"set attributes on .venv instead")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise AttributeError(f"env_method({method_name!r}): SB3VectorEnv has no per-environment objects; call "
                             f"methods on .venv (the batched DualUAVSecureVectorEnv) instead")

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
