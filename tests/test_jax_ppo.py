"""The compiled PPO's pieces against hand-computed values, and a few updates of the whole (issue #23)."""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")
pytest.importorskip("gymnax")
import jax.numpy as jnp  # noqa: E402
from flax import linen as nn  # noqa: E402

from agents import jax_ppo  # noqa: E402
from agents.config import PPOConfig  # noqa: E402


def test_gae_on_a_three_step_trajectory_by_hand():
    # one environment: rewards 1, 2, 3; values 0.5, 1.0, 1.5; the episode ends after step 1; bootstrap 2.0 after 2
    gamma, lam = 0.9, 0.8
    rewards, values = jnp.array([[1.0], [2.0], [3.0]]), jnp.array([[0.5], [1.0], [1.5]])
    dones = jnp.array([[0.0], [1.0], [0.0]])
    adv, ret = jax_ppo.gae(rewards, values, dones, jnp.array([2.0]), gamma, lam)
    d2 = 3.0 + gamma * 2.0 - 1.5  # step 2 bootstraps on the last value
    d1 = 2.0 - 1.0  # step 1 ends its episode: no bootstrap, no advantage carried back into it
    d0 = 1.0 + gamma * 1.0 - 0.5
    a2, a1 = d2, d1
    a0 = d0 + gamma * lam * a1
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ret)[:, 0], [a0 + 0.5, a1 + 1.0, a2 + 1.5], rtol=1e-6)


def test_clipped_surrogate_by_hand():
    # ratios 1.5 (clipped to 1.2 for a positive advantage), 0.5 (clipped to 0.8 but min keeps 0.5*A for A > 0),
    # 1.5 with a negative advantage (min picks the unclipped 1.5 * -1)
    log_ratio = jnp.log(jnp.array([1.5, 0.5, 1.5]))
    adv = jnp.array([2.0, 1.0, -1.0])
    want = -np.mean([min(1.5 * 2.0, 1.2 * 2.0), min(0.5 * 1.0, 0.8 * 1.0), min(1.5 * -1.0, 1.2 * -1.0)])
    assert float(jax_ppo.clipped_surrogate(log_ratio, adv, 0.2)) == pytest.approx(want, rel=1e-6)


def test_annealed_step_size_is_sb3s_linear_schedule():
    config = PPOConfig(learning_rate=1e-3, anneal_lr=True)
    rates = [float(jax_ppo.learning_rate_at(config, u, 100, 400)) for u in range(5)]
    np.testing.assert_allclose(rates, [7.5e-4, 5e-4, 2.5e-4, 0.0, 0.0], atol=1e-12)
    assert float(jax_ppo.learning_rate_at(PPOConfig(learning_rate=1e-3), 3, 100, 400)) == pytest.approx(1e-3)


def test_running_moments_equal_the_whole_samples_moments():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (n, 4)) for n in (5, 17, 2)]
    m = jax_ppo.Moments(jnp.zeros(4), jnp.ones(4), jnp.asarray(1e-4))
    for b in batches:
        m = jax_ppo.update_moments(m, jnp.asarray(b))
    whole = np.concatenate(batches)
    # the prior (mean 0, variance 1, weight 1e-4) moves the moments by about 1e-4 / 24 of their size
    np.testing.assert_allclose(np.asarray(m.mean), whole.mean(axis=0), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(np.asarray(m.var), whole.var(axis=0), rtol=1e-4)
    assert float(m.count) == pytest.approx(24 + 1e-4)
    obs = jnp.asarray(whole[:3])
    np.testing.assert_allclose(np.asarray(jax_ppo.normalize(m, obs)),
                               np.clip((whole[:3] - m.mean) / np.sqrt(m.var + 1e-8), -10, 10), rtol=1e-5)


def test_networks_start_as_sb3s():
    actor = jax_ppo.Actor(3, (8, 8), -1.0)
    params = actor.init(jax.random.key(0), jnp.zeros((1, 5)))["params"]
    np.testing.assert_array_equal(np.asarray(params["log_std"]), -np.ones(3))
    w = np.asarray(params["Dense_0"]["kernel"])  # orthogonal with gain sqrt(2): W^T W = 2 I (5 x 8: rows orthogonal)
    np.testing.assert_allclose(w @ w.T, 2.0 * np.eye(5), atol=1e-5)
    assert np.abs(np.asarray(params["Dense_2"]["kernel"])).max() < 0.05  # the mean's gain 0.01: near-zero actions


@pytest.mark.parametrize("shape", [(5, 8), (8, 5), (64, 64), (64, 1)])
def test_the_orthogonal_initializer_is_flaxs_with_the_qr_on_the_host(shape):
    key = jax.random.key(7)
    ours = np.asarray(jax.jit(jax.vmap(lambda k: jax_ppo.orthogonal(1.5)(k, shape)))(jax.random.split(key, 3)))
    flax = np.stack([np.asarray(nn.initializers.orthogonal(1.5)(k, shape)) for k in jax.random.split(key, 3)])
    np.testing.assert_allclose(ours, flax, atol=1e-5)  # the same draw and sign fix; QRs differ in rounding only
    small = min(shape)
    gram = np.einsum("bij,bik->bjk", ours, ours) if shape[0] >= shape[1] else np.einsum("bji,bki->bjk", ours, ours)
    np.testing.assert_allclose(gram, np.broadcast_to(2.25 * np.eye(small), gram.shape), atol=1e-5)


def test_a_few_updates_train_and_seeds_vmap():
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    env = DualUAVSecureJaxEnv()
    config = PPOConfig(rollout_size=160, batch_size=80, n_epochs=2)
    trainer = jax_ppo.make_trainer(config, env, env.default_params, n_envs=4, total_timesteps=640)
    states = jax.vmap(trainer.init)(jax.random.split(jax.random.key(0), 2))
    states, metrics = jax.jit(jax.vmap(lambda s: trainer.train(s, 2)))(states)
    assert metrics["policy_loss"].shape == (2, 2)  # seeds x updates
    assert np.all(np.isfinite(np.asarray(metrics["value_loss"])))
    assert np.asarray(states.update).tolist() == [2, 2]
    # the two seeds differ, and each moved away from its start
    a0 = np.asarray(states.actor["params"]["Dense_2"]["kernel"])
    assert not np.allclose(a0[0], a0[1])
    one = trainer.init(jax.random.key(0))
    assert float(one.obs_moments.count) == pytest.approx(4 + 1e-4)  # the first observations counted
    moved = jax.tree.map(lambda x: x[0], states)
    assert float(moved.obs_moments.count) == pytest.approx(4 + 1e-4 + 2 * 160)
    action = jax_ppo.deterministic_action(trainer, moved, one.obs)
    assert action.shape == (4, env.num_actions) and float(jnp.abs(action).max()) <= 1.0


def test_a_jax_agent_saved_as_an_sb3_folder_plays_the_same_actions(tmp_path):
    from agents.agent import TrainedAgent
    from agents.evaluation import play
    from agents.jax_to_sb3 import save_jax_agent
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    env = DualUAVSecureJaxEnv()
    config = PPOConfig(rollout_size=160, batch_size=80, n_epochs=2)
    trainer = jax_ppo.make_trainer(config, env, env.default_params, n_envs=4, total_timesteps=640)
    state, _ = trainer.train(trainer.init(jax.random.key(3)), 2)
    folder = save_jax_agent(tmp_path / "agent", state, config, env.scenario, {"algo": "ppo"})
    agent = TrainedAgent.load(folder)
    assert agent.settings["backend"] == "jax"
    obs = np.asarray(state.obs, dtype=np.float32)  # raw observations met in training
    want = np.asarray(jax_ppo.deterministic_action(trainer, state, state.obs))
    for i in range(obs.shape[0]):
        got, _ = agent.predict(obs[i], deterministic=True)
        np.testing.assert_allclose(got, want[i], rtol=1e-4, atol=1e-5)  # float32 in both, two libraries' matmuls
    episode = play(agent, env.scenario)  # graded as any SB3 agent
    assert np.isfinite(episode.score.asse)
