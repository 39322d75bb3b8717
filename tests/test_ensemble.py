"""agents.ensemble: the mean of several agents' deterministic actions, its folder format and its use in reports."""

import dataclasses
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401
from agents import AgentError, EnsembleAgent, TrainedAgent, load_agent, make_vec_env, play, save_agent
from agents.ensemble import ENSEMBLE_FILE, save_ensemble
from agents.gd_set import StackedSetActors
from agents.report import resolve_policy
from uav_secure_env import Scenario, ScenarioRandomizer
from uav_secure_env.env import DualUAVSecureEnv
from uav_secure_env.padded_env import PadGDs
from uav_secure_env.transition import unpad_action


@pytest.fixture(scope="module")
def members(small, tmp_path_factory):
    """Three untrained PPO agents of different seeds (different weights and normalisation statistics)."""
    from stable_baselines3 import PPO

    root = tmp_path_factory.mktemp("members")
    folders = []
    for seed in range(3):
        venv = make_vec_env(small, 1, seed)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=seed,
                    policy_kwargs={"net_arch": [16, 16]})
        venv.reset()
        for _ in range(20 + 10 * seed):  # different running statistics per member
            venv.step(np.array([venv.action_space.sample()]))
        folders.append(save_agent(root / f"run{seed}" / "best", model, venv, small,
                                  {"algo": "ppo", "num_timesteps": 100 * (seed + 1), "seed": seed}))
    return folders


def test_the_ensemble_plays_the_mean_of_its_members_actions(members, small, tmp_path):
    folder = save_ensemble(tmp_path / "ens", members)
    spec = json.loads((folder / ENSEMBLE_FILE).read_text())
    assert spec["members"] == ["seed0", "seed1", "seed2"] and spec["combine"] == "mean"
    ens = load_agent(folder)
    assert isinstance(ens, EnsembleAgent) and ens.settings["num_timesteps"] == 600
    singles = [TrainedAgent.load(m) for m in members]
    env = gym.make("DualUAVSecure-v0", scenario=small)
    obs, _ = env.reset(seed=1)
    for _ in range(small.n_slots):
        action, _ = ens.predict(obs)
        expected = np.mean([s.predict(obs)[0] for s in singles], axis=0)
        assert action.dtype == np.float32 and action.shape == expected.shape
        np.testing.assert_allclose(action, expected, rtol=0, atol=1e-6)  # float32 rounding of the batched products
        assert not np.array_equal(singles[0].predict(obs)[0], singles[1].predict(obs)[0])  # members that differ
        obs, _, terminated, _, _ = env.step(action)
    assert terminated
    episode = play(ens, small)
    assert len(episode.plan.schedule) == small.n_slots and np.isfinite(episode.score.asse)


def test_a_one_member_ensemble_is_that_member(members, small, tmp_path):
    ens = load_agent(save_ensemble(tmp_path / "one", members[:1]))
    single = TrainedAgent.load(members[0])
    assert play(ens, small).episode_return == pytest.approx(play(single, small).episode_return, rel=1e-6)


def test_reports_describe_an_ensemble_and_grade_it(members, small, tmp_path):
    folder = save_ensemble(tmp_path / "ensemble", members)
    spec = resolve_policy(str(folder))
    assert spec.name == "ensemble" and spec.n_gds == small.n_gds
    assert "ensemble of 3 (seeds 0, 1, 2; the mean of their deterministic actions): PPO, 600 steps in all" in \
        spec.description
    policy, _ = spec.build(small)
    assert isinstance(policy, EnsembleAgent)


def test_bad_ensembles_are_one_line_agent_errors(members, small, tmp_path):
    folder = save_ensemble(tmp_path / "bad", members)
    for text, message in (('{"members": []}', "members must be a non-empty list"),
                          ('{"members": ["seed0", "seed0"]}', "listed twice"),
                          ('{"members": ["seed0"], "combine": "median"}', 'combine must be "mean"'),
                          ('{"members": ["nowhere"]}', "nowhere"),
                          ("[1]", "members must be a non-empty list")):
        (folder / ENSEMBLE_FILE).write_text(text)
        with pytest.raises(AgentError, match=message):
            load_agent(folder)
    (folder / ENSEMBLE_FILE).write_text('{"members": ["seed0", "seed1"]}')
    settings = json.loads((folder / "seed1" / "settings.json").read_text())
    (folder / "seed1" / "settings.json").write_text(json.dumps({**settings, "env_config": {"gd_order": "x"}}))
    with pytest.raises(AgentError, match="ensemble member 1: trained in another environment configuration"):
        load_agent(folder)
    with pytest.raises(ValueError, match="only deterministic actions"):
        EnsembleAgent([TrainedAgent.load(members[0])]).predict(np.zeros(3), deterministic=False)


def test_the_shipped_generalist_is_an_ensemble_of_five_seeds():
    folder = Path(__file__).resolve().parents[1] / "models" / "ppo-general"
    ens = load_agent(folder)
    assert isinstance(ens, EnsembleAgent) and [m.settings["seed"] for m in ens.members] == [0, 1, 2, 3, 4]
    config = ens.env_config
    assert (config.enforce_budgets, config.gd_order, config.residual_to) == (True, "x", "tour-climb")


@pytest.fixture(scope="module")
def wide():
    """The shipped ensemble of four GD-set members (models/ppo-wide, padded to k_max = 8)."""
    return load_agent(Path(__file__).resolve().parents[1] / "models" / "ppo-wide")


def _wide_scenario(k: int) -> Scenario:
    return dataclasses.replace(ScenarioRandomizer.wide(), n_gds_range=(k, k)).sample(Scenario.paper_default(),
                                                                                      np.random.default_rng(k))


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6, 7, 8])
def test_the_gd_set_ensemble_batched_plays_the_mean_of_its_members_actions(wide, k):
    """The GD-set members' one batched pass (padding once, each member's normalisation and clip) against the mean of
    their own predict, over an episode of a scenario of K GDs: equal to float32 rounding."""
    assert isinstance(wide, EnsembleAgent) and len(wide.members) == 4 and wide.k_max == 8
    scenario = _wide_scenario(k)
    env = DualUAVSecureEnv(scenario, config=wide.env_config)
    obs, _ = env.reset(seed=k)
    for _ in range(scenario.n_slots):
        action, _ = wide.predict(obs)
        members = np.stack([m.predict(obs)[0] for m in wide.members])
        assert action.dtype == np.float32 and action.shape == (9 + k,)
        np.testing.assert_allclose(action, members.mean(axis=0), rtol=0, atol=1e-6)
        assert np.ptp(members, axis=0).max() > 1e-3  # members that differ
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert terminated


def test_the_gd_set_ensemble_batched_plays_padded_observations_and_refuses_others(wide):
    """An observation of the environment padded to k_max (its absent GDs masked) plays as the members' mean too;
    a size of no K, or a batch, is a ValueError."""
    obs, _ = PadGDs(DualUAVSecureEnv(_wide_scenario(3), config=wide.env_config), wide.k_max).reset(seed=0)
    expected = np.mean([m.predict(obs)[0] for m in wide.members], axis=0)
    np.testing.assert_allclose(wide.predict(obs)[0], expected, rtol=0, atol=1e-6)
    assert wide.predict(obs)[0].shape == (9 + wide.k_max,)
    with pytest.raises(ValueError, match="is no environment's of 1 to k_max = 8 GDs"):
        wide.predict(obs[:-1])
    with pytest.raises(ValueError, match="expected one observation"):
        wide.predict(obs[None])


def test_stacked_set_actors_are_each_policy_s_mean_action_for_any_mask(wide):
    """The stacked actors on normalised observations of random entries and masks (no GD present included) give each
    policy's own mean_action, the padded GDs' scores left out where asked."""
    policies = [m.model.policy for m in wide.members]
    actors = StackedSetActors(policies)
    x = np.random.default_rng(0).normal(size=(len(policies), actors.layout.size)).astype(np.float32)
    for mask in ([1] * 8, [1, 0, 1, 1, 0, 0, 1, 0], [0] * 8):
        x[:, actors.layout.mask] = mask
        for n_gds in (8, 3):
            got = actors(x[:, actors.inputs], n_gds)
            want = [unpad_action(p.mean_action(row), n_gds, 8) for p, row in zip(policies, x)]
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="GD-set policy 1: another architecture than policy 0"):
        StackedSetActors([policies[0], type(policies[0])(policies[0].observation_space, policies[0].action_space,
                                                          lambda _: 1e-4, net_arch=[16], k_max=8)])
