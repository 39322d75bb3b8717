"""examples/skrl_ppo.py: skrl's PPO learns on the native vector environment (SAME_STEP autoreset)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("skrl")

_PATH = Path(__file__).resolve().parents[1] / "examples" / "skrl_ppo.py"
_spec = importlib.util.spec_from_file_location("skrl_ppo", _PATH)
skrl_ppo = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = skrl_ppo
_spec.loader.exec_module(skrl_ppo)

NUM_ENVS, UPDATES = 16, 30


@pytest.fixture(scope="module")
def history(small):
    # 30 updates of one 16-slot episode per environment: 7,680 steps, about 4 s on 2 cores
    return skrl_ppo.train(small, timesteps=UPDATES * NUM_ENVS * small.n_slots, num_envs=NUM_ENVS, seed=0,
                          verbose=False)


def test_every_update_sees_one_whole_episode_per_environment(history, small):
    # SAME_STEP: every step is a transition of some episode, so 16 steps of 16 environments end 16 episodes
    # (NEXT_STEP would spend one step per episode on the reset and end fewer)
    assert history["steps"] == UPDATES * NUM_ENVS * small.n_slots
    assert len(history["returns"]) == UPDATES
    assert len(history["episode_returns"]) == UPDATES * NUM_ENVS
    returns = np.array(history["episode_returns"])
    assert np.isfinite(returns).all() and (returns != 0.0).all()
    assert all(math.isfinite(history[k]) and history[k] != 0.0 for k in ("initial_return", "final_return"))


def test_skrl_ppo_learns(history):
    # Over seeds 0-7 the deterministic return rose by 15 to 31 (from about -26) and the training
    # return's last three updates beat its first three by 12 to 19; 8 is a margin every seed clears.
    assert history["final_return"] > history["initial_return"] + 8.0, history
    returns = history["returns"]
    assert np.mean(returns[-3:]) > np.mean(returns[:3]) + 8.0, returns


def test_command_line_with_a_scenario_file(small, tmp_path, monkeypatch, capsys):
    """The command line trains, grades on the scenario it trained on (val, of another K, is skipped with a note) and
    saves a weights-only agent folder; a bad --scenario is one line."""
    path = tmp_path / "small.json"
    small.save(path)
    monkeypatch.setattr(sys, "argv", ["skrl_ppo.py", "--scenario", str(path), "--timesteps", "64",
                                      "--num-envs", "4", "--seed", "3", "--grade-on", "scenario", "val",
                                      "--save-agent", str(tmp_path / "agent")])
    import runpy

    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(_PATH), run_name="__main__")
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "16 slots, 4 environments, 64 steps" in out
    assert "update    1" in out and "deterministic return after training" in out
    assert "grade: skrl-ppo on one scenario: feasible " in out and "grade on val: skipped" in out
    assert (tmp_path / "agent" / "policy.safetensors").is_file()
    monkeypatch.setattr(sys, "argv", ["skrl_ppo.py", "--scenario", str(tmp_path / "nowhere.json")])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(_PATH), run_name="__main__")
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "nowhere.json" in err


def test_saved_agent_plays_the_skrl_policy(history, small, tmp_path):
    """The saved folder (weights, log-std, the scaler rewritten for TrainedAgent.normalize) acts as skrl's
    deterministic policy to float32 rounding, and is graded by the benchmark as that policy is."""
    from agents.agent import TrainedAgent
    from uav_secure_env.benchmark import skrl_policy

    folder = skrl_ppo.save_skrl_agent(str(tmp_path / "agent"), history["agent"], small, history["steps"], 0)
    agent, policy = TrainedAgent.load(folder), skrl_policy(history["agent"])
    rng = np.random.default_rng(0)
    for obs in rng.normal(scale=2.0, size=(20, agent.model.observation_space.shape[0])).astype(np.float32):
        np.testing.assert_allclose(agent.predict(obs)[0], np.clip(policy(obs), -1, 1), atol=2e-5)
