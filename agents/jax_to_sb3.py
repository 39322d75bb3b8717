"""A compiled PPO run (:mod:`agents.jax_ppo`) as an SB3 agent folder: the same networks in an SB3 ``PPO`` and the same
normalisation in a ``VecNormalize``, saved by :func:`agents.agent.save_agent`, so that ``evaluate.py``, the reports,
ensembles and re-scoring treat a JAX agent exactly as an SB3 one (issue #23).

The JAX trainer's networks are SB3's ``MlpPolicy`` layer for layer (separate policy and value MLPs, a state-independent
log standard deviation), so :class:`SB3Mirror` copies weights (a flax kernel ``[in, out]`` is a torch weight
``[out, in]`` transposed); the observation moments go to ``VecNormalize.obs_rms``, the return moments to ``ret_rms``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uav_secure_env import Scenario

__all__ = ["SB3Mirror", "save_jax_agent"]


class SB3Mirror:
    """An SB3 ``PPO`` and ``VecNormalize`` (one environment of ``scenario``) that :meth:`load` fills with one seed's
    :class:`~agents.jax_ppo.TrainState`: built once, refilled at every grading. ``tensorboard``: a folder for the
    model's logger (SB3's TensorBoard format), else a logger that writes nothing."""

    def __init__(self, config, scenario: Scenario, env_config=None, tensorboard: Path | None = None):
        from stable_baselines3 import PPO
        from stable_baselines3.common.logger import configure

        from .factory import make_vec_env

        self.config = config
        self.venv = make_vec_env(scenario, n_envs=1, seed=0, normalize=True, gamma=config.gamma, config=env_config)
        self.model = PPO("MlpPolicy", self.venv, device="cpu", **config.sb3_kwargs(1))
        self.model.set_logger(configure(str(tensorboard), ["tensorboard"]) if tensorboard else configure(None, []))
        self._names = set(self.model.policy.state_dict())

    def load(self, state, num_timesteps: int) -> None:
        """Copy ``state``'s networks and moments in; the model counts ``num_timesteps``."""
        import torch

        layers = len(self.config.net_arch)
        actor, critic = state.actor["params"], state.critic["params"]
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

    def close(self) -> None:
        self.venv.close()


def save_jax_agent(folder: str | Path, state, config, scenario: Scenario, settings: dict[str, Any],
                   env_config=None, num_timesteps: int = 0) -> Path:
    """Write ``folder`` as an SB3 agent folder (:func:`agents.agent.save_agent`: all or nothing) from one seed's
    state; ``settings`` gain ``"backend": "jax"``."""
    from .agent import save_agent

    mirror = SB3Mirror(config, scenario, env_config)
    try:
        mirror.load(state, num_timesteps)
        return save_agent(folder, mirror.model, mirror.venv, scenario, {**settings, "backend": "jax"})
    finally:
        mirror.close()
