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
    path = tmp_path / "small.json"
    small.save(path)
    monkeypatch.setattr(sys, "argv", ["skrl_ppo.py", "--scenario", str(path), "--timesteps", "64",
                                      "--num-envs", "4", "--seed", "3"])
    import runpy

    runpy.run_path(str(_PATH), run_name="__main__")
    out = capsys.readouterr().out
    assert "16 slots, 4 environments, 64 steps" in out
    assert "update    1" in out and "deterministic return after training" in out
