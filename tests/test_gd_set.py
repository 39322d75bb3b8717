"""The policy for any K (issue #24, agents.gd_set): a permutation-equivariant set network over the GDs, padded to
k_max, the same in torch and flax, saved and played as any agent on scenarios of every K up to k_max."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.config import PPOConfig
from agents.gd_set import MASK_MOMENTS, GDSetPolicy, SetLayout
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer, transition
from uav_secure_env.env import DualUAVSecureEnv
from uav_secure_env.padded_env import PadGDs

K_MAX = 8
LAYOUT = SetLayout.of(K_MAX)
WIDE_CONFIG = EnvConfig(gd_order="x", residual_to="tour-climb", enforce_budgets=True, observe_scenario=True)


def _policy(seed: int = 0) -> GDSetPolicy:
    torch.manual_seed(seed)
    obs = gym.spaces.Box(-10, 10, (LAYOUT.size,), np.float32)
    act = gym.spaces.Box(-1, 1, (LAYOUT.action_dim,), np.float32)
    policy = GDSetPolicy(obs, act, lambda _: 3e-4, net_arch=[16, 16], k_max=K_MAX, token_width=8)
    with torch.no_grad():  # weights far from their small initial gains, so that nothing cancels by accident
        for p in policy.parameters():
            p.normal_(0.0, 0.5)
    return policy


POLICY = _policy()


def _observation(rng: np.random.Generator, k: int) -> torch.Tensor:
    x = rng.normal(size=(3, LAYOUT.size)).astype(np.float32)
    x[:, LAYOUT.mask] = [1.0] * k + [0.0] * (K_MAX - k)
    return torch.as_tensor(x)


def _outputs(x: torch.Tensor):
    with torch.no_grad():
        mean = POLICY.action_net(POLICY.mlp_extractor.forward_actor(x))
        return mean, POLICY.predict_values(x)[:, 0]


@settings(max_examples=25, deadline=None)
@given(k=st.integers(2, K_MAX), seed=st.integers(0, 2**31 - 1), data=st.data())
def test_the_network_is_equivariant_to_any_order_of_the_present_gds(k, seed, data):
    """Reordering the GDs' tokens reorders their scores the same way and changes nothing else (the value, the
    velocities, the powers, "no GD")."""
    perm = np.array(data.draw(st.permutations(range(k))) + list(range(k, K_MAX)))
    x = _observation(np.random.default_rng(seed), k)
    y = x.clone()
    y[:, LAYOUT.tokens.ravel()] = x[:, LAYOUT.tokens[perm].ravel()]
    (mx, vx), (my, vy) = _outputs(x), _outputs(y)
    scores = slice(8, 8 + K_MAX)
    torch.testing.assert_close(mx[:, scores][:, perm], my[:, scores], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(mx[:, :8], my[:, :8], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(mx[:, -1], my[:, -1], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(vx, vy, rtol=1e-5, atol=1e-5)


@settings(max_examples=25, deadline=None)
@given(k=st.integers(2, K_MAX - 1), seed=st.integers(0, 2**31 - 1))
def test_whatever_a_padded_token_holds_changes_no_real_output(k, seed):
    rng = np.random.default_rng(seed)
    x = _observation(rng, k)
    y = x.clone()
    padded = LAYOUT.tokens[k:].ravel()
    y[:, padded] = torch.as_tensor(rng.normal(scale=5.0, size=(3, len(padded))).astype(np.float32))
    (mx, vx), (my, vy) = _outputs(x), _outputs(y)
    real = list(range(8 + k)) + [LAYOUT.action_dim - 1]
    torch.testing.assert_close(mx[:, real], my[:, real], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(vx, vy, rtol=1e-5, atol=1e-5)


def test_the_layout_splits_the_observation_once():
    """Every entry is a token's, the mask's or a global's, exactly once; a token is (dx, dy, R_min progress)."""
    from uav_secure_env.env import observation_layout

    layout = observation_layout(K_MAX, residual=True, scenario=True)
    parts = np.concatenate([LAYOUT.tokens.ravel(), LAYOUT.mask, LAYOUT.globals])
    assert sorted(parts.tolist()) == list(range(LAYOUT.size))
    assert LAYOUT.tokens[2].tolist() == [layout["u_to_gd"].start + 4, layout["u_to_gd"].start + 5,
                                         layout["rmin_progress"].start + 2]
    assert len(LAYOUT.globals) == 39 and LAYOUT.action_dim == 9 + K_MAX


def test_a_k_gd_environment_padded_plays_as_itself():
    """PadGDs: the padded observation holds the environment's entries where the padded layout has them (zeros for
    the padded GDs), and an episode through it is the environment's own."""
    s = ScenarioRandomizer.wide(n_gds_range=(3, 3)).sample(Scenario.paper_default(), np.random.default_rng(2))
    inner, padded = DualUAVSecureEnv(s, config=WIDE_CONFIG), PadGDs(DualUAVSecureEnv(s, config=WIDE_CONFIG), K_MAX)
    o1, _ = inner.reset(seed=0)
    o2, _ = padded.reset(seed=0)
    assert padded.observation_space.shape == (LAYOUT.size,) and padded.observation_space.contains(o2)
    lay = {"residual": True, "scenario": True}
    np.testing.assert_array_equal(transition.unpad_observation(o2, 3, K_MAX, **lay), o1)
    assert o2[LAYOUT.mask].tolist() == [1, 1, 1, 0, 0, 0, 0, 0] and not o2[LAYOUT.tokens[3:].ravel()].any()
    rng = np.random.default_rng(0)
    for _ in range(s.n_slots):
        a = rng.uniform(-1, 1, 9 + K_MAX).astype(np.float32)
        r1 = inner.step(transition.unpad_action(a, 3, K_MAX))[1]
        r2 = padded.step(a)[1]
        assert r1 == r2
    assert inner.episode_plan() == padded.unwrapped.episode_plan()
    with pytest.raises(ValueError, match="k_max: must be an integer >= the scenario's K = 3"):
        PadGDs(DualUAVSecureEnv(s, config=WIDE_CONFIG), 2)


def test_the_scenario_numbers_by_hand():
    """Table III is zero but R_min (0.3 of 0.25 +- 0.25: 0.2); the wide ranges' ends are -1 and 1."""
    from uav_secure_env.core import SCENARIO_FEATURES, scenario_features

    base = Scenario.paper_default()
    f = dict(zip(SCENARIO_FEATURES, scenario_features(base)))
    assert f.pop("r_min") == pytest.approx(0.2, rel=1e-12) and all(abs(v) < 1e-12 for v in f.values())
    low = base.replace(gamma_db=-120.0, u_hor_budget_w=175 * 1.15, j_ver_budget_w=30 * 0.85, p_gd_avg_w=0.025,
                       p_j_avg_w=0.05, r_min_bps_hz=0.5, r_e_m=15.0)
    g = dict(zip(SCENARIO_FEATURES, scenario_features(low)))
    want = {"gamma": -1.0, "u_hor_budget": 1.0, "j_ver_budget": -1.0, "p_gd_avg": -1.0, "p_j_avg": 1.0, "r_min": 1.0,
            "r_e": 1.0}
    for name, value in want.items():
        assert g[name] == pytest.approx(value, rel=1e-9), name
    env = DualUAVSecureEnv(low, config=WIDE_CONFIG)
    obs, _ = env.reset(seed=0)
    layout = env.unwrapped._layout
    np.testing.assert_allclose(obs[layout["scenario"]], scenario_features(low), rtol=1e-6)
    assert obs[layout["gd_present"]].tolist() == [1.0] * 4


def test_what_cannot_play_wide_says_so_in_one_line():
    wide = ScenarioRandomizer.wide()
    with pytest.raises(ValueError, match="randomizer.n_gds_range: draws K in") as info:
        DualUAVSecureEnv(randomizer=wide)
    assert "\n" not in str(info.value)
    from uav_secure_env.vector_env import DualUAVSecureVectorEnv

    with pytest.raises(ValueError, match="randomizer: draws more than the GDs"):
        DualUAVSecureVectorEnv(2, randomizer=ScenarioRandomizer.wide(n_gds_range=None))
    env = DualUAVSecureEnv(config=WIDE_CONFIG)
    with pytest.raises(ValueError, match="observe_scenario: fixed when the environment is made"):
        env.reset(options={"config": {"observe_scenario": False}})


def test_the_mask_moments_pass_it_through_the_normalisation():
    mean, var = MASK_MOMENTS
    for x in (0.0, 1.0):  # numpy float64, as TrainedAgent normalises, and float32 as the trainer does
        assert (x - mean) / np.sqrt(var + 1e-8) == pytest.approx(x, abs=1e-12)
        assert np.float32(x - mean) / np.sqrt(np.float32(var) + np.float32(1e-8)) == x


def test_the_wide_flags_that_cannot_work_are_one_line():
    from agents.training import Args, resolve

    for args, match in ((Args(wide=True), "--wide: only with --randomize"),
                        (Args(randomize=True, wide=True), "--wide: trains with --backend jax only"),
                        (Args(randomize=True, wide=True, backend="jax"), None)):
        if match is None:
            done = resolve(args)  # gd_set not given: --wide sets it, the observation and the wide suites
            assert done.ppo.gd_set and done.env.observe_scenario
            assert (done.val_suite, done.test_suite) == ("val-wide", "test-wide")
            continue
        with pytest.raises(ValueError, match=match):
            resolve(args)
    with pytest.raises(ValueError, match="--wide: needs --ppo.gd-set"):
        resolve(Args(randomize=True, wide=True, backend="jax"), given={"ppo.gd_set", "randomize", "wide", "backend"})
    with pytest.raises(ValueError, match="ppo.gd_set: the GD-set network trains with --backend jax only"):
        PPOConfig(gd_set=True).sb3_kwargs(64)


def test_the_compiled_trainer_s_set_network_is_the_saved_agent_s_and_plays_every_k(tmp_path):
    """A few compiled updates over wide draws padded to 8, saved through the SB3 mirror: the saved agent (weights-only
    files) gives the flax network's actions on the padded observations, and plays scenarios of K = 2 and 8 (and
    refuses 9) through its padding; the trainer leaves the padded GDs' scores out of the log-probability."""
    jax = pytest.importorskip("jax")
    pytest.importorskip("gymnax")
    from agents import jax_ppo
    from agents.agent import TrainedAgent
    from agents.evaluation import play
    from agents.jax_to_sb3 import save_jax_agent
    from agents.report import resolve_policy
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    wide = ScenarioRandomizer.wide()
    base = Scenario.paper_default()
    env = DualUAVSecureJaxEnv(base, config=WIDE_CONFIG, k_max=K_MAX, randomizer=wide)
    config = PPOConfig(rollout_size=64, batch_size=32, n_epochs=1, gd_set=True, token_width=8, net_arch=(16, 16))
    trainer = jax_ppo.make_trainer(config, env, env.bank(wide, 4, seed=0), n_envs=4, total_timesteps=256)
    state, metrics = trainer.train(trainer.init(jax.random.key(1)), 2)
    assert np.all(np.isfinite(np.asarray(metrics["value_loss"])))
    np.testing.assert_allclose(np.asarray(state.obs_moments.mean)[LAYOUT.mask], MASK_MOMENTS[0])
    np.testing.assert_allclose(np.asarray(state.obs_moments.var)[LAYOUT.mask], MASK_MOMENTS[1], rtol=1e-6)
    folder = save_jax_agent(tmp_path / "agent", state, config, base, {"algo": "ppo", "env_config": {
        k: getattr(WIDE_CONFIG, k) for k in ("gd_order", "residual_to", "enforce_budgets", "observe_scenario")}},
        env_config=WIDE_CONFIG, k_max=K_MAX)
    agent = TrainedAgent.load(folder)  # the weights-only files, no pickle
    assert agent.k_max == K_MAX and agent.plays(2) and agent.plays(8) and not agent.plays(9)
    want = np.asarray(jax_ppo.deterministic_action(trainer, state, state.obs))
    for i, obs in enumerate(np.asarray(state.obs, dtype=np.float32)):
        got, _ = agent.predict(obs, deterministic=True)
        np.testing.assert_allclose(got, want[i], rtol=1e-4, atol=1e-5)
    for k in (2, 8):
        s = dataclasses.replace(wide, n_gds_range=(k, k)).sample(base, np.random.default_rng(k))
        obs, _ = DualUAVSecureEnv(s, config=WIDE_CONFIG).reset(seed=0)
        got, _ = agent.predict(obs)
        padded = PadGDs(DualUAVSecureEnv(s, config=WIDE_CONFIG), K_MAX).reset(seed=0)[0]
        mean = np.asarray(jax_ppo.deterministic_action(trainer, state, padded[None]))[0]
        np.testing.assert_allclose(got, transition.unpad_action(mean, k, K_MAX), rtol=1e-4, atol=1e-5)
        assert np.isfinite(play(agent, s).score.asse)
    spec = resolve_policy(str(folder))
    nine = base.replace(gd_xy_m=tuple((-160.0 + 40.0 * i, 60.0 * (-1) ** i) for i in range(9)))
    with pytest.raises(ValueError, match="padded to k_max = 8 GDs, it plays scenarios of 1 to 8 GDs"):
        spec.build(nine)
    other, _ = trainer.train(trainer.init(jax.random.key(2)), 2)  # an ensemble of two seeds plays any K as well
    from agents.ensemble import EnsembleAgent

    second = TrainedAgent.load(save_jax_agent(tmp_path / "agent2", other, config, base, agent.settings,
                                              env_config=WIDE_CONFIG, k_max=K_MAX))
    ensemble = EnsembleAgent([agent, second])
    assert ensemble.k_max == K_MAX and ensemble.plays(3)
    obs3, _ = DualUAVSecureEnv(s3 := dataclasses.replace(wide, n_gds_range=(3, 3)).sample(
        base, np.random.default_rng(3)), config=WIDE_CONFIG).reset(seed=0)
    mean = (agent.predict(obs3)[0].astype(np.float64) + second.predict(obs3)[0]) / 2
    np.testing.assert_allclose(ensemble.predict(obs3)[0], mean, rtol=1e-6, atol=1e-7)
    assert ensemble.predict(obs3)[0].shape == (9 + 3,) and np.isfinite(play(ensemble, s3).score.asse)
    weights = jax_ppo._log_prob(jax.numpy.zeros(3), jax.numpy.zeros(3), jax.numpy.ones(3),
                                jax.numpy.asarray([1.0, 0.0, 1.0]))
    assert float(weights) == pytest.approx(2 * (-0.5 - 0.5 * np.log(2 * np.pi)), rel=1e-6)  # two entries, by hand
