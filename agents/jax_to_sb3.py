"""A compiled PPO run (:mod:`agents.jax_ppo`) as an SB3 agent folder: the same networks in an SB3 ``PPO`` and the same
normalisation in a ``VecNormalize``, saved by :func:`agents.agent.save_agent`, so that ``evaluate.py``, the reports,
ensembles and re-scoring treat a JAX agent exactly as an SB3 one (issue #23).

The JAX trainer's networks are SB3's ``MlpPolicy`` layer for layer (separate policy and value MLPs, a state-independent
log standard deviation), so :class:`SB3Mirror` copies weights (a flax kernel ``[in, out]`` is a torch weight
``[out, in]`` transposed); the observation moments go to ``VecNormalize.obs_rms``, the return moments to ``ret_rms``.
With ``PPOConfig.gd_set`` the networks are :mod:`agents.gd_set`'s, in an SB3 ``PPO`` of
:class:`~agents.gd_set.GDSetPolicy` over one environment padded to ``k_max`` GDs
(:class:`~uav_secure_env.padded_env.PadGDs`), copied layer for layer by name (:func:`set_weights`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uav_secure_env import Scenario

__all__ = ["SB3Mirror", "save_jax_agent", "set_weights"]


def set_weights(actor, critic, layers: int) -> dict[str, np.ndarray]:
    """:class:`~agents.gd_set.GDSetPolicy`'s parameter names -> the flax ``SetActor`` / ``SetCritic`` params (a flax
    kernel ``[in, out]`` as a torch weight ``[out, in]``)."""
    out = {}

    def dense(prefix: str, tree) -> None:
        out[f"{prefix}.weight"] = np.asarray(tree["kernel"]).T
        out[f"{prefix}.bias"] = np.asarray(tree["bias"])

    for net, tree in (("actor", actor), ("critic", critic)):
        enc = tree["encoder"]
        for i in range(2):
            dense(f"mlp_extractor.{net}.token.{i}", enc[f"token_{i}"])
        for i in range(layers):
            dense(f"mlp_extractor.{net}.trunk.{i}", enc[f"trunk_{i}"])
    for name in ("fixed", "query", "key"):
        dense(f"action_net.head.{name}", actor[name])
    dense("value_net", critic["value"])
    out["log_std"] = np.asarray(actor["log_std"])
    return out


class SB3Mirror:
    """An SB3 ``PPO`` and ``VecNormalize`` (one environment of ``scenario``) that :meth:`load` fills with one seed's
    :class:`~agents.jax_ppo.TrainState`: built once, refilled at every grading. ``tensorboard``: a folder for the
    model's logger (SB3's TensorBoard format), else a logger that writes nothing."""

    def __init__(self, config, scenario: Scenario, env_config=None, tensorboard: Path | None = None,
                 k_max: int | None = None):
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import configure

        from .factory import make_vec_env

        self.config = config
        if config.gd_set:
            from dataclasses import replace

            from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

            from uav_secure_env import DualUAVSecureEnv
            from uav_secure_env.padded_env import PadGDs

            from .gd_set import GDSetPolicy

            k_max = scenario.n_gds if k_max is None else k_max
            self.venv = VecNormalize(DummyVecEnv([lambda: PadGDs(DualUAVSecureEnv(scenario, config=env_config),
                                                                 k_max)]),
                                     norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=config.gamma)
            kwargs = replace(config, gd_set=False).sb3_kwargs(1)
            kwargs["policy_kwargs"].update(k_max=k_max, residual=env_config is not None and
                                           env_config.residual_to != "none", token_width=config.token_width)
            self.model = PPO(GDSetPolicy, self.venv, device="cpu", **kwargs)
        else:
            self.venv = make_vec_env(scenario, n_envs=1, seed=0, normalize=True, gamma=config.gamma,
                                     config=env_config)
            self.model = PPO("MlpPolicy", self.venv, device="cpu", **config.sb3_kwargs(1))
        self.model.set_logger(configure(str(tensorboard), ["tensorboard"]) if tensorboard else configure(None, []))
        self._names = set(self.model.policy.state_dict())

    def load(self, state, num_timesteps: int) -> None:
        """Copy ``state``'s networks and moments in; the model counts ``num_timesteps``."""
        import torch

        layers = len(self.config.net_arch)
        actor, critic = state.actor["params"], state.critic["params"]
        if self.config.gd_set:
            weights = set_weights(actor, critic, layers)
        else:
            weights = self._mlp_weights(actor, critic, layers)
        if set(weights) != self._names:
            raise ValueError(f"net_arch: the SB3 policy's parameters {sorted(self._names ^ set(weights))} have no "
                             f"JAX counterpart")
        with torch.no_grad():
            for name, param in self.model.policy.named_parameters():
                param.copy_(torch.from_numpy(np.array(weights[name], dtype=np.float32)))
        for rms, moments in ((self.venv.obs_rms, state.obs_moments), (self.venv.ret_rms, state.return_moments)):
            rms.mean = np.asarray(moments.mean, dtype=np.float64).copy()
            rms.var = np.asarray(moments.var, dtype=np.float64).copy()
            rms.count = float(moments.count)
        self.model.num_timesteps = int(num_timesteps)

    @staticmethod
    def _mlp_weights(actor, critic, layers: int) -> dict[str, np.ndarray]:
        """SB3's ``MlpPolicy`` names of the JAX MLPs' weights."""
        weights = {}
        for i in range(layers):
            for net, tree in (("policy_net", actor), ("value_net", critic)):
                weights[f"mlp_extractor.{net}.{2 * i}.weight"] = np.asarray(tree[f"Dense_{i}"]["kernel"]).T
                weights[f"mlp_extractor.{net}.{2 * i}.bias"] = np.asarray(tree[f"Dense_{i}"]["bias"])
        weights["action_net.weight"] = np.asarray(actor[f"Dense_{layers}"]["kernel"]).T
        weights["action_net.bias"] = np.asarray(actor[f"Dense_{layers}"]["bias"])
        weights["value_net.weight"] = np.asarray(critic[f"Dense_{layers}"]["kernel"]).T
        weights["value_net.bias"] = np.asarray(critic[f"Dense_{layers}"]["bias"])
        weights["log_std"] = np.asarray(actor["log_std"])
        return weights

    def close(self) -> None:
        self.venv.close()


def save_jax_agent(folder: str | Path, state, config, scenario: Scenario, settings: dict[str, Any],
                   env_config=None, num_timesteps: int = 0, k_max: int | None = None) -> Path:
    """Write ``folder`` as an SB3 agent folder (:func:`agents.agent.save_agent`: all or nothing) from one seed's
    state; ``settings`` gain ``"backend": "jax"`` (and, for a GD-set policy padded to ``k_max`` GDs, ``k_max``)."""
    from .agent import K_MAX_KEY, save_agent

    mirror = SB3Mirror(config, scenario, env_config, k_max=k_max)
    padded = {K_MAX_KEY: k_max} if config.gd_set and k_max is not None else {}
    try:
        mirror.load(state, num_timesteps)
        return save_agent(folder, mirror.model, mirror.venv, scenario, {**settings, "backend": "jax", **padded})
    finally:
        mirror.close()
