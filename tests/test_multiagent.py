"""The PettingZoo parallel environment: API conformance, seeding, and equality with the single env."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.test.state_test import state_test
from pettingzoo.test.state_test import test_parallel_env as pettingzoo_state_test
from pettingzoo.utils.conversions import parallel_to_aec

from uav_secure_env import DualUAVSecureEnv, PlanPolicy, ScenarioRandomizer, observation_layout, score_plan
from uav_secure_env import straight_line_plan
from uav_secure_env.multiagent import DualUAVSecureParallelEnv, agent_observation_layout, parallel_env

PENALTIES = ("penalty_it", "penalty_distance", "penalty_energy", "penalty_rmin")
# agent -> (name in the agent's observation, name in the single env's layout, part of that slice)
EXPECTED = {
    "U": [("time_left", "time_left", None), ("u", "u", None), ("j", "j", None), ("e_now", "e_now", None),
          ("e_next", "e_next", None), ("u_to_gd", "u_to_gd", None), ("j_to_pu", "j_to_pu", None),
          ("energy_left", "energy_left", slice(0, 2)), ("power_left", "power_left", slice(0, 1)),
          ("rmin_progress", "rmin_progress", None)],
    "J": [("time_left", "time_left", None), ("u", "u", None), ("j", "j", None), ("e_now", "e_now", None),
          ("e_next", "e_next", None), ("u_to_gd", "u_to_gd", None), ("j_to_pu", "j_to_pu", None),
          ("energy_left", "energy_left", slice(2, 4)), ("power_left", "power_left", slice(1, 2))],
}


def part(full_obs, key, sub, k):
    x = full_obs[..., observation_layout(k)[key]]
    return x if sub is None else x[..., sub]


def joint_random_actions(env, rng):
    return {a: rng.uniform(-1.2, 1.2, env.action_space(a).shape) for a in env.agents}


def test_pettingzoo_api_and_state_tests_without_warnings(small):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(parallel_env(scenario=small), num_cycles=100)
        parallel_api_test(parallel_env(scenario=small, randomizer=ScenarioRandomizer()), num_cycles=100)
        pettingzoo_state_test(parallel_env(scenario=small))


def test_aec_conversion_passes_the_aec_api_and_state_tests(small):
    # The AEC api_test also gives advice that does not fit this game: agents named like "player_0",
    # and agents with equal spaces. U and J are heterogeneous by design; only that advice is ignored.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message="We recommend agents to be named")
        warnings.filterwarnings("ignore", message="Agents have different (observation|action) space sizes")
        warnings.filterwarnings("ignore", message="Observations are different shapes")
        api_test(parallel_to_aec(parallel_env(scenario=small)), num_cycles=100)
        state_test(parallel_to_aec(parallel_env(scenario=small)), parallel_env(scenario=small), num_cycles=20)


def test_pettingzoo_seed_test_and_full_episode_reproducibility(small):
    def make():
        return parallel_env(scenario=small, randomizer=ScenarioRandomizer())

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_seed_test(make)
    # parallel_seed_test stops after one step; play whole episodes too
    runs = []
    for seed in (3, 3, 4):
        env, rng = make(), np.random.default_rng(0)
        obs, _ = env.reset(seed=seed)
        trace = [obs]
        while env.agents:
            trace.append(env.step(joint_random_actions(env, rng)))
        runs.append((env.scenario.to_dict(), trace))
    assert runs[0][0] == runs[1][0] and runs[0][0] != runs[2][0]
    assert repr(runs[0][1]) == repr(runs[1][1])


def test_spaces_agents_and_metadata(small):
    env = DualUAVSecureParallelEnv(scenario=small)
    k = small.n_gds
    assert env.possible_agents == ["U", "J"] and env.agents == []
    assert env.metadata["name"] == "dual_uav_secure_v0" and env.metadata["is_parallelizable"] is True
    assert env.metadata["render_modes"] == DualUAVSecureEnv.metadata["render_modes"]
    assert env.metadata["render_fps"] == DualUAVSecureEnv.metadata["render_fps"]
    assert env.action_space("U").shape == (k + 5,) and env.action_space("J").shape == (4,)
    assert env.observation_space("U").shape == (18 + 3 * k,) and env.observation_space("J").shape == (18 + 2 * k,)
    for agent in env.possible_agents:
        assert env.action_space(agent) is env.action_space(agent)
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent).dtype == np.float32 and env.observation_space(agent).dtype == np.float32
        assert np.all(env.action_space(agent).low == -1) and np.all(env.action_space(agent).high == 1)
    assert env.state_space == env.env.observation_space
    for bad in ("E", "u", 0):
        with pytest.raises(ValueError, match="unknown"):
            env.action_space(bad)
        with pytest.raises(ValueError, match="unknown"):
            env.observation_space(bad)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["U", "J"] and set(obs) == set(infos) == {"U", "J"}
    assert infos["U"] == infos["J"] == {"slot": 1} and infos["U"] is not infos["J"]


@pytest.mark.parametrize("randomized", [False, True])
def test_observation_subsets_follow_the_layout_and_bounds(small, randomized):
    randomizer = ScenarioRandomizer() if randomized else None
    env = parallel_env(scenario=small, randomizer=randomizer)
    k = small.n_gds
    layouts = agent_observation_layout(k)
    full_space = env.state_space
    for agent, entries in EXPECTED.items():
        assert list(layouts[agent]) == [name for name, _, _ in entries]
        assert max(s.stop for s in layouts[agent].values()) == env.observation_space(agent).shape[0]
        space = env.observation_space(agent)
        for name, key, sub in entries:
            sl = layouts[agent][name]
            assert np.array_equal(space.low[sl], part(full_space.low, key, sub, k))
            assert np.array_equal(space.high[sl], part(full_space.high, key, sub, k))
    rng = np.random.default_rng(1)
    for seed in range(2):
        obs, _ = env.reset(seed=seed)
        while True:
            state = env.state()
            assert full_space.contains(state)
            for agent, entries in EXPECTED.items():
                assert obs[agent].dtype == np.float32 and env.observation_space(agent).contains(obs[agent])
                for name, key, sub in entries:
                    assert np.array_equal(obs[agent][layouts[agent][name]], part(state, key, sub, k))
            if not env.agents:
                break
            obs, *_ = env.step(joint_random_actions(env, rng))


@pytest.mark.parametrize("randomized", [False, True])
def test_joint_actions_reproduce_the_single_env_and_score_plan(small, randomized):
    """Same seed, U's and J's actions vs. the assembled action: identical episodes, return = ASSE - penalties."""
    multi = parallel_env(scenario=small, randomizer=ScenarioRandomizer() if randomized else None)
    single = DualUAVSecureEnv(scenario=small, randomizer=ScenarioRandomizer() if randomized else None)
    rng = np.random.default_rng(7)
    obs, infos = multi.reset(seed=11)
    full, info = single.reset(seed=11)
    assert multi.scenario == single.scenario and np.array_equal(multi.state(), full)
    n_full = single.observation_space.shape[0]
    index = {a: np.concatenate([part(np.arange(n_full), key, sub, small.n_gds) for _, key, sub in entries])
             for a, entries in EXPECTED.items()}
    team_return, single_return, step_infos = 0.0, 0.0, []
    while multi.agents:
        actions = joint_random_actions(multi, rng)
        assembled = multi.assemble_action(actions)
        for agent, a in multi.split_action(assembled).items():
            assert np.array_equal(a, actions[agent])
        obs, rewards, terms, truncs, infos = multi.step(actions)
        full, reward, terminated, truncated, info = single.step(assembled)
        assert rewards == {"U": reward, "J": reward}
        assert terms == {"U": terminated, "J": terminated} and truncs == {"U": truncated, "J": truncated}
        assert infos["U"] == infos["J"] == info and infos["U"] is not info
        assert np.array_equal(multi.state(), full)
        for agent in ("U", "J"):
            assert np.array_equal(obs[agent], full[index[agent]])
        team_return += rewards["U"]
        single_return += reward
        step_infos.append(info)
    assert single.slot == small.n_slots and multi.agents == []
    assert team_return == single_return
    plan = multi.episode_plan()
    score = score_plan(multi.scenario, plan)
    penalties = sum(i[p] for i in step_infos for p in PENALTIES)
    assert team_return == pytest.approx(score.asse - penalties, rel=1e-12, abs=1e-12)
    single_plan = single.episode_plan()
    assert np.array_equal(plan.u, single_plan.u) and np.array_equal(plan.schedule, single_plan.schedule)


def test_replayed_plan_through_split_actions_returns_its_asse(small):
    env = parallel_env(scenario=small)
    plan = straight_line_plan(small)
    policy = PlanPolicy(small, plan)
    score = score_plan(small, plan)
    env.reset(seed=0)
    team_return, penalties = 0.0, 0.0
    while env.agents:
        action, _ = policy.predict(env.state())
        _, rewards, _, _, infos = env.step(env.split_action(action))
        team_return += rewards["J"]
        penalties += sum(infos["U"][p] for p in PENALTIES)
    assert score.feasible and penalties == 0.0
    assert team_return == pytest.approx(score.asse, rel=1e-12)
    assert np.array_equal(env.episode_plan().schedule, plan.schedule)


def test_bad_input_raises_value_error_naming_the_agent(small):
    env = parallel_env(scenario=small)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"U": np.zeros(7), "J": np.zeros(4)})
    with pytest.raises(RuntimeError, match="reset"):
        env.state()
    env.reset(seed=0)
    good = {"U": np.zeros(small.n_gds + 5), "J": np.zeros(4)}
    cases = [
        ({"U": good["U"]}, r"missing .*\['J'\]"),
        ({"J": good["J"]}, r"missing .*\['U'\]"),
        ({**good, "E": np.zeros(4)}, r"unknown agent.*'E'"),
        ({**good, "U": np.zeros(4)}, r"actions\['U'\]: expected shape \(7,\), got \(4,\)"),
        ({**good, "J": np.zeros((1, 4))}, r"actions\['J'\]: expected shape \(4,\), got \(1, 4\)"),
        ({**good, "J": np.array([0.0, np.nan, 0.0, 0.0])}, r"actions\['J'\]: must be finite"),
        ({**good, "U": np.r_[np.inf, np.zeros(6)]}, r"actions\['U'\]: must be finite"),
        ({**good, "U": "fast"}, r"actions\['U'\]: expected real numbers, got strings"),
        ([good["U"], good["J"]], r"expected a dict"),
    ]
    for actions, message in cases:
        with pytest.raises(ValueError, match=message):
            env.step(actions)
    assert env.env.slot == 0  # a rejected action plays nothing
    with pytest.raises(ValueError, match=r"expected shape \(11,\)"):
        env.split_action(np.zeros(4))
    while env.agents:
        env.step(good)
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(good)


def test_reset_options_are_passed_on(small):
    env = parallel_env(scenario=small)
    other = small.replace(gd_xy_m=((-30.0, 20.0), (30.0, -20.0)))
    env.reset(seed=0, options={"scenario": other, "config": {"it_penalty": 3.0}, "ignored": 1})
    assert env.scenario == other and env.env.config.it_penalty == 3.0
    with pytest.raises(ValueError, match="K = 3"):
        env.reset(options={"scenario": small.replace(gd_xy_m=((0.0, 0.0), (10.0, 0.0), (20.0, 0.0)))})


def test_render_and_close_delegate(small):
    env = parallel_env(scenario=small, render_mode="rgb_array")
    env.reset(seed=0)
    env.step({"U": np.zeros(small.n_gds + 5), "J": np.zeros(4)})
    image = env.render()
    assert isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3
    env.close()
    env.close()
