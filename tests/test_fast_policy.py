"""agents.fast_policy: the lean deterministic action equals SB3's ``model.predict(obs, deterministic=True)``.

Every comparison is against SB3's predict in this same process: the torch backend (TrainedAgent's default) bit
for bit, the numpy backend to float32 rounding.
"""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)
from agents import TrainedAgent, play
from agents.fast_policy import FastPolicy, UnsupportedPolicyError

MODELS = Path(__file__).parents[1] / "models"
#: the numpy backend's tolerance on actions in the action space's bounds (measured: at most 2e-6 on SAC's
#: 256x256 ReLU network for observations two standard deviations out, a few 1e-7 for PPO)
NUMPY_ATOL = 1e-5


def _sb3(model, obs):
    return model.predict(obs, deterministic=True)[0]


def _check(model, obs_single, obs_batch):
    """Both backends against SB3's predict: one observation at a time and as one batch."""
    for backend in ("torch", "numpy"):
        fast = FastPolicy(model, backend)
        for obs in (obs_single, obs_batch):
            want = np.stack([_sb3(model, o) for o in obs]) if obs is obs_single else _sb3(model, obs)
            got = np.stack([fast(o) for o in obs]) if obs is obs_single else fast(obs)
            assert got.dtype == want.dtype == np.float32 and got.shape == want.shape
            if backend == "torch":
                np.testing.assert_array_equal(got, want)
            else:
                np.testing.assert_allclose(got, want, rtol=1e-6, atol=NUMPY_ATOL)


def _rollout_obs(env, n, seed=0):
    """``n`` observations of an episode with random actions (the raw observations an agent normalises)."""
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    while len(out) < n:
        out.append(obs)
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            obs, _ = env.reset()
    return np.array(out, dtype=np.float32)


@pytest.fixture(scope="module")
def shipped():
    return {name: TrainedAgent.load(MODELS / name) for name in ("ppo", "sac")}


@pytest.mark.parametrize("name", ["ppo", "sac"])
def test_shipped_agents_equal_sb3_predict(shipped, name, scenario):
    agent = shipped[name]
    rng = np.random.default_rng(1)
    # normalised observations, in the training range and two standard deviations out
    _check(agent.model, (rng.normal(size=(20, 33)) * 2).astype(np.float32),
           (rng.normal(size=(64, 33)) * 2).astype(np.float32))
    # TrainedAgent.predict (normalising, then the default fast path) on raw observations of the environment
    raw = _rollout_obs(gym.make("DualUAVSecure-v0", scenario=scenario), 40)
    for obs in (raw[0], raw):
        got, state = agent.predict(obs)
        assert state is None and agent._fast is not None and agent.fast_path_error is None
        np.testing.assert_array_equal(got, _sb3(agent.model, agent.normalize(obs)))


def _pendulum():
    return gym.make("Pendulum-v1")  # actions in [-2, 2]: the clip and the un-scaling away from [-1, 1]


_FRESH = [("ppo", {}, "uav"), ("ppo", {"net_arch": [8], "activation_fn": nn.ReLU}, "uav"),
          ("ppo", {"net_arch": []}, "uav"), ("ppo", {}, "pendulum"),
          ("sac", {}, "uav"), ("sac", {"net_arch": [16], "activation_fn": nn.Tanh}, "uav"), ("sac", {}, "pendulum")]


def _fresh_id(case):
    algo, kwargs, env_name = case
    arch = kwargs.get("net_arch", "default")
    act = kwargs["activation_fn"].__name__ if "activation_fn" in kwargs else "default"
    return f"{algo}-{env_name}-arch{arch}-{act}".replace(" ", "")


@pytest.mark.parametrize("algo,policy_kwargs,env_name", _FRESH, ids=[_fresh_id(c) for c in _FRESH])
def test_fresh_models_equal_sb3_predict(algo, policy_kwargs, env_name, small):
    env = gym.make("DualUAVSecure-v0", scenario=small) if env_name == "uav" else _pendulum()
    if algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16, 16], **policy_kwargs})
        head = model.policy.action_net
    else:
        model = SAC("MlpPolicy", env, buffer_size=200, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [32, 32], **policy_kwargs})
        head = model.policy.actor.mu
    n = env.observation_space.shape[0]
    rng = np.random.default_rng(2)
    single, batch = rng.normal(size=(10, n)).astype(np.float32), rng.normal(size=(32, n)).astype(np.float32)
    _check(model, single, batch)
    with torch.no_grad():  # large means: PPO's clip and SAC's saturated tanh, in place (the views see it)
        head.weight.mul_(300.0)
    assert np.abs(_sb3(model, batch)).max() == pytest.approx(env.action_space.high.max())
    _check(model, single, batch)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_view_of_a_training_model_plays_its_current_weights(algo, small):
    env = gym.make("DualUAVSecure-v0", scenario=small)
    if algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16, 16]})
    else:
        model = SAC("MlpPolicy", env, buffer_size=200, learning_starts=16, batch_size=16, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16, 16]})
    obs = np.random.default_rng(3).normal(size=(16, env.observation_space.shape[0])).astype(np.float32)
    for backend in ("torch", "numpy"):
        agent = TrainedAgent.from_training(model, None, small, {"algo": algo})
        agent.fast_backend = backend
        before = agent.predict(obs)[0]
        model.learn(64, reset_num_timesteps=False)  # the optimiser updates the weights in place
        after = agent.predict(obs)[0]
        assert not np.array_equal(before, after)
        np.testing.assert_allclose(after, _sb3(model, obs), rtol=0, atol=0 if backend == "torch" else NUMPY_ATOL)
        lin = model.policy.action_net if algo == "ppo" else model.policy.actor.mu
        with torch.no_grad():
            lin.weight.data = lin.weight.data * 2.0  # a parameter's storage replaced: the views are made again
        np.testing.assert_allclose(agent.predict(obs)[0], _sb3(model, obs), rtol=0,
                                   atol=0 if backend == "torch" else NUMPY_ATOL)


def test_replay_of_the_shipped_ppo_agent_gives_sb3s_plan(scenario):
    """models/ppo on the paper scenario: the default fast path plays SB3's plan exactly (to 1e-9 m, in fact bit
    for bit); the numpy backend's plan differs by float32 rounding carried over 40 slots."""
    episodes = {}
    for backend in (None, "torch", "numpy"):
        agent = TrainedAgent.load(MODELS / "ppo")
        agent.fast_backend = backend
        episodes[backend] = play(agent, scenario)
        assert (agent._fast is None) == (backend is None)
    ref = episodes[None]
    for backend, tol in (("torch", 1e-9), ("numpy", 1e-3)):
        ep = episodes[backend]
        for field in ("u", "j"):
            assert np.abs(getattr(ep.plan, field) - getattr(ref.plan, field)).max() <= tol, (backend, field)
        for field in ("p_gd", "p_j"):
            np.testing.assert_allclose(getattr(ep.plan, field), getattr(ref.plan, field), rtol=1e-6, atol=tol)
        np.testing.assert_array_equal(ep.plan.schedule, ref.plan.schedule)
        assert ep.episode_return == pytest.approx(ref.episode_return, rel=0 if backend == "torch" else 1e-6)
    assert episodes["torch"].episode_return == ref.episode_return


class _Extractor(BaseFeaturesExtractor):
    def __init__(self, space):
        super().__init__(space, features_dim=8)
        self.linear = nn.Linear(space.shape[0], 8)

    def forward(self, obs):
        return self.linear(obs)


class _Subclass(ActorCriticPolicy):
    pass


_UNSUPPORTED = [
    ("gSDE", lambda env: PPO("MlpPolicy", env, use_sde=True, device="cpu"), "use_sde"),
    ("ELU", lambda env: PPO("MlpPolicy", env, policy_kwargs={"activation_fn": nn.ELU}, device="cpu"), "ELU"),
    ("extractor", lambda env: PPO("MlpPolicy", env, policy_kwargs={"features_extractor_class": _Extractor},
                                  device="cpu"), "_Extractor"),
    ("subclass", lambda env: PPO(_Subclass, env, device="cpu"), "_Subclass"),
    ("TD3", lambda env: TD3("MlpPolicy", env, buffer_size=10, device="cpu"), "TD3Policy"),
    ("SAC gSDE", lambda env: SAC("MlpPolicy", env, use_sde=True, buffer_size=10, device="cpu"), "use_sde"),
    ("float64", lambda env: _double(PPO("MlpPolicy", env, device="cpu")), "float64"),
]


def _double(model):
    model.policy.double()
    return model


@pytest.mark.parametrize("make,match", [u[1:] for u in _UNSUPPORTED], ids=[u[0] for u in _UNSUPPORTED])
def test_unsupported_policies_raise(make, match, small):
    model = make(gym.make("DualUAVSecure-v0", scenario=small))
    for backend in ("torch", "numpy"):
        with pytest.raises(UnsupportedPolicyError, match=match):
            FastPolicy(model, backend)


def test_a_policy_made_unsupported_after_the_build_raises(small):
    model = PPO("MlpPolicy", gym.make("DualUAVSecure-v0", scenario=small), device="cpu")
    fast = FastPolicy(model, "numpy")
    obs = np.zeros(model.observation_space.shape, np.float32)
    fast(obs)
    model.policy.double()  # new parameter storage, float64: checked again, not computed in float64
    with pytest.raises(UnsupportedPolicyError, match="float64"):
        fast(obs)


def test_an_unsupported_policy_plays_through_sb3s_predict(small):
    env = gym.make("DualUAVSecure-v0", scenario=small)
    model = PPO("MlpPolicy", env, policy_kwargs={"activation_fn": nn.ELU}, device="cpu", seed=0)
    agent = TrainedAgent(model, small, {"algo": "ppo"})
    obs = np.random.default_rng(4).normal(size=env.observation_space.shape).astype(np.float32)
    with pytest.warns(RuntimeWarning, match="ELU"):
        got = agent.predict(obs)[0]
    assert agent._fast is None and "ELU" in agent.fast_path_error
    np.testing.assert_array_equal(got, _sb3(model, obs))


def test_shapes_inputs_and_the_stochastic_path(shipped):
    agent = shipped["ppo"]
    model, fast = agent.model, FastPolicy(agent.model)
    obs = np.random.default_rng(5).normal(size=33).astype(np.float32)
    assert fast(obs).shape == (13,) and fast(obs[None]).shape == (1, 13)
    np.testing.assert_array_equal(fast(obs.astype(np.float64)), fast(obs))  # rounded to float32, as SB3 does
    np.testing.assert_array_equal(fast(obs.tolist()), _sb3(model, obs))
    for bad in (np.zeros(32, np.float32), np.zeros((2, 3, 33), np.float32)):
        with pytest.raises(ValueError, match="Unexpected observation shape"):
            _sb3(model, bad)
        with pytest.raises(ValueError, match="Unexpected observation shape"):
            fast(bad)
    nan = np.full(33, np.nan, np.float32)  # (SB3 raises too only while torch validates distribution arguments)
    with pytest.raises(ValueError, match="NaN"):
        fast(nan)
    with pytest.raises(ValueError, match="backend"):
        FastPolicy(model, "jax")
    # deterministic=False is SB3's (sampled) predict; switching the backend builds a new FastPolicy
    calls = []
    spy = TrainedAgent(model, agent.scenario, agent.settings)
    spy.model = type("Spy", (), {"policy": model.policy,
                                 "predict": lambda self, *a, **k: calls.append(k) or model.predict(*a, **k)})()
    spy.predict(obs, deterministic=False)
    assert calls == [{"state": None, "episode_start": None, "deterministic": False}] and spy._fast is None
    spy.predict(obs)
    assert len(calls) == 1 and spy._fast.backend == "torch"
    spy.fast_backend = "numpy"
    spy.predict(obs)
    assert len(calls) == 1 and spy._fast.backend == "numpy"
