"""Hyperparameters of the PPO and SAC agents (Stable-Baselines3), one documented dataclass each.

How PPO's were found. Starting points: SB3's defaults and the RL Zoo's settings for short-horizon
continuous control, adapted to this task's 40-step episodes: gamma close to 1 (the objective is
the undiscounted sum of per-slot secrecy SE), rollouts of whole episodes, running observation and
reward normalisation (the observation entries span very different ranges and the penalties dwarf
the per-slot SE).

The first shipped configuration (256x256 networks, 8 environments of 320 steps, minibatches of 320,
log_std_init -0.5) reached 95.5 % of BCD (seed 0) and 93.9 % (seed 1) in 1M steps, 11 min here.
One field at a time at 200k steps (seed 0) changed little: lr 1e-4 49.3 %, lr 1e-3 52.8 %,
log_std_init -1.0 55.8 % (96.0 % at 1M), gamma 0.99 46.9 %, 64x64 networks 48.1 %, against the
baseline's 50.5 %. Its weak point was speed: its gradient updates cost ~0.47 ms per sample on one
CPU thread, eight times the environment's step, so a faster environment barely shortened training.

The present configuration trades network size for steps: 64x64 networks cost a fifth as much per
sample, which lets 64 environments (one batched native vector environment) and twice the steps run
in a third of the time. Rollouts stay 2,560 steps (one episode per environment), minibatches are 640
(``python scripts/tune_ppo.py`` at 2M steps, % of BCD, best feasible grading, 4 min per run on the
AMD EPYC of sessions 1-3):

===============================  ========================  ===========================
variant                          seeds                     best feasible % of BCD
===============================  ========================  ===========================
shipped (log_std_init -1.0)      0, 1, 2                   98.0, 96.4, 96.5
log_std_init -0.5                0, 1, 2, 3                85.4, 97.3, 97.5, 97.5
minibatch 1280, lr 1e-3 (1M)     0                         83.2
===============================  ========================  ===========================

With log_std_init -0.5 one seed in four settled in a worse schedule (85 %); less initial
exploration avoided it on the seeds tried there. On an Intel Xeon, eight seeds of the shipped
configuration gave 74.1-98.0 % (mean 92.4 %) of that BCD, 73.0-96.4 % of the multi-start BCD's
6.3455 (``models/ppo/seed_table.md``): one settled 10 points lower, one kept overspending U's budget
and kept an early feasible evaluation. The spread over seeds is wider
than these first runs showed; compare variants over many seeds, on one machine. Most runs reach
~95 % of BCD by 1-1.5M steps but meet U's horizontal budget only later (they overspend it by a few
per cent before), hence 2M steps.
SAC has not been swept: on two CPU cores its gradient steps make it ~100 steps/s (four environments,
one update per vector step), so one 300k-step run takes about an hour.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = ["PPOConfig", "SACConfig", "PREVIOUS_PPO_CHANGES", "ALGORITHMS", "config_for"]


def _check_fields(config, prefix: str, ranges: dict[str, tuple[str, float, float | None]]) -> None:
    """Validate a configuration's fields: ``ranges`` maps a field to ``(kind, low, high)``, kind ``int`` (an integer
    >= low), ``pos`` (a finite number > low), ``closed`` (low <= x <= high), ``half`` (low < x <= high) or ``real``
    (any finite number); ``net_arch`` must be a non-empty sequence of positive integers, booleans true or false.
    A bad value is a ValueError naming ``prefix.field`` (train.py's flag ``--prefix.field``) and the allowed range."""
    for f in dataclasses.fields(config):
        name, value = f.name, getattr(config, f.name)
        where = f"{prefix}.{name}"
        if name == "net_arch":
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise ValueError(f"{where}: must be a list of layer widths (integers >= 1), got {value!r}")
            value = tuple(value)
            if not value or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in value):
                raise ValueError(f"{where}: must be a non-empty list of layer widths (integers >= 1), got "
                                 f"{list(value)}")
            object.__setattr__(config, name, value)
            continue
        if f.type in ("bool", bool):
            if not isinstance(value, bool):
                raise ValueError(f"{where}: must be true or false, got {value!r}")
            continue
        kind, low, high = ranges[name]
        if kind == "int":
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{where}: must be an integer >= {low:g}, got {value!r}")
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where}: must be a finite number, got {value!r}")
        top = math.inf if high is None else high
        ok = {"pos": value > low, "closed": low <= value <= top, "half": low < value <= top, "real": True}[kind]
        if not ok:
            if kind == "pos" or high is None:
                allowed = f"> {low:g}" if kind == "pos" else f">= {low:g}"
            else:
                allowed = f"in [{low:g}, {high:g}]" if kind == "closed" else f"in ({low:g}, {high:g}]"
            raise ValueError(f"{where}: must be {allowed}, got {value!r}")
        object.__setattr__(config, name, float(value))


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings (``stable_baselines3.PPO`` keyword arguments plus the network shape).

    ``rollout_size`` fixes the data of one update whatever the number of environments: SB3's
    ``n_steps`` (steps per environment) is ``rollout_size // n_envs``, so ``--n-envs`` only changes
    how the steps are collected. With the default 64 environments a rollout is one whole 40-slot
    episode of each.
    """

    default_timesteps: ClassVar[int] = 2_000_000  # train.py's budget: ~4 min on 2 CPU cores
    default_n_envs: ClassVar[int] = 64  # one batched native vector environment (agents.factory: native from 16)

    learning_rate: float = 3e-4  # Adam's step size (constant unless anneal_lr)
    anneal_lr: bool = False  # decay the step size linearly to zero over the run (CleanRL's anneal_lr)
    rollout_size: int = 2_560  # environment steps per update, all environments together
    batch_size: int = 640  # minibatch size of the gradient steps
    n_epochs: int = 10  # passes over each rollout
    gamma: float = 0.995  # ~undiscounted over 40 slots: the objective is the plain sum
    gae_lambda: float = 0.95  # GAE's lambda
    clip_range: float = 0.2  # PPO's clipping of the probability ratio
    ent_coef: float = 0.0  # weight of the entropy bonus
    vf_coef: float = 0.5  # weight of the value loss
    max_grad_norm: float = 0.5  # gradient clipping norm
    net_arch: tuple[int, ...] = (64, 64)  # hidden layer widths of the policy and value networks (separate)
    log_std_init: float = -1.0  # initial log standard deviation of the Gaussian policy
    fused_adam: bool = True  # torch's fused Adam kernel: the same update rule, ~8 % faster updates on CPU
    gd_set: bool = False  # the GDs as a set of tokens (agents.gd_set; --backend jax, EnvConfig.observe_scenario)
    token_width: int = 32  # with gd_set: the token encoder's width

    def __post_init__(self) -> None:
        _check_fields(self, "ppo", {"learning_rate": ("pos", 0, None), "rollout_size": ("int", 1, None),
                                    "batch_size": ("int", 1, None), "n_epochs": ("int", 1, None),
                                    "gamma": ("half", 0, 1), "gae_lambda": ("closed", 0, 1),
                                    "clip_range": ("pos", 0, None), "ent_coef": ("closed", 0, None),
                                    "vf_coef": ("closed", 0, None), "max_grad_norm": ("pos", 0, None),
                                    "log_std_init": ("real", 0, None), "token_width": ("int", 1, None)})

    def sb3_kwargs(self, n_envs: int) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.PPO`` for training on ``n_envs`` environments."""
        d = dataclasses.asdict(self)
        net, log_std, fused = d.pop("net_arch"), d.pop("log_std_init"), d.pop("fused_adam")
        d.pop("token_width")
        if d.pop("gd_set"):
            raise ValueError("ppo.gd_set: the GD-set network trains with --backend jax only (agents.jax_ppo); SB3's "
                             "PPO trains the MLP")
        n_steps = max(d.pop("rollout_size") // n_envs, 1)
        if d.pop("anneal_lr"):  # SB3 calls it with the fraction of the learn() call's steps still to come
            from stable_baselines3.common.utils import LinearSchedule

            d["learning_rate"] = LinearSchedule(self.learning_rate, 0.0, 1.0)
        return {**d, "n_steps": n_steps, "batch_size": min(self.batch_size, n_steps * n_envs),
                "policy_kwargs": {"net_arch": list(net), "log_std_init": log_std, "optimizer_kwargs": {"fused": fused}}}


@dataclass(frozen=True)
class SACConfig:
    """SAC settings (``stable_baselines3.SAC`` keyword arguments plus the network shape).

    One gradient step per vector step of ``default_n_envs`` environments (4 transitions per update):
    with one environment SAC runs ~40 steps/s on one CPU thread, with four ~140.
    """

    default_timesteps: ClassVar[int] = 300_000  # train.py's budget: about an hour on 2 busy CPU cores
    default_n_envs: ClassVar[int] = 4

    learning_rate: float = 3e-4  # Adam's step size of the actor, the critics and the entropy weight
    buffer_size: int = 300_000  # transitions kept in the replay buffer
    learning_starts: int = 2_000  # steps of random play before the first update
    batch_size: int = 256  # transitions per gradient step
    tau: float = 0.005  # Polyak step of the target critics
    gamma: float = 0.995  # discount factor
    train_freq: int = 1  # vector steps between updates
    gradient_steps: int = 1  # gradient steps per update
    net_arch: tuple[int, ...] = (256, 256)  # hidden layer widths of the actor and the critics

    def __post_init__(self) -> None:
        _check_fields(self, "sac", {"learning_rate": ("pos", 0, None), "buffer_size": ("int", 1, None),
                                    "learning_starts": ("int", 0, None), "batch_size": ("int", 1, None),
                                    "tau": ("half", 0, 1), "gamma": ("half", 0, 1), "train_freq": ("int", 1, None),
                                    "gradient_steps": ("int", 1, None)})

    def sb3_kwargs(self, n_envs: int) -> dict[str, Any]:
        """Keyword arguments of ``stable_baselines3.SAC`` (the same for any ``n_envs``)."""
        d = dataclasses.asdict(self)
        net = d.pop("net_arch")
        return {**d, "policy_kwargs": {"net_arch": list(net)}}


#: The changes from :class:`PPOConfig` to the configuration shipped before it (see the module docstring),
#: kept for comparisons: ``dataclasses.replace(PPOConfig(), **PREVIOUS_PPO_CHANGES)``.
PREVIOUS_PPO_CHANGES = {"net_arch": (256, 256), "batch_size": 320, "log_std_init": -0.5, "fused_adam": False}

ALGORITHMS = {"ppo": PPOConfig, "sac": SACConfig}


def config_for(algo: str) -> PPOConfig | SACConfig:
    """The default configuration of ``algo`` ('ppo' or 'sac')."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algo: must be one of {sorted(ALGORITHMS)}, got {algo!r}")
    return ALGORITHMS[algo]()
