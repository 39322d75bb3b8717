"""CleanRL-style single-file PPO on the native vector DualUAVSecure-v0, written for Gymnasium 1.x's vector API.

    python examples/cleanrl_ppo.py --total-timesteps 200000
    python examples/cleanrl_ppo.py --autoreset-mode next-step --seed 1
    python examples/cleanrl_ppo.py --scenario my_scenario.json --help

It prints one line per update: the global step, steps per second and the mean (undiscounted) return
of the episodes that finished in that update. On the paper scenario the initial policy scores about
-41 (mostly the R_min shortfall penalty of the last step, then energy overruns and interference);
the return reaches about -1 after 300k steps (~30 s on two CPU cores) and +4 to +5 after the
default 1M steps (~1.5-2.5 min). The BCD baseline's plan scores about +6.3.

At the end it grades the deterministic policy (the Gaussian's mean) against BCD with
``uav_secure_env.benchmark.grade`` on the scenario it trained on and on the ``val`` suite (``--grade-on``; a
suite of another K is skipped with a note) and prints one line each: feasible plans and % of BCD (the
benchmark's number, not the training return). ``--save-agent DIR`` writes the policy as an agent folder in the
weights-only format (``agents.weights.save_gaussian_mlp``) that ``python evaluate.py DIR --suite test`` grades.

It follows CleanRL's ``ppo_continuous_action.py``: a Gaussian policy with a state-independent
log-std, GAE, the clipped surrogate and minibatch epochs. The part that differs is the vector API.
``gym.make_vec(..., vectorization_mode="vector_entry_point")`` gives the project's batched
environment, which returns a batch of rewards and done flags per step with the autoreset mode you
choose:

* ``same-step`` (``AutoresetMode.SAME_STEP``): the step that ends an episode already returns the
  next episode's first observation (the last one is in ``info["final_obs"]``). Every step is a real
  transition.
* ``next-step`` (``AutoresetMode.NEXT_STEP``, Gymnasium's default): the step *after* a done resets
  that environment, ignores its action and returns reward 0. That step is not a transition of
  either episode: it is kept out of the episode returns and out of the PPO loss (``real`` below),
  and GAE does not bootstrap across it (the ``dones`` of the step before cut it off); it still counts
  in ``global_step``. CleanRL's stock script reads episode returns from Gymnasium 0.29's list-style
  ``info["final_info"]``, which Gymnasium 1.x's NEXT_STEP vector environments no longer return, so
  it logs none.

The default rollout is one whole episode per environment (N steps, N + 1 with next-step): GAE then
never bootstraps from the critic in mid-episode, which learnt markedly faster here than rollouts
that cut episodes (either mode).

Episode returns are counted here, per environment, from the raw rewards of the real steps
(``gymnasium.wrappers.vector.RecordEpisodeStatistics`` gives the same in both modes); the optional
observation and reward normalisation are done here too, since Gymnasium 1.x's vector observation
wrappers (``NormalizeObservation`` included) refuse SAME_STEP environments. Truncated episodes (only a
time limit of your own, ``max_episode_steps``, truncates: the registered spec has none) are bootstrapped
from the value of their last observation.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass
from typing import Literal

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import tyro
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.utils import RunningMeanStd
from torch.distributions.normal import Normal

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)


@dataclass
class Args:
    env_id: str = "DualUAVSecure-v0"
    """the environment id (its vector entry point is used)"""
    scenario: str | None = None
    """a scenario JSON (``uav_secure_env.Scenario.load``); default: the paper's Table III"""
    autoreset_mode: Literal["same-step", "next-step"] = "same-step"
    """Gymnasium's autoreset mode of the vector environment"""
    seed: int = 0
    """seed of the environments, the policy and numpy"""
    torch_deterministic: bool = True
    """``torch.backends.cudnn.deterministic``"""
    cuda: bool = False
    """train on CUDA if it is available (the small networks gain little)"""
    threads: int = 1
    """torch CPU threads (small networks run fastest on one)"""
    total_timesteps: int = 1_000_000
    """environment steps of the whole run, all environments together"""
    num_envs: int = 64
    """environments stepped as one batch"""
    num_steps: int | None = None
    """steps per environment per rollout; default: one episode, N (N + 1 with next-step, whose reset step takes one)"""
    learning_rate: float = 3e-4
    """Adam's learning rate"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to zero"""
    gamma: float = 0.995
    """discount factor (the objective is the undiscounted sum over the N slots)"""
    gae_lambda: float = 0.95
    """GAE's lambda"""
    num_minibatches: int = 4
    """minibatches per epoch"""
    update_epochs: int = 10
    """epochs over each rollout"""
    clip_coef: float = 0.2
    """the surrogate clipping coefficient"""
    ent_coef: float = 0.0
    """coefficient of the entropy bonus"""
    vf_coef: float = 0.5
    """coefficient of the value loss"""
    max_grad_norm: float = 0.5
    """gradient clipping norm"""
    init_log_std: float = -1.0
    """initial log standard deviation of the policy"""
    norm_obs: bool = False
    """normalise observations with running statistics (they come scaled to about [-3, 3]; off learnt faster)"""
    norm_reward: bool = True
    """scale rewards by the running std of the discounted return"""
    grade_on: tuple[str, ...] = ("scenario", "val")
    """after training, grade the deterministic policy against BCD on these: ``scenario`` (the one trained on), a
    suite name (``val``, ``test``, ``paper``) or a folder of scenario JSONs; ``--grade-on`` alone: none"""
    save_agent: str | None = None
    """write the trained policy here as an agent folder (weights only) that ``evaluate.py`` grades"""


def layer_init(layer: nn.Linear, std: float = np.sqrt(2), bias_const: float = 0.0) -> nn.Linear:
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int, init_log_std: float):
        super().__init__()
        self.critic = nn.Sequential(layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)),
                                    nn.Tanh(), layer_init(nn.Linear(64, 1), std=1.0))
        self.actor_mean = nn.Sequential(layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(), layer_init(nn.Linear(64, 64)),
                                        nn.Tanh(), layer_init(nn.Linear(64, act_dim), std=0.01))
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), init_log_std))

    def get_value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).flatten()

    def get_action_and_value(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        probs = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = probs.sample()  # the environment clips it to [-1, 1]
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.get_value(x)


def make_env(args: Args, **kwargs) -> gym.vector.VectorEnv:
    """The project's natively vectorised environment in the chosen autoreset mode; ``kwargs``: more of its arguments."""
    scenario = uav_secure_env.Scenario.load(args.scenario) if args.scenario else None
    mode = AutoresetMode.SAME_STEP if args.autoreset_mode == "same-step" else AutoresetMode.NEXT_STEP
    return gym.make_vec(args.env_id, num_envs=args.num_envs, vectorization_mode="vector_entry_point",
                        scenario=scenario, autoreset_mode=mode, **kwargs)


def gae(rewards, values, dones, next_value, gamma: float, gae_lambda: float):
    """Advantages and returns of a ``[T, B]`` rollout; ``dones[t]``: the episode ended with step t, so
    neither the value nor the advantage of step t + 1 (the next episode's, or NEXT_STEP's reset step) flows back."""
    advantages = torch.zeros_like(rewards)
    last = 0.0
    for t in reversed(range(rewards.shape[0])):
        following = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        nonterminal = 1.0 - dones[t]
        delta = rewards[t] + gamma * following * nonterminal - values[t]
        advantages[t] = last = delta + gamma * gae_lambda * nonterminal * last
    return advantages, advantages + values


def train(args: Args, log: dict | None = None) -> list[tuple[int, float]]:
    """Train; return ``(global_step, mean return of the episodes finished in that update)`` per update
    with finished episodes. ``log``, if given, receives ``"episodes"``: ``(global_step, env, return,
    length)`` of every finished episode, and ``"samples"``: the real transitions of each update."""
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(args.threads)
    device = torch.device("cuda" if torch.cuda.is_available() and args.cuda else "cpu")

    envs = make_env(args)
    next_step = args.autoreset_mode == "next-step"
    # by default rollouts of whole episodes: GAE then never bootstraps from the critic in mid-episode
    T, B = args.num_steps or envs.unwrapped.scenarios[0].n_slots + int(next_step), args.num_envs
    num_updates = args.total_timesteps // (T * B)
    obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim, args.init_log_std).to(device)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    obs_rms, ret_rms = RunningMeanStd(shape=(obs_dim,)), RunningMeanStd(shape=())

    def normalize(o: np.ndarray) -> torch.Tensor:
        if args.norm_obs:
            o = np.clip((o - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -10.0, 10.0)
        return torch.as_tensor(o, dtype=torch.float32, device=device)

    obs = torch.zeros((T, B, obs_dim), device=device)
    actions = torch.zeros((T, B, act_dim), device=device)
    logprobs, rewards, dones, values, real = (torch.zeros((T, B), device=device) for _ in range(5))

    global_step, start_time, history = 0, time.time(), []
    next_obs, _ = envs.reset(seed=args.seed)
    obs_rms.update(next_obs)
    next_real = np.ones(B, dtype=bool)  # False where the coming step is NEXT_STEP's reset step
    ep_return, ep_length, discounted = np.zeros(B), np.zeros(B, dtype=int), np.zeros(B)
    for update in range(1, num_updates + 1):
        if args.anneal_lr:
            optimizer.param_groups[0]["lr"] = (1.0 - (update - 1.0) / num_updates) * args.learning_rate
        finished = []
        for step in range(T):
            global_step += B
            obs[step] = normalize(next_obs)
            real[step] = torch.as_tensor(next_real, dtype=torch.float32)
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(obs[step])
            values[step], actions[step], logprobs[step] = value, action, logprob
            next_obs, reward, terminated, truncated, info = envs.step(action.cpu().numpy())
            done = terminated | truncated

            # episode statistics: the raw rewards of the real steps (a reset step's reward is 0 anyway)
            ep_return += np.where(next_real, reward, 0.0)
            ep_length += next_real
            for i in np.flatnonzero(done):
                finished.append(ep_return[i])
                if log is not None:
                    log.setdefault("episodes", []).append((global_step, int(i), float(ep_return[i]),
                                                           int(ep_length[i])))
            ep_return[done], ep_length[done] = 0.0, 0

            # reward scaling by the running std of the discounted return, counted over real steps
            if args.norm_reward:
                discounted = np.where(next_real, discounted * args.gamma + reward, discounted)
                if next_real.any():
                    ret_rms.update(discounted[next_real])
                discounted[done] = 0.0
                reward = reward / np.sqrt(ret_rms.var + 1e-8)
            reward = torch.as_tensor(reward, dtype=torch.float32, device=device)
            cut_off = truncated & ~terminated
            if cut_off.any():  # bootstrap a truncated episode from its last observation
                final = info["final_obs"][cut_off] if not next_step else next_obs[cut_off]
                with torch.no_grad():
                    last_value = agent.get_value(normalize(np.stack(list(final))))
                reward[torch.as_tensor(cut_off)] += args.gamma * last_value
            rewards[step], dones[step] = reward, torch.as_tensor(done, dtype=torch.float32)
            obs_rms.update(next_obs)
            next_real = ~done if next_step else np.ones(B, dtype=bool)

        with torch.no_grad():
            next_value = agent.get_value(normalize(next_obs))
        advantages, returns = gae(rewards, values, dones, next_value, args.gamma, args.gae_lambda)

        # flatten, keeping the real transitions only (NEXT_STEP's reset steps are no transitions)
        keep = real.reshape(-1).bool()
        b_obs, b_actions = obs.reshape(-1, obs_dim)[keep], actions.reshape(-1, act_dim)[keep]
        b_logprobs, b_advantages = logprobs.reshape(-1)[keep], advantages.reshape(-1)[keep]
        b_returns, b_values = returns.reshape(-1)[keep], values.reshape(-1)[keep]
        n = b_obs.shape[0]
        if log is not None:
            log.setdefault("samples", []).append(n)
        for epoch in range(args.update_epochs):
            for mb in torch.randperm(n, device=device).tensor_split(args.num_minibatches):
                if len(mb) < 2:  # (its advantages need a std; only in tiny rollouts)
                    continue
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb], b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                mb_adv = b_advantages[mb]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg_loss = torch.max(-mb_adv * ratio,
                                    -mb_adv * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()
                v_clipped = b_values[mb] + torch.clamp(newvalue - b_values[mb], -args.clip_coef, args.clip_coef)
                v_loss = 0.5 * torch.max((newvalue - b_returns[mb]) ** 2, (v_clipped - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + args.vf_coef * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        sps = int(global_step / (time.time() - start_time))
        if finished:
            history.append((global_step, float(np.mean(finished))))
        mean = f"{np.mean(finished):9.3f}" if finished else "        -"
        print(f"update {update:4d}/{num_updates}  global_step={global_step:8d}  SPS={sps:6d}  "
              f"episodes={len(finished):4d}  mean_return={mean}", flush=True)
    scenario = envs.unwrapped.scenarios[0]
    envs.close()
    agent.cpu()
    norm = ({"mean": obs_rms.mean, "var": obs_rms.var, "epsilon": 1e-8, "clip_obs": 10.0} if args.norm_obs else None)
    grades = grade_policy(agent, norm, scenario, args.grade_on)
    if log is not None:
        log["grades"] = grades
    if args.save_agent:
        from agents.weights import save_gaussian_mlp

        layers = [m for m in agent.actor_mean if isinstance(m, nn.Linear)]
        critic = [m for m in agent.critic if isinstance(m, nn.Linear)]
        folder = save_gaussian_mlp(args.save_agent, layers, agent.actor_logstd[0], scenario, critic=critic,
                                   normalization=norm, settings={"source": "examples/cleanrl_ppo.py",
                                                                 "num_timesteps": global_step, "seed": args.seed})
        print(f"saved the agent to {folder} (python evaluate.py {folder} --suite val)")
    return history


def grade_policy(agent: Agent, norm: dict | None, scenario, where) -> dict:
    """The deterministic policy graded against BCD on each of ``where`` (see ``Args.grade_on``), one line each."""
    from uav_secure_env.benchmark import grade_where_it_plays, torch_policy

    def normalize(o: np.ndarray) -> np.ndarray:
        if norm is None:
            return o
        return np.clip((o - norm["mean"]) / np.sqrt(norm["var"] + norm["epsilon"]), -norm["clip_obs"], norm["clip_obs"])

    return grade_where_it_plays(torch_policy(agent.actor_mean, normalize), scenario, where, name="cleanrl-ppo")


if __name__ == "__main__":
    from uav_secure_env.cli import run_cli

    run_cli(lambda: train(tyro.cli(Args)) and None)  # a bad --scenario is one line, not a traceback
