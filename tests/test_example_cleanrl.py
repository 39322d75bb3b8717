"""examples/cleanrl_ppo.py: it learns on the native vector environment in both autoreset modes and
counts every episode exactly once, with the return and length an independent count gives."""

from __future__ import annotations

import collections
import importlib.util
import math
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.vector import VectorWrapper
from gymnasium.wrappers.vector import RecordEpisodeStatistics

torch.set_num_threads(1)

_PATH = Path(__file__).resolve().parents[1] / "examples" / "cleanrl_ppo.py"
_spec = importlib.util.spec_from_file_location("cleanrl_ppo", _PATH)
ppo = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = ppo  # dataclasses look their module up there
_spec.loader.exec_module(ppo)

# gymnasium < 1.4's vector RecordEpisodeStatistics assumes NEXT_STEP autoreset: after an episode ends it zeroes its
# counters and drops the next step's reward, which under SAME_STEP is the next episode's first (1.4 counts it). The
# [jax] extra's gymnax caps gymnasium below 1.4, so the dev install (and CI) has 1.3: there the SAME_STEP returns are
# checked against the info's reward components only (InfoReturns), not against that wrapper.
_GYMNASIUM_COUNTS_SAME_STEP = tuple(int(x) for x in gymnasium.__version__.split(".")[:2]) >= (1, 4)
_PENALTIES = ("penalty_it", "penalty_distance", "penalty_energy", "penalty_rmin")


class InfoReturns(VectorWrapper):
    """Episode returns from the info's reward components alone (SAME_STEP: the last step's are in
    ``final_info``); rows without them (NEXT_STEP's reset steps) count nothing and must pay 0."""

    def __init__(self, env):
        super().__init__(env)
        self.returns, self.lengths = [], []
        self._ret, self._len = np.zeros(self.num_envs), np.zeros(self.num_envs, dtype=int)

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        done, none = terminated | truncated, np.zeros(self.num_envs, dtype=bool)
        stepped, ended = info.get("_reward_sse", none), info.get("_final_info", none)
        for source, rows in ((info, stepped), (info.get("final_info"), ended)):
            if rows.any():
                r = source["reward_sse"] - sum(source[key] for key in _PENALTIES)
                self._ret[rows] += r[rows]
                self._len[rows] += 1
        assert (reward[~(stepped | ended)] == 0).all(), "a reset step paid a reward"
        self.returns += self._ret[done].tolist()
        self.lengths += self._len[done].tolist()
        self._ret[done], self._len[done] = 0.0, 0
        return obs, reward, terminated, truncated, info


def test_gae_does_not_flow_across_an_episode_end():
    """Step 0 ends an episode, step 1 is NEXT_STEP's reset step, step 2 the next episode's first."""
    rewards = torch.tensor([[1.0], [0.0], [2.0]])
    values = torch.tensor([[0.5], [0.7], [0.3]])
    dones = torch.tensor([[1.0], [0.0], [0.0]])
    advantages, returns = ppo.gae(rewards, values, dones, torch.tensor([0.4]), gamma=0.9, gae_lambda=0.8)
    assert advantages[0, 0].item() == pytest.approx(1.0 - 0.5)  # r0 - V0: nothing from the reset step
    assert returns[0, 0].item() == pytest.approx(1.0)
    assert advantages[2, 0].item() == pytest.approx(2.0 + 0.9 * 0.4 - 0.3)


def _train_and_check_accounting(scenario, path, monkeypatch, mode, num_steps, updates, num_envs,
                                max_episode_steps=None, **kwargs):
    """Train; check that every episode is logged once, with its full length and the return that the info's
    reward components and Gymnasium's RecordEpisodeStatistics give; return the per-update curve."""
    scenario.save(path)
    n = scenario.n_slots
    length = max_episode_steps or n
    steps = num_steps or n + (mode == "next-step")  # the example's default: one episode per rollout
    kwargs.setdefault("grade_on", ())  # the benchmark's grade: its own test below
    args = ppo.Args(scenario=str(path), autoreset_mode=mode, num_envs=num_envs, num_steps=num_steps,
                    total_timesteps=num_envs * steps * updates, seed=0, **kwargs)
    original, wrapped = ppo.make_env, {}

    def make_env(a):
        extra = {"max_episode_steps": max_episode_steps} if max_episode_steps else {}
        wrapped["info"] = InfoReturns(original(a, **extra))
        wrapped["stats"] = RecordEpisodeStatistics(wrapped["info"], buffer_length=10 ** 6)
        return wrapped["stats"]

    monkeypatch.setattr(ppo, "make_env", make_env)
    log = {}
    history = ppo.train(args, log)

    per_env = steps * updates  # vector steps; NEXT_STEP spends one after each episode on its reset
    episodes = per_env // length if mode == "same-step" else (per_env + 1) // (length + 1)
    resets = 0 if mode == "same-step" else per_env // (length + 1)
    logged = log["episodes"]
    assert len(logged) == num_envs * episodes
    assert sorted(collections.Counter(e[1] for e in logged).values()) == [episodes] * num_envs
    assert all(e[3] == length for e in logged)
    assert len(log["samples"]) == updates
    assert sum(log["samples"]) == num_envs * (per_env - resets)  # the reset steps stay out of the loss

    returns = np.array([r for _, _, r, _ in logged])
    assert np.isfinite(returns).all() and (returns != 0).all()
    np.testing.assert_allclose(returns, wrapped["info"].returns, rtol=1e-9, atol=1e-9)
    assert wrapped["info"].lengths == [length] * len(logged)
    if mode == "next-step" or _GYMNASIUM_COUNTS_SAME_STEP:
        np.testing.assert_allclose(returns, list(wrapped["stats"].return_queue), rtol=1e-12, atol=1e-12)
    assert len(wrapped["stats"].return_queue) == len(logged)
    per_update = collections.defaultdict(list)  # the episodes of each update, from their global steps
    for step, _, r, _ in logged:
        per_update[(step - 1) // (num_envs * steps)].append(r)
    assert [gs for gs, _ in history] == [num_envs * steps * (u + 1) for u in sorted(per_update)]
    np.testing.assert_allclose([r for _, r in history], [np.mean(per_update[u]) for u in sorted(per_update)])
    curve = [r for _, r in history]
    assert all(math.isfinite(r) and r != 0 for r in curve)
    return curve


@pytest.mark.parametrize("mode", ["same-step", "next-step"])
def test_ppo_learns_in_both_autoreset_modes(small, tmp_path, monkeypatch, mode):
    """64 environments, 32 rollouts of one episode each (~4 s): the return climbs from about -19.5 to about -3.7
    (seeds 0-5, both modes: an improvement of 14.7 to 15.5)."""
    curve = _train_and_check_accounting(small, tmp_path / "small.json", monkeypatch, mode, None, 32, 64)
    assert len(curve) == 32
    first, last = np.mean(curve[:3]), np.mean(curve[-3:])
    assert last > first + 8.0, (first, last)


@pytest.mark.parametrize("max_episode_steps", [None, 10])
@pytest.mark.parametrize("mode", ["same-step", "next-step"])
def test_episodes_across_rollouts_are_counted_once(small, tmp_path, monkeypatch, mode, max_episode_steps):
    """Rollouts of 7 steps: episodes (and NEXT_STEP's reset steps) straddle their boundaries; with
    ``max_episode_steps`` every episode is truncated after 10 of its 16 slots (and bootstrapped)."""
    curve = _train_and_check_accounting(small, tmp_path / "small.json", monkeypatch, mode, 7, 10, 4,
                                        max_episode_steps, update_epochs=1)
    assert 0 < len(curve) < 10  # updates without a finished episode log nothing


def test_the_run_ends_with_its_grade_and_saves_an_agent_evaluate_grades(small, tmp_path, capsys):
    """After training: one grade line on the scenario it trained on (val, of another K, skipped with a note), and
    the saved weights-only folder acts as the trained actor (the same torch layers, the same normalisation)."""
    from agents.agent import TrainedAgent

    small.save(tmp_path / "small.json")
    args = ppo.Args(scenario=str(tmp_path / "small.json"), num_envs=8, total_timesteps=8 * 16 * 2, norm_obs=True,
                    grade_on=("scenario", "val"), save_agent=str(tmp_path / "agent"))
    log: dict = {}
    ppo.train(args, log)
    out = capsys.readouterr().out
    assert "grade: cleanrl-ppo on one scenario: feasible " in out and "grade on val: skipped" in out
    assert list(log["grades"]) == ["scenario"]
    agent = TrainedAgent.load(tmp_path / "agent")
    assert agent.settings["source"] == "examples/cleanrl_ppo.py" and agent.scenario == small
    from uav_secure_env.benchmark import grade

    again = grade(agent, small, name="cleanrl-ppo")  # the folder, as evaluate.py reads it, grades as the run did
    assert again.summary == log["grades"]["scenario"].summary


def test_a_bad_scenario_path_is_one_line(tmp_path):
    import subprocess

    proc = subprocess.run([sys.executable, str(_PATH), "--scenario", str(tmp_path / "nowhere.json")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "nowhere.json" in proc.stderr, proc.stderr


def test_command_line_parses_into_args():
    import tyro

    args = tyro.cli(ppo.Args, args=["--autoreset-mode", "next-step", "--scenario", "s.json", "--num-envs", "8"])
    assert (args.autoreset_mode, args.scenario, args.num_envs, args.num_steps) == ("next-step", "s.json", 8, None)
    with pytest.raises(SystemExit):
        tyro.cli(ppo.Args, args=["--autoreset-mode", "sometimes"], console_outputs=False)
