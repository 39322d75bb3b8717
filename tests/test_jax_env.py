"""The JAX environment (uav_secure_env.jax_env) against the numpy one: the same transition, so the same episodes.

x64 (``jax.enable_x64``) for the parity checks: float64 on both sides, compared to 1e-9 relative (measured about
1e-13 here). Not bit for bit: XLA on this CPU contracts ``a * b + c`` into one fused multiply-add (one rounding
instead of two; numpy rounds twice), so the two sides differ in the last bits. With ``enforce_budgets`` those last
bits grow: the budget projection solves ``cost(t) = energy left`` for a point near the least-power speed, where the
cost is flat and a root moves by about the square root of a rounding (1e-8 to 2e-7 relative measured, on the UAVs'
positions and what depends on them); those configurations are compared at 1e-6 (ENFORCED_RTOL). Every case compiles
once; the batches are small so the compile counts stay low (the 100-scenario tables are benchmarks/jax_env.py's).
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the JAX extra (pip install -e '.[jax]'; dev includes it)")
pytest.importorskip("gymnax")

import jax.numpy as jnp  # noqa: E402
from gymnasium.vector import AutoresetMode  # noqa: E402
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper  # noqa: E402

from uav_secure_env import transition  # noqa: E402
from uav_secure_env.config import EnvConfig  # noqa: E402
from uav_secure_env.env import DualUAVSecureEnv  # noqa: E402
from uav_secure_env.jax_env import INFO_KEYS, DualUAVSecureJaxEnv, rollout  # noqa: E402
from uav_secure_env.plan import score_plan  # noqa: E402
from uav_secure_env.randomizer import ScenarioRandomizer  # noqa: E402
from uav_secure_env.scenario import Scenario  # noqa: E402
from uav_secure_env.vector_env import DualUAVSecureVectorEnv  # noqa: E402

PAPER = Scenario.paper_default()
RTOL = 1e-9
ENFORCED_RTOL = 1e-6


def numpy_episodes(venv: DualUAVSecureVectorEnv, actions: np.ndarray):
    """The vector environment's episodes (reset first) through ``actions`` [T, B, A]: float64 observations,
    rewards, terminations and info per step."""
    out = {"obs": [], "reward": [], "terminated": [], **{k: [] for k in INFO_KEYS}}
    for a in actions:
        _, reward, terminated, _, info = venv.step(a)
        out["obs"].append(transition.observe(venv._params, venv._state, venv._layout, None))
        out["reward"].append(reward)
        out["terminated"].append(terminated)
        for key in INFO_KEYS:
            out[key].append(info[key])
    return {k: np.asarray(v) for k, v in out.items()}


def assert_close(name, got, want, rtol=RTOL):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, name
    scale = np.maximum(np.abs(want), 1.0)  # relative, with entries near zero compared absolutely at 1e-9
    err = np.max(np.abs(got - want) / scale)
    assert err <= rtol, f"{name}: {err:.3g} relative (at most {rtol:g})"


CONFIGS = [EnvConfig(), EnvConfig(enforce_budgets=True), EnvConfig(gd_order="x"),
           EnvConfig(residual_to="tour", gd_order="x"),
           EnvConfig(residual_to="tour-climb", gd_order="x", enforce_budgets=True)]


@pytest.mark.parametrize("config", CONFIGS, ids=["default", "enforce", "order-x", "tour", "tour-climb-enforce"])
def test_episodes_equal_the_numpy_vector_environment(config):
    b, steps = 6, PAPER.n_slots
    randomizer = ScenarioRandomizer()
    venv = DualUAVSecureVectorEnv(b, config=config, randomizer=randomizer, autoreset_mode=AutoresetMode.DISABLED)
    venv.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, b, 9 + PAPER.n_gds))
    want = numpy_episodes(venv, actions)
    rtol = ENFORCED_RTOL if config.enforce_budgets else RTOL
    with jax.enable_x64(True):
        env = DualUAVSecureJaxEnv(config=config, randomizer=randomizer, observation_dtype=None)
        got = rollout(env, env.batch(venv.scenarios), actions)
        assert got.obs.dtype == jnp.float64
        assert_close("obs", got.obs, want["obs"], rtol)
        assert_close("reward", got.reward, want["reward"], rtol)
        assert np.array_equal(np.asarray(got.terminated), want["terminated"])
        assert want["terminated"][-1].all() and not want["terminated"][:-1].any()
        for key in INFO_KEYS:
            assert_close(key, got.info[key], want[key], rtol)
        for i, s in enumerate(venv.scenarios):  # the episode's plan, scored by the scorer, as the single env's
            single = DualUAVSecureEnv(scenario=s, config=config)
            single.reset()
            for a in actions[:, i]:
                single.step(a)
            want_score, got_score = score_plan(s, single.episode_plan()), score_plan(s, got.plan(i))
            assert got_score.asse == pytest.approx(want_score.asse, rel=rtol, abs=1e-12)
            assert got_score.feasible == want_score.feasible


def test_padded_scenarios_of_different_k_step_as_their_own_k():
    """K = 2..8 in one vmapped batch padded to 8: each environment gives what an unpadded environment of its own
    K gives for the same action (its entries placed by pad_action)."""
    rng = np.random.default_rng(5)
    config = EnvConfig(gd_order="x", residual_to="tour")
    randomizer = ScenarioRandomizer()
    scenarios, actions, wants = [], [], []
    steps = PAPER.n_slots
    for k in range(2, 9):
        xs = [-120.0 + 280.0 * i / (k - 1) for i in range(k)]  # on both sides of E's track (y = -0.6 x)
        base = PAPER.replace(gd_xy_m=tuple((x, -0.6 * x + 50.0 * (-1) ** i) for i, x in enumerate(xs)))
        venv = DualUAVSecureVectorEnv(1, scenario=base, config=config, randomizer=randomizer,
                                      autoreset_mode=AutoresetMode.DISABLED)
        venv.reset(seed=int(rng.integers(1 << 30)))
        a = rng.uniform(-1, 1, (steps, 1, 9 + k))
        scenarios.append(venv.scenarios[0])
        wants.append(numpy_episodes(venv, a))
        actions.append(transition.pad_action(a[:, 0], k, 8))
    with jax.enable_x64(True):
        env = DualUAVSecureJaxEnv(config=config, k_max=8, randomizer=randomizer, observation_dtype=None)
        got = rollout(env, env.batch(scenarios), np.stack(actions, axis=1))
        for i, (s, want) in enumerate(zip(scenarios, wants)):
            k = s.n_gds
            obs = transition.unpad_observation(np.asarray(got.obs[:, i]), k, 8, residual=True)
            assert_close(f"K={k} obs", obs, want["obs"][:, 0])
            padded = np.asarray(got.obs[:, i])[:, env.layout["u_to_gd"]][:, 2 * k:]
            assert not padded.any()  # the padded GDs show as zeros
            assert_close(f"K={k} reward", got.reward[:, i], want["reward"][:, 0])
            for key in INFO_KEYS:
                assert_close(f"K={k} {key}", got.info[key][:, i], want[key][:, 0])
            assert int(np.max(got.info["scheduled"][:, i])) < k  # a padded GD is never scheduled


def test_gymnax_wrappers_and_a_bank_of_scenarios_under_jit():
    """LogWrapper(FlattenObservationWrapper(env)) stepped by a jitted scan with gymnax's autoreset: returns add up,
    episodes end after N steps, and resets draw different scenarios from the bank (float32, JAX's default)."""
    env = DualUAVSecureJaxEnv(randomizer=ScenarioRandomizer())
    params = env.bank(ScenarioRandomizer(), size=8, seed=0)
    wrapped = LogWrapper(FlattenObservationWrapper(env))
    n = env.n_slots

    @jax.jit
    def play(key):
        obs, state = wrapped.reset(key, params)

        def one(carry, key):
            state, total = carry
            act_key, step_key = jax.random.split(key)
            action = env.action_space(params).sample(act_key)
            obs, state, reward, terminated, truncated, info = wrapped.step(step_key, state, action, params)
            return (state, total + reward), (reward, terminated, info["returned_episode_returns"],
                                             state.env_state.scenario, obs)

        return jax.lax.scan(one, (state, jnp.zeros(())), jax.random.split(key, 3 * n))[1]

    reward, terminated, returns, scenario, obs = play(jax.random.key(0))
    assert obs.dtype == jnp.float32 and obs.shape == (3 * n, env.observation_space(params).shape[0])
    ends = np.flatnonzero(np.asarray(terminated))
    assert ends.tolist() == [n - 1, 2 * n - 1, 3 * n - 1]
    for e, start in zip(ends, [0, n, 2 * n]):
        assert float(returns[e]) == pytest.approx(float(np.sum(reward[start:e + 1])), rel=1e-5)
    assert len(set(np.asarray(scenario)[[0, n, 2 * n]].tolist())) > 1  # (8 scenarios: a repeat has p = 1/64)
    assert np.isfinite(np.asarray(obs)).all()
    space = env.observation_space(params)
    assert (np.asarray(obs) >= np.asarray(space.low)).all() and (np.asarray(obs) <= np.asarray(space.high)).all()


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="k_max: must be an integer >= the scenario's K = 4"):
        DualUAVSecureJaxEnv(k_max=3)
    env = DualUAVSecureJaxEnv()
    with pytest.raises(ValueError, match="scenario: has K = 5 GDs, more than this environment's k_max = 4"):
        env.params_of(PAPER.replace(gd_xy_m=PAPER.gd_xy_m + ((0.0, 120.0),)))
    with pytest.raises(ValueError, match="size: must be an integer >= 1"):
        env.bank(ScenarioRandomizer(), size=0, seed=0)
    with pytest.raises(ValueError, match="jobs: must be an integer >= 1"):
        env.bank(ScenarioRandomizer(), size=4, seed=0, jobs=0)


def test_a_bank_built_by_two_processes_is_the_one_built_here():
    """The wide bank's rows, each with its searched tour's plan (``residual_to="tour-search"``), built by two
    spawned processes: every leaf equal to the rows built in this process (the same code on the same machine)."""
    import jax

    config = EnvConfig(residual_to="tour-search", gd_order="x", observe_scenario=True)
    env = DualUAVSecureJaxEnv(config=config, randomizer=ScenarioRandomizer.wide(), k_max=8)
    here, there = (env.bank(ScenarioRandomizer.wide(), size=6, seed=3, jobs=jobs) for jobs in (1, 2))
    leaves_here, leaves_there = jax.tree.leaves(here), jax.tree.leaves(there)
    assert len(leaves_here) == len(leaves_there)
    for a, b in zip(leaves_here, leaves_there):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("formula", ["power", "row_sum", "arctan2"])
def test_the_xla_friendly_forms_equal_numpys(formula):
    """``xp``'s JAX forms of the formulas XLA compiles to slow code on a CPU (pow and atan2 as scalar library calls,
    short sums as reductions) against numpy's, float64; atan2 over the four quadrants, the axes and the ratios where
    its range reduction switches (tan(3 pi / 8) and 0.66), within 2 ulp."""
    from uav_secure_env import xp

    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(size=4000) * 10.0 ** rng.integers(-3, 4, 4000), [0.0, 1.0, 0.0, 0.0, -1.0]])
    with jax.enable_x64(True):
        if formula == "power":
            ours, ref = jax.jit(lambda a: xp.power(jnp, a, -1.35))(np.abs(x) + 1e-3), (np.abs(x) + 1e-3) ** -1.35
        elif formula == "row_sum":
            ours, ref = jax.jit(lambda a: xp.row_sum(jnp, a))(x.reshape(-1, 5)), x.reshape(-1, 5).sum(axis=1)
        else:
            run = np.abs(rng.normal(size=4000)) * 10.0 ** rng.integers(-3, 4, 4000)
            switch = np.repeat([xp._TAN_3PI_8, 0.66, 1.0], 4) * (1.0 + np.tile([-1e-15, 0.0, 1e-15, 1e-9], 3))
            rise = np.concatenate([x[:4000], run * np.tile(switch, 334)[:4000], [0.0, 0.0, 1.0, -1.0, 2.0]])
            ground = np.concatenate([x[::-1][:4000], run, [0.0, -1.0, 0.0, 0.0, -2.0]])
            ours = jax.jit(lambda a, b: xp.arctan2(jnp, a, b))(rise, ground)
            ref = np.arctan2(rise, ground)
        ours = np.asarray(ours)
    assert ours.dtype == np.float64
    scale = np.abs(x.reshape(-1, 5)).sum(axis=1) if formula == "row_sum" else np.abs(ref)
    if formula == "arctan2":
        assert np.all(np.abs(ours - ref) <= 2 * np.spacing(scale))
        return
    rtol = {"power": 5e-15, "row_sum": 1e-15}[formula]  # power: about |e log x| roundings
    assert np.all(np.abs(ours - ref) <= rtol * scale)


def test_wide_draws_padded_to_k_max_play_as_their_single_environments():
    """Draws of the wide distribution (K, Gamma, budgets, T, powers, R_min and r_E all differ) in one padded batch
    with ``observe_scenario``: each row's observations (unpadded), rewards and plan are its own single environment's,
    and ``pad_observation`` places the single environment's observation where the padded one has it."""
    config = EnvConfig(gd_order="x", residual_to="tour-climb", enforce_budgets=True, observe_scenario=True)
    randomizer = ScenarioRandomizer.wide()
    scenarios = [randomizer.sample(PAPER, np.random.default_rng(s)) for s in (0, 3)]  # K = 8 and 2
    assert sorted(s.n_gds for s in scenarios) == [2, 8]
    steps, k_max = PAPER.n_slots, 8
    rng = np.random.default_rng(1)
    own = [rng.uniform(-1, 1, (steps, 9 + s.n_gds)) for s in scenarios]
    actions = np.stack([transition.pad_action(a, s.n_gds, k_max) for a, s in zip(own, scenarios)], axis=1)
    with jax.enable_x64(True):
        env = DualUAVSecureJaxEnv(config=config, k_max=k_max, randomizer=randomizer, observation_dtype=None)
        got = rollout(env, env.batch(scenarios), actions)
        lay = {"residual": True, "scenario": True}
        for i, (s, a) in enumerate(zip(scenarios, own)):
            single = DualUAVSecureEnv(scenario=s, config=config)
            first, _ = single.reset()
            padded = transition.pad_observation(first, s.n_gds, k_max, **lay)
            assert padded[env.layout["gd_present"]].tolist() == [1.0] * s.n_gds + [0.0] * (k_max - s.n_gds)
            obs, rewards = [], []
            for step_action in a:
                o, r, *_ = single.step(step_action.astype(np.float32))
                obs.append(o)
                rewards.append(r)
            mine = transition.unpad_observation(np.asarray(got.obs[:-1, i]), s.n_gds, k_max, **lay)
            assert np.allclose(mine, np.asarray(obs[:-1]), rtol=1e-6, atol=1e-6)  # float32 observations
            assert_close(f"K={s.n_gds} reward", got.reward[:, i], rewards, ENFORCED_RTOL)
            want, mine = score_plan(s, single.episode_plan()), score_plan(s, got.plan(i))
            assert mine.asse == pytest.approx(want.asse, rel=ENFORCED_RTOL) and mine.feasible == want.feasible
