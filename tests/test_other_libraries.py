"""The environment through an RL library other than SB3: TorchRL (``torchrl``, in the ``dev`` extra).

``test_torchrl_wrapper_*`` checks that TorchRL's ``GymEnv`` wraps ``DualUAVSecure-v0`` faithfully
(``check_env_specs``, episode end, the same rewards as Gymnasium). ``test_torchrl_ppo_*`` trains
PPO with TorchRL's own pieces (``ProbabilisticActor``, ``ValueOperator``, ``GAE``, ``ClipPPOLoss``)
for 30 iterations of 16 episodes (7,680 steps, 10 to 20 s on 2 cores) on the small scenario and
checks that it learns; ``train_ppo`` below is a worked example of the README's TorchRL section.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs import GymEnv
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type
from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)

ENV_ID = "DualUAVSecure-v0"


# ---------------------------------------------------------------------------- the wrapper
def test_torchrl_wrapper_passes_check_env_specs(small):
    env = GymEnv(ENV_ID, scenario=small)
    check_env_specs(env, seed=0)  # raises if reset/step outputs disagree with the specs
    gym_env = gym.make(ENV_ID, scenario=small)
    assert env.observation_spec["observation"].shape == gym_env.observation_space.shape
    assert env.action_spec.shape == gym_env.action_space.shape
    assert np.allclose(env.action_spec.space.low.numpy(), -1.0) and np.allclose(env.action_spec.space.high.numpy(), 1.0)
    env.close()


def test_torchrl_wrapper_ends_episodes_and_keeps_rewards(small):
    """A rollout stops at the N-th slot with ``terminated``, and its rewards equal Gymnasium's for the same actions."""
    torch.manual_seed(0)
    env = GymEnv(ENV_ID, scenario=small)
    env.set_seed(0)
    td = env.rollout(1000)  # random actions from the action spec; stops at the first done
    assert td.batch_size == torch.Size([small.n_slots])
    assert bool(td["next", "terminated"][-1]) and not bool(td["next", "truncated"][-1])
    assert not td["next", "done"][:-1].any()

    gym_env = gym.make(ENV_ID, scenario=small)
    gym_env.reset(seed=0)
    rewards = [gym_env.step(a.numpy())[1] for a in td["action"]]
    assert np.allclose(td["next", "reward"].squeeze(-1).numpy(), rewards, rtol=1e-5, atol=1e-6)
    env.close()


# ---------------------------------------------------------------------------- PPO with TorchRL
class GaussianPolicyNet(nn.Module):
    """Mean from an MLP, state-independent log standard deviation (as SB3's PPO); the env clips to [-1, 1]."""

    def __init__(self, n_obs: int, n_act: int, log_std: float = -0.5):
        super().__init__()
        self.mean = MLP(in_features=n_obs, out_features=n_act, num_cells=[64, 64], activation_class=nn.Tanh)
        self.log_std = nn.Parameter(torch.full((n_act,), log_std))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.mean(obs)
        return loc, self.log_std.exp().expand_as(loc)


def episode_return(env, policy=None) -> float:
    """Undiscounted return of one episode; ``policy=None`` plays uniform random actions."""
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return env.rollout(1000, policy)["next", "reward"].sum().item()


def train_ppo(scenario, *, iterations: int = 30, episodes: int = 16, seed: int = 0, lr: float = 1e-3) -> dict:
    """Clip-PPO on ``DualUAVSecure-v0`` from TorchRL's building blocks; returns the learning history."""
    torch.manual_seed(seed)
    env = GymEnv(ENV_ID, scenario=scenario)
    env.set_seed(seed)
    n_obs, n_act = env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1]

    actor = ProbabilisticActor(
        TensorDictModule(GaussianPolicyNet(n_obs, n_act), in_keys=["observation"], out_keys=["loc", "scale"]),
        spec=env.action_spec, in_keys=["loc", "scale"], distribution_class=IndependentNormal, return_log_prob=True)
    critic = ValueOperator(MLP(in_features=n_obs, out_features=1, num_cells=[64, 64], activation_class=nn.Tanh),
                           in_keys=["observation"])
    advantage = GAE(gamma=0.99, lmbda=0.95, value_network=critic, average_gae=True)
    loss_module = ClipPPOLoss(actor, critic, clip_epsilon=0.2, entropy_coeff=1e-3, critic_coeff=0.5,
                              loss_critic_type="smooth_l1", normalize_advantage=True)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=lr)

    history = {"train_return": [], "critic_loss": [], "initial_return": episode_return(env, actor)}
    for _ in range(iterations):
        # Collection: whole episodes, sampled (RANDOM) actions; batch is [episodes, N slots].
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            batch = torch.stack([env.rollout(1000, actor) for _ in range(episodes)])
            advantage(batch)  # writes "advantage" and "value_target" along the time dimension
        history["train_return"].append(batch["next", "reward"].sum(-2).mean().item())
        flat, critic_losses = batch.reshape(-1), []
        for _epoch in range(4):
            for idx in torch.randperm(flat.numel()).split(64):
                losses = loss_module(flat[idx])
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(loss_module.parameters(), 0.5)
                optimizer.step()
                critic_losses.append(losses["loss_critic"].item())
        history["critic_loss"].append(float(np.mean(critic_losses)))

    history["final_return"] = episode_return(env, actor)  # deterministic: the Gaussian's mean
    torch.manual_seed(seed + 1000)
    history["random_returns"] = [episode_return(env) for _ in range(10)]
    history["steps"] = iterations * episodes * int(batch.shape[-1])
    env.close()
    return history


@pytest.fixture(scope="module")
def ppo_run(small):
    start = time.perf_counter()
    history = train_ppo(small, seed=0)
    history["seconds"] = time.perf_counter() - start
    return history


def test_torchrl_ppo_beats_random_policy(ppo_run):
    random_mean = float(np.mean(ppo_run["random_returns"]))
    # Random play pays about 28 bps/Hz of penalties here; 7,680 steps of PPO remove most of them.
    assert ppo_run["final_return"] > random_mean + 8.0, (ppo_run["final_return"], ppo_run["random_returns"])
    assert ppo_run["final_return"] > ppo_run["initial_return"] + 8.0, (ppo_run["initial_return"],
                                                                      ppo_run["final_return"])


def test_torchrl_ppo_learning_curve_improves(ppo_run):
    returns, critic = ppo_run["train_return"], ppo_run["critic_loss"]
    assert len(returns) == 30 and ppo_run["steps"] == 30 * 16 * 16
    assert np.mean(returns[-5:]) > np.mean(returns[:5]) + 5.0, returns
    assert np.mean(critic[-5:]) < 0.5 * np.mean(critic[:5]), critic
