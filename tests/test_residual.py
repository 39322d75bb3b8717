"""EnvConfig.residual_to="tour": the action corrects the loitering-tour heuristic; zeros replay it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401
from uav_secure_env import Scenario, ScenarioRandomizer, observation_layout, score_plan
from uav_secure_env.policies import tour_plan

PAPER = Scenario.paper_default()


def _play(env, actions_of):
    obs, _ = env.reset(seed=0)
    done, total = False, 0.0
    while not done:
        obs, reward, done, _, _ = env.step(actions_of(obs))
        total += reward
    return env.unwrapped.episode_plan(), total


@pytest.mark.parametrize("config", [{}, {"gd_order": "x"}, {"gd_order": "x", "enforce_budgets": True}])
def test_zero_corrections_replay_the_heuristic(config):
    for scenario in (PAPER, ScenarioRandomizer().sample(PAPER, np.random.default_rng(4))):
        env = gym.make("DualUAVSecure-v0", scenario=scenario, config={**config, "residual_to": "tour"})
        plan, total = _play(env, lambda obs: np.zeros(13, dtype=np.float32))
        tour = tour_plan(scenario)
        np.testing.assert_allclose(plan.u, tour.u, rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan.j, tour.j, rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan.p_gd, tour.p_gd, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(plan.p_j, tour.p_j, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(plan.schedule, tour.schedule)
        score = score_plan(scenario, tour)
        assert score.feasible and total == pytest.approx(score.asse, rel=1e-9)


def test_a_correction_moves_the_uav_and_overrules_the_schedule():
    env = gym.make("DualUAVSecure-v0", config={"residual_to": "tour"})
    env.reset(seed=0)
    tour = tour_plan(PAPER)
    a = np.zeros(13)
    a[1] = 0.2  # U: +0.2 V_xy = 5 m/s north of the heuristic's move
    base = int(tour.schedule[0])
    wanted = (base + 1) % 4
    a[8 + wanted] = 1.0  # another GD's score -0.5 + 1 would tie with the heuristic's +0.5 ...
    a[8 + (base if base >= 0 else 4)] = -0.1  # ... and wins once the heuristic's is lowered
    _, _, _, _, info = env.step(a)
    assert info["scheduled"] == wanted
    v = (tour.u[1, :2] - tour.u[0, :2]) / PAPER.slot_s + np.array([0.0, 5.0])
    v *= min(1.0, PAPER.v_xy_max_mps / np.hypot(*v))  # the speed disc (p01k)
    np.testing.assert_allclose(env.unwrapped._u[:2], tour.u[0, :2] + v * PAPER.slot_s, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="residual_to: fixed when the environment is made"):
        env.reset(options={"config": {"residual_to": "none"}})


def test_the_observation_carries_the_heuristics_next_move_and_powers():
    env = gym.make("DualUAVSecure-v0", config={"residual_to": "tour"})
    lay = observation_layout(4, residual=True)
    assert env.observation_space.shape == (lay["base_powers"].stop,) == (41,)
    obs, _ = env.reset(seed=0)
    tour = tour_plan(PAPER)
    for n in range(3):
        step = tour.u[n + 1] - tour.u[n]
        np.testing.assert_allclose(obs[lay["base_u"]], [step[0] / 200.0, step[1] / 200.0, step[2] / 60.0], atol=1e-6)
        np.testing.assert_allclose(obs[lay["base_powers"]], [2 * tour.p_gd[n] / PAPER.p_gd_max_w - 1,
                                                             2 * tour.p_j[n] / PAPER.p_j_max_w - 1], atol=1e-6)
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.zeros(13, dtype=np.float32))
