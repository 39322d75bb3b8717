"""Hyperparameters of the PPO and SAC agents (Stable-Baselines3), one documented dataclass each.

How they were found. Starting points: SB3's defaults and the RL Zoo's settings for short-horizon
continuous control, adapted to this task's 40-step episodes: gamma close to 1 (the objective is
the undiscounted sum of per-slot secrecy SE), rollouts of whole episodes (n_steps 320 = 8 episodes
per environment), running observation and reward normalisation (the observation entries span very
different ranges and the penalties dwarf the per-slot SE). Then ``python scripts/tune_ppo.py``
changed one PPO field at a time on the default scenario (seed 0, native vector env, 8 envs) and
graded the deterministic policy against BCD every 20k steps (best feasible ASSE, % of BCD):

=============  =========================  =====================
variant        200k steps (~2.4 min)      1M steps
=============  =========================  =====================
baseline       50.5 (44.8 feasible)       95.5 (feasible)
lr 1e-4        49.3 (none feasible)
lr 1e-3        52.8 (52.8)
log_std -1.0   55.8 (55.8)                96.0 (feasible)
gamma 0.99     46.9 (46.0)
net 64x64      48.1 (none feasible)
=============  =========================  =====================

No variant beat the baseline by more than the spread between seeds (seed 0: 95.5 %, seed 1:
93.9 % at 1M), so the baseline stays; ``log_std_init = -1.0`` (less initial exploration) learns
fastest early and is the first thing to try with a smaller budget. SAC has not been swept: on
two CPU cores its gradient steps make it ~100 steps/s (four environments, one update per vector
step), so one 300k-step run takes about an hour.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = ["PPOConfig", "SACConfig", "ALGORITHMS", "config_for"]


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings (``stable_baselines3.PPO`` keyword arguments plus the network shape)."""

    default_timesteps: ClassVar[int] = 1_000_000  # train.py's budget: ~11 min on 2 CPU cores
    default_n_envs: ClassVar[int] = 8

    learning_rate: float = 3e-4
    n_steps: int = 320  # per environment: 8 whole episodes of 40 slots, 2,560 steps per update with 8 envs
    batch_size: int = 320
    n_epochs: int = 10
    gamma: float = 0.995  # ~undiscounted over 40 slots: the objective is the plain sum
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (256, 256)
    log_std_init: float = -0.5

    def sb3_kwargs(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        net, log_std = d.pop("net_arch"), d.pop("log_std_init")
        return {**d, "policy_kwargs": {"net_arch": list(net), "log_std_init": log_std}}


@dataclass(frozen=True)
class SACConfig:
    """SAC settings (``stable_baselines3.SAC`` keyword arguments plus the network shape).

    One gradient step per vector step of ``default_n_envs`` environments (4 transitions per update):
    with one environment SAC runs ~40 steps/s on one CPU thread, with four ~140.
    """

    default_timesteps: ClassVar[int] = 300_000  # train.py's budget: about an hour on 2 busy CPU cores
    default_n_envs: ClassVar[int] = 4

    learning_rate: float = 3e-4
    buffer_size: int = 300_000
    learning_starts: int = 2_000
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.995
    train_freq: int = 1
    gradient_steps: int = 1
    net_arch: tuple[int, ...] = (256, 256)

    def sb3_kwargs(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        net = d.pop("net_arch")
        return {**d, "policy_kwargs": {"net_arch": list(net)}}


ALGORITHMS = {"ppo": PPOConfig, "sac": SACConfig}


def config_for(algo: str) -> PPOConfig | SACConfig:
    """The default configuration of ``algo`` ('ppo' or 'sac')."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo: must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    return ALGORITHMS[algo]()
