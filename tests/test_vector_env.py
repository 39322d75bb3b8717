"""The native vector environment against B single environments, and SB3 on it against DummyVecEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from hypothesis import given, settings
from hypothesis import strategies as st

import uav_secure_env  # noqa: F401
from agents.factory import make_vec_env
from uav_secure_env import ScenarioRandomizer, actions, physics
from uav_secure_env.vector_env import DualUAVSecureVectorEnv

torch.set_num_threads(1)


def _sync(scenario, b, autoreset_mode=AutoresetMode.NEXT_STEP, **kwargs):
    return SyncVectorEnv([lambda: gym.make("DualUAVSecure-v0", scenario=scenario, **kwargs) for _ in range(b)],
                         autoreset_mode=autoreset_mode)


def _assert_same_step(native, sync, t):
    for name, x, y in zip(("obs", "reward", "terminated", "truncated"), native[:4], sync[:4]):
        assert x.shape == y.shape and x.dtype == y.dtype, (t, name)
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15, err_msg=f"step {t}: {name}")
    _assert_same_info(native[4], sync[4], f"step {t}: info")


def _assert_same_info(x_info, y_info, where):
    assert x_info.keys() == y_info.keys(), (where, set(x_info) ^ set(y_info))
    for key, y in y_info.items():
        x = x_info[key]
        if isinstance(y, dict):  # SAME_STEP's final_info
            _assert_same_info(x, y, f"{where}[{key!r}]")
        elif key == "final_obs":  # an object array: the last observation of each ended environment, else None
            assert [o is None for o in x] == [o is None for o in y], where
            for a, b in zip(x, y):
                if b is not None:
                    assert a.dtype == b.dtype and a.shape == b.shape, where
                    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=f"{where}[final_obs]")
        else:
            assert x.dtype.kind == y.dtype.kind, (where, key)
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15, err_msg=f"{where}[{key!r}]")


def test_make_vec_returns_the_native_env_with_autoreset_declared():
    envs = gym.make_vec("DualUAVSecure-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, DualUAVSecureVectorEnv)
    assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (3, *envs.single_observation_space.shape)
    assert envs.action_space.shape == (3, *envs.single_action_space.shape)
    assert envs.observation_space.dtype == np.float32 and envs.action_space.dtype == np.float32


@pytest.mark.parametrize("variant", ["plain", "randomized", "distinct_uavs", "enforced", "enforced_distinct_uavs",
                                     "sorted", "residual", "residual_climb", "same_step", "same_step_randomized",
                                     "disabled"])
def test_same_observations_rewards_and_infos_as_single_envs(small, variant):
    """B = 4 environments, three episodes each (so NEXT_STEP autoresets happen), wide random actions.

    ``distinct_uavs`` gives J other rotor constants and weight than U: the vector environment moves
    both UAVs of all environments as one batch, each row with its own UAV's constants. ``enforced``
    turns on ``enforce_budgets`` (with the randomizer): the budget projections on both paths;
    ``sorted`` lists the GDs by x (``gd_order``), ``residual`` adds the tour heuristic's action to the
    policy's (``residual_to``; ``residual_climb``: the climbing tour's), both with the randomizer.
    ``same_step*`` use ``AutoresetMode.SAME_STEP`` on both sides: each episode's last step returns the next
    one's first observation, with the last observation and info under ``final_obs`` and ``final_info``;
    ``disabled`` uses ``AutoresetMode.DISABLED``, the caller resetting the ended environments with
    ``reset_mask``.
    """
    randomized = variant in ("randomized", "enforced", "sorted", "residual", "residual_climb", "same_step_randomized")
    mode = {"same_step": AutoresetMode.SAME_STEP, "same_step_randomized": AutoresetMode.SAME_STEP,
            "disabled": AutoresetMode.DISABLED}.get(variant, AutoresetMode.NEXT_STEP)
    kwargs = {"randomizer": ScenarioRandomizer(gd_x_half_m=150.0)} if randomized else {}
    if variant.startswith("enforced"):
        kwargs["config"] = {"enforce_budgets": True}
    if variant == "sorted":
        kwargs["config"] = {"gd_order": "x"}
    if variant.startswith("residual"):
        kwargs["config"] = {"gd_order": "x", "residual_to": "tour-climb" if variant.endswith("climb") else "tour",
                            "enforce_budgets": True}
    if variant.endswith("distinct_uavs"):
        small = small.replace(j_blade_power_w=60.0, j_tip_speed_mps=100.0, j_disc_area_m2=0.4, j_weight_n=25.0,
                              j_fuselage_drag_ratio=0.5)
        assert small.rotor("u") != small.rotor("j") and small.weight("u") != small.weight("j")
    b = 4
    native = gym.make_vec("DualUAVSecure-v0", num_envs=b, vectorization_mode="vector_entry_point", scenario=small,
                          autoreset_mode=mode, **kwargs)
    sync = _sync(small, b, mode, **kwargs)
    obs_n, info_n = native.reset(seed=11)
    obs_s, info_s = sync.reset(seed=11)
    np.testing.assert_array_equal(obs_n, obs_s)
    assert info_n.keys() == info_s.keys()
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(3 * (small.n_slots + 1)):
        a = rng.uniform(-1.5, 1.5, native.action_space.shape).astype(np.float32)
        out_n, out_s = native.step(a), sync.step(a)
        _assert_same_step(out_n, out_s, t)
        ended += int(out_n[2].sum())
        done = out_n[2] | out_n[3]
        if mode is AutoresetMode.DISABLED and done.any():  # the caller resets what ended, on both sides
            obs_n, info_n = native.reset(options={"reset_mask": done})
            obs_s, info_s = sync.reset(options={"reset_mask": done})
            np.testing.assert_array_equal(obs_n, obs_s)
            _assert_same_info(info_n, info_s, f"reset after step {t}")
    # NEXT_STEP: an episode is N steps plus the autoreset step; SAME_STEP and DISABLED: N steps
    assert ended == b * (3 if mode is AutoresetMode.NEXT_STEP else 3 * (small.n_slots + 1) // small.n_slots)
    if randomized:
        assert len({s.gd_xy_m for s in native.unwrapped.scenarios}) == b


def test_truncation_matches_time_limit(small):
    b = 2
    native = gym.make_vec("DualUAVSecure-v0", num_envs=b, vectorization_mode="vector_entry_point", scenario=small,
                          max_episode_steps=5)
    sync = _sync(small, b, max_episode_steps=5)
    native.reset(seed=0)
    sync.reset(seed=0)
    a = np.zeros(native.action_space.shape, dtype=np.float32)
    for t in range(12):
        out_n, out_s = native.step(a), sync.step(a)
        _assert_same_step(out_n, out_s, t)
        if t == 4:
            assert out_n[3].all() and not out_n[2].any()


def test_disabled_autoreset_and_reset_mask(small):
    envs = DualUAVSecureVectorEnv(3, scenario=small, autoreset_mode="Disabled")
    first, _ = envs.reset(seed=0)
    a = np.zeros(envs.action_space.shape, dtype=np.float32)
    for _ in range(small.n_slots):
        obs, _, terminated, _, _ = envs.step(a)
    assert terminated.all()
    with pytest.raises(RuntimeError, match="have ended"):
        envs.step(a)
    mask = np.array([True, False, True])
    obs, info = envs.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[mask], first[mask])
    np.testing.assert_array_equal(info["_slot"], mask)
    with pytest.raises(RuntimeError, match=r"\[1\]"):
        envs.step(a)


def test_bad_input_is_a_clear_error(small):
    envs = DualUAVSecureVectorEnv(2, scenario=small)
    with pytest.raises(RuntimeError, match="before reset"):
        envs.step(np.zeros(envs.action_space.shape))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="actions: expected shape"):
        envs.step(np.zeros((3, envs.single_action_space.shape[0])))
    bad = np.zeros(envs.action_space.shape)
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"environments \[1\]"):
        envs.step(bad)
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": [1, 0]})
    with pytest.raises(ValueError, match="unknown keys"):
        envs.reset(options={"scenario": small})
    with pytest.raises(ValueError, match="num_envs"):
        DualUAVSecureVectorEnv(0)
    with pytest.raises(ValueError, match="autoreset_mode: must be one of"):
        DualUAVSecureVectorEnv(2, autoreset_mode="Sometimes")


def test_sb3_adapter_matches_dummy_vec_env(small):
    """Same observations, rewards, dones, terminal observations and Monitor episode stats."""
    dummy = make_vec_env(small, 3, 5, normalize=False, vectorization="dummy")
    native = make_vec_env(small, 3, 5, normalize=False, vectorization="native")
    np.testing.assert_array_equal(dummy.reset(), native.reset())
    rng = np.random.default_rng(2)
    episodes = 0
    for t in range(2 * small.n_slots + 3):
        a = rng.uniform(-1.2, 1.2, (3, dummy.action_space.shape[0])).astype(np.float32)
        obs_d, rew_d, done_d, info_d = dummy.step(a)
        obs_n, rew_n, done_n, info_n = native.step(a)
        np.testing.assert_array_equal(obs_d, obs_n, err_msg=f"step {t}")
        np.testing.assert_array_equal(rew_d, rew_n)
        assert rew_d.dtype == rew_n.dtype
        np.testing.assert_array_equal(done_d, done_n)
        for d, n in zip(info_d, info_n):
            assert d["TimeLimit.truncated"] == n["TimeLimit.truncated"]
            assert ("episode" in d) == ("episode" in n)
            if "episode" in d:
                episodes += 1
                assert (d["episode"]["r"], d["episode"]["l"]) == (n["episode"]["r"], n["episode"]["l"])
                np.testing.assert_array_equal(d["terminal_observation"], n["terminal_observation"])
    assert episodes == 6


def test_ppo_learns_the_same_policy_on_both_vectorizations(small):
    from stable_baselines3 import PPO

    params = {}
    for vec in ("dummy", "native"):
        venv = make_vec_env(small, 2, 3, vectorization=vec)
        model = PPO("MlpPolicy", venv, seed=3, device="cpu", n_steps=64, batch_size=64, n_epochs=2,
                    policy_kwargs={"net_arch": [32, 32]})
        model.learn(256)
        params[vec] = model.policy.state_dict()
    assert all(torch.equal(params["dummy"][k], params["native"][k]) for k in params["dummy"])


finite = st.floats(-300.0, 300.0, allow_nan=False)
height = st.floats(5.0, 200.0)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=8, max_size=8), st.lists(height, min_size=3, max_size=3),
       st.floats(0.0, 0.1), st.floats(0.0, 1.0), st.booleans())
def test_scalar_and_numpy_paths_agree(xy, z, p_gd, p_j, active):
    """The single environment computes with math on floats, the vector one with numpy: same formulas, same values."""
    c = physics.ChannelConstants(rho0=1e-4, mu=0.2, alpha_los=2.2, alpha_nlos=3.5, plos_a=10.0, plos_b=0.6,
                                 noise_power=1e-13, r_e=5.0)
    ux, uy, jx, jy, ex, ey, wx, wy = xy
    args = (ux, uy, z[0], jx, jy, z[1], ex, ey, z[2], wx, wy, 1e-9, 20.0, 30.0, p_gd, p_j, active)
    scalar = physics.slot_kernel(c, *args)
    vector = physics.slot_kernel(c, *(np.array([v]) for v in args))
    assert all(isinstance(v, float) for v in scalar)
    np.testing.assert_allclose(np.array(scalar), np.concatenate(vector), rtol=1e-12, atol=1e-300)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-400.0, 400.0), min_size=6, max_size=6), st.floats(1.0, 40.0), st.integers(-1, 8),
       st.floats(-50.0, 250.0), st.floats(0.0, 200.0), st.floats(1.0, 10.0))
def test_projections_agree_on_both_paths(xy, max_step, left, z_proposed, z_target, z_step):
    """The kinematic projections: the scalar branches give what the numpy formulas give."""
    cx, cy, px, py, tx, ty = xy
    scalar = actions.project_horizontal_xy(cx, cy, px, py, tx, ty, max_step, left)
    vector = actions.project_horizontal_xy(*(np.array([v]) for v in xy), max_step, np.array([left]))
    np.testing.assert_allclose(np.array(scalar), np.concatenate(vector), rtol=1e-12, atol=1e-9)
    z_s = actions.project_vertical(z_proposed, z_target, z_step, left, 30.0, 120.0)
    z_v = actions.project_vertical(np.array([z_proposed]), np.array([z_target]), z_step, np.array([left]), 30.0, 120.0)
    assert z_s == pytest.approx(float(z_v[0]), rel=1e-12, abs=1e-12)
