"""EnvConfig.gd_order: with "x" the observation and the scheduling scores do not depend on the GDs' numbering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uav_secure_env  # noqa: F401
from uav_secure_env import EnvConfig, PlanPolicy, Scenario, score_plan
from uav_secure_env.config import gd_order
from uav_secure_env.vector_env import DualUAVSecureVectorEnv

PAPER = Scenario.paper_default()


def _episode(scenario, actions, config):
    env = gym.make("DualUAVSecure-v0", scenario=scenario, config=config)
    obs, _ = env.reset(seed=0)
    observations, rewards = [obs], []
    for a in actions:
        obs, reward, _, _, _ = env.step(a)
        observations.append(obs)
        rewards.append(reward)
    return np.array(observations), np.array(rewards), env.unwrapped.episode_plan()


def test_order_by_hand():
    assert gd_order(PAPER.gd_xy, "scenario") == [0, 1, 2, 3]
    assert gd_order([(5.0, 0.0), (-3.0, 1.0), (-3.0, -1.0)], "x") == [2, 1, 0]  # ties by y
    with pytest.raises(ValueError, match=r"config.gd_order: must be one of \['scenario', 'x'\]"):
        EnvConfig(gd_order="y")


@settings(max_examples=10, deadline=None)
@given(st.permutations(range(4)), st.integers(0, 2**31 - 1))
def test_renumbering_the_gds_changes_nothing_but_the_plans_labels(perm, seed):
    perm = list(perm)
    renumbered = PAPER.replace(gd_xy_m=tuple(PAPER.gd_xy_m[i] for i in perm))
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-1, 1, (PAPER.n_slots, 13))
    obs_a, rew_a, plan_a = _episode(PAPER, acts, {"gd_order": "x"})
    obs_b, rew_b, plan_b = _episode(renumbered, acts, {"gd_order": "x"})
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_allclose(rew_a, rew_b, rtol=1e-12, atol=1e-15)  # the R_min penalty sums GDs in another order
    np.testing.assert_array_equal(plan_a.u, plan_b.u)
    # GD k of the paper is GD perm.index(k) of the renumbered scenario
    relabel = np.array([perm.index(k) for k in range(4)] + [-1])
    np.testing.assert_array_equal(relabel[plan_a.schedule], plan_b.schedule)


def test_plan_policy_replays_in_either_order():
    from solvers import solve

    plan = solve(PAPER).plan
    scores = []
    for order in ("scenario", "x"):
        env = gym.make("DualUAVSecure-v0", config={"gd_order": order})
        policy = PlanPolicy(PAPER, plan, gd_order=order)
        obs, _ = env.reset(seed=0)
        done = False
        while not done:
            obs, _, done, _, _ = env.step(policy.predict(obs)[0])
        replayed = env.unwrapped.episode_plan()
        np.testing.assert_array_equal(replayed.schedule, plan.schedule)
        scores.append(score_plan(PAPER, replayed).asse)
    assert scores[0] == scores[1]


def test_the_vector_env_orders_each_environment_by_its_own_layout():
    swapped = PAPER.replace(gd_xy_m=PAPER.gd_xy_m[::-1])
    venv = DualUAVSecureVectorEnv(1, scenario=swapped, config={"gd_order": "x"})
    obs_v, _ = venv.reset(seed=0)
    obs_s, _ = gym.make("DualUAVSecure-v0", config={"gd_order": "x"}).reset(seed=0)
    np.testing.assert_array_equal(obs_v[0], obs_s)
