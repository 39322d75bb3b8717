import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)
from uav_secure_env import DualUAVSecureEnv, PlanPolicy, ScenarioRandomizer, observation_layout, score_plan
from uav_secure_env import straight_line_plan

PENALTIES = ("penalty_it", "penalty_distance", "penalty_energy", "penalty_rmin")
HARD = ("speed_xy", "speed_z", "altitude_min", "altitude_max", "start", "end")


def rollout(env, policy=None, seed=0, rng=None):
    """Play one episode; returns (return, list of infos, list of observations)."""
    obs, _ = env.reset(seed=seed)
    ret, infos, observations, done = 0.0, [], [obs], False
    while not done:
        if policy is not None:
            action, _ = policy.predict(obs)
        else:
            action = rng.uniform(-1, 1, env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        assert isinstance(reward, float) and type(terminated) is bool and type(truncated) is bool
        ret += reward
        infos.append(info)
        observations.append(obs)
        done = terminated or truncated
    return ret, infos, observations


def test_make_and_spaces():
    env = gym.make("DualUAVSecure-v0")
    assert env.spec.max_episode_steps is None  # the environment ends every episode itself (tests/test_conventions.py)
    assert env.action_space.shape == (13,) and env.action_space.dtype == np.float32
    assert env.observation_space.shape == (33,) and env.observation_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))
    assert observation_layout(4)["rmin_progress"] == slice(29, 33)


def test_gymnasium_and_sb3_check_env_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(gym.make("DualUAVSecure-v0").unwrapped)
        gym_check_env(gym.make("DualUAVSecure-v0", randomizer=ScenarioRandomizer()).unwrapped)
        sb3_check_env(gym.make("DualUAVSecure-v0").unwrapped, warn=True)
        sb3_check_env(DualUAVSecureEnv(), warn=True)


def test_heuristic_return_equals_score_plan(scenario):
    env = gym.make("DualUAVSecure-v0")
    plan = straight_line_plan(scenario)
    ret, infos, _ = rollout(env, PlanPolicy(scenario, plan))
    score = score_plan(scenario, plan)
    assert score.feasible
    assert sum(sum(i[p] for p in PENALTIES) for i in infos) == 0.0
    assert ret == pytest.approx(score.asse, rel=1e-12)
    played = env.unwrapped.episode_plan()
    assert np.allclose(played.u, plan.u, rtol=0, atol=1e-9) and np.allclose(played.j, plan.j, rtol=0, atol=1e-9)
    assert np.array_equal(played.schedule, plan.schedule)
    assert np.allclose(played.p_gd, plan.p_gd, rtol=1e-12) and np.allclose(played.p_j, plan.p_j, rtol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_random_episode_accounting_and_exact_replay(seed):
    """Return = ASSE - penalties; the episode's plan replayed by PlanPolicy gives the same episode."""
    randomizer = ScenarioRandomizer() if seed % 2 else None
    env = DualUAVSecureEnv(randomizer=randomizer)
    rng = np.random.default_rng(seed)
    ret, infos, _ = rollout(env, seed=seed, rng=rng)
    scenario, plan = env.scenario, env.episode_plan()
    score = score_plan(scenario, plan)
    penalties = {p: sum(i[p] for i in infos) for p in PENALTIES}
    assert ret == pytest.approx(score.asse - sum(penalties.values()), rel=1e-12, abs=1e-12)
    assert sum(i["reward_sse"] for i in infos) == pytest.approx(score.asse, rel=1e-12)
    assert [i["sse"] for i in infos] == pytest.approx(score.slots["sse"].tolist(), rel=1e-12)
    # a penalty is paid exactly when its constraint is violated
    c = score.constraints
    assert (penalties["penalty_it"] > 0) == (not c["interference"].satisfied)
    energy_violated = any(not c[f"propulsion_{d}_{u}"].satisfied for d in ("hor", "ver") for u in "uj")
    assert (penalties["penalty_energy"] > 0) == energy_violated
    assert (penalties["penalty_rmin"] > 0) == (not c["r_min"].satisfied)
    assert (penalties["penalty_distance"] > 0) == any(not c[f"distance_{p}"].satisfied for p in ("u_j", "u_e", "j_e"))
    # exact replay
    env2 = DualUAVSecureEnv(scenario=scenario)
    ret2, infos2, _ = rollout(env2, PlanPolicy(scenario, plan), seed=seed)
    assert ret2 == pytest.approx(ret, rel=1e-9, abs=1e-12)
    replayed = env2.episode_plan()
    assert np.allclose(replayed.u, plan.u, rtol=0, atol=1e-9) and np.array_equal(replayed.schedule, plan.schedule)


@pytest.mark.parametrize("mode", ["uniform", "extreme"])
def test_kinematics_and_power_budgets_hold_by_construction(mode):
    env = DualUAVSecureEnv(randomizer=ScenarioRandomizer())
    rng = np.random.default_rng(123)
    for episode in range(15):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            a = rng.uniform(-1, 1, env.action_space.shape)
            if mode == "extreme":
                a = np.sign(a) * rng.choice([1.0, 3.0])  # out-of-range actions are clipped
            obs, _, terminated, truncated, _ = env.step(a)
            assert env.observation_space.contains(obs)
            done = terminated or truncated
        s, plan = env.scenario, env.episode_plan()
        score = score_plan(s, plan)
        for name in HARD:
            for uav in "uj":
                assert score.constraints[f"{name}_{uav}"].satisfied, (name, uav, score.constraints[f"{name}_{uav}"])
        assert np.array_equal(plan.u[-1], np.array(s.u_end_m)) and np.array_equal(plan.j[-1], np.array(s.j_end_m))
        for name in ("gd_power_avg", "gd_power_max", "gd_power_min", "jam_power_avg", "jam_power_max",
                     "jam_power_min"):
            assert score.constraints[name].satisfied, name


def test_determinism_for_a_seed():
    runs = []
    for _ in range(2):
        env = DualUAVSecureEnv(randomizer=ScenarioRandomizer())
        runs.append(rollout(env, seed=42, rng=np.random.default_rng(5)))
    (r1, i1, o1), (r2, i2, o2) = runs
    assert r1 == r2 and i1 == i2
    assert all(np.array_equal(a, b) for a, b in zip(o1, o2))
    env = DualUAVSecureEnv(randomizer=ScenarioRandomizer())
    env.reset(seed=1)
    s1 = env.scenario
    env.reset(seed=2)
    assert env.scenario != s1
    env.reset(seed=1)
    assert env.scenario == s1


def test_info_keys(scenario):
    env = DualUAVSecureEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    for key in ("sse", "sse_exact", "rate_u", "rate_u_expected", "rate_e", "interference_w", "p_hor_u_w", "p_ver_u_w",
                "p_hor_j_w", "p_ver_j_w", "p_gd_w", "p_j_w", "scheduled", "reward_sse", *PENALTIES):
        assert key in info


def test_observation_contents(scenario):
    env = DualUAVSecureEnv()
    obs, _ = env.reset(seed=0)
    lay = observation_layout(4)
    assert obs[lay["time_left"]][0] == 1.0
    assert obs[lay["u"]] == pytest.approx([-1.0, 0.0, -1.0])  # (-200, 0) / 200, z = H_min
    assert obs[lay["u_to_gd"]][:2] == pytest.approx([-0.25, -0.25])  # U - D1 = (-50, -50) / 200
    assert np.all(obs[lay["energy_left"]] == 1.0) and np.all(obs[lay["power_left"]] == 1.0)
    assert np.all(obs[lay["rmin_progress"]] == 0.0)


def test_render_rgb_array():
    env = gym.make("DualUAVSecure-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 100
    assert img.std() > 10  # something was drawn
    env.close()


def test_reset_options_and_errors(scenario):
    env = DualUAVSecureEnv()
    env.reset(seed=0, options={"scenario": scenario.replace(gamma_db=-115)})
    assert env.scenario.gamma_w == pytest.approx(10**-11.5)
    env.reset(options={"config": {"it_penalty": 3.0}})
    assert env.config.it_penalty == 3.0
    with pytest.raises(ValueError, match="K = 2"):
        env.reset(options={"scenario": scenario.replace(gd_xy_m=((0, -80), (100, 50)), pu_xy_m=(0, -60))})
    with pytest.raises(ValueError, match="unknown keys"):
        env.reset(options={"seed": 1})
    with pytest.raises(ValueError, match="config.it_penalty"):
        env.reset(options={"config": {"it_penalty": -1.0}})
    with pytest.raises(ValueError, match="position_scale_m"):
        env.reset(options={"config": {"position_scale_m": 10.0}})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(13, np.nan))
    with pytest.raises(RuntimeError, match="episode_plan"):
        env.episode_plan()


def test_average_power_projection_caps_spending(scenario):
    env = DualUAVSecureEnv()
    env.reset(seed=0)
    full = np.ones(13)
    full[8 + 4] = -1.0  # never idle
    total = 0.0
    done = False
    while not done:
        _, _, done, _, info = env.step(full)
        total += info["p_gd_w"]
    assert total == pytest.approx(40 * scenario.p_gd_avg_w, rel=1e-12)  # 10 slots at 0.2 W, then nothing
