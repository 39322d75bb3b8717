"""The opt-in budget projection (EnvConfig.enforce_budgets): hand-computed values, invariants, properties."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uav_secure_env  # noqa: F401
from uav_secure_env import PlanPolicy, Scenario, ScenarioRandomizer, budgets, core, physics, score_plan

PAPER = Scenario.paper_default()
C = core.StepConstants.of(PAPER)
ROTOR = C.rotor_u
DT = C.slot_s


def power(v: float) -> float:
    return physics.propulsion_power_horizontal(v, **PAPER.rotor("u"))


def test_least_power_speed_of_the_paper_rotor():
    v_star = budgets.minimum_power_speed(ROTOR, 25.0)
    # P'(v*) = 0: the central difference vanishes, and every grid speed costs at least P(v*)
    assert abs(power(v_star + 1e-4) - power(v_star - 1e-4)) < 1e-7
    grid = np.linspace(0.0, 25.0, 2501)
    assert power(v_star) <= physics.propulsion_power_horizontal(grid, **PAPER.rotor("u")).min() + 1e-12
    assert 9.0 < v_star < 11.0  # Table II's rotor: 126.0 W at 10 m/s, the bottom of the curve
    assert budgets.horizontal_power_is_convex_above_minimum(ROTOR, 25.0)


def test_energy_to_go_by_hand():
    v_star = C.v_star_u
    assert budgets.energy_to_go(0.0, 0, DT, ROTOR, v_star) == 0.0
    assert budgets.energy_to_go(17.0, 1, DT, ROTOR, v_star) == pytest.approx(power(17.0), rel=1e-12)
    assert budgets.energy_to_go(3.0, 1, DT, ROTOR, v_star) == pytest.approx(power(3.0), rel=1e-12)  # forced, slow
    # two or more intervals: constant speed when that is at least v*, else v* on a detour
    assert budgets.energy_to_go(300.0, 10, DT, ROTOR, v_star) == pytest.approx(10 * power(30.0), rel=1e-12)
    assert budgets.energy_to_go(20.0, 10, DT, ROTOR, v_star) == pytest.approx(10 * power(v_star), rel=1e-12)
    # the scalar and the numpy path agree
    d, m = np.array([0.0, 17.0, 300.0, 20.0]), np.array([0, 1, 10, 10])
    np.testing.assert_allclose(budgets.energy_to_go(d, m, DT, ROTOR, v_star),
                               [budgets.energy_to_go(float(a), int(b), DT, ROTOR, v_star) for a, b in zip(d, m)],
                               rtol=1e-14)


@settings(max_examples=200, deadline=None)
@given(st.floats(-300, 300), st.floats(-300, 300), st.floats(-300, 300), st.floats(-300, 300), st.integers(0, 30),
       st.floats(-1, 1), st.floats(-1, 1))
def test_the_safe_step_costs_exactly_the_least_energy_and_stays_in_both_discs(cx, cy, tx, ty, left, ox, oy):
    """From any state that can reach q^F, the safe step costs E(D, M) (move plus energy to go afterwards)."""
    v_max, v_star = 25.0, C.v_star_u
    dist = math.hypot(tx - cx, ty - cy)
    if dist > (left + 1) * v_max * DT:  # the endpoint projection never leaves such a state
        return
    px, py = cx + ox * v_max, cy + oy * v_max
    sx, sy = budgets.safe_horizontal_step(cx, cy, tx, ty, px, py, left, DT, v_star)
    step = math.hypot(sx - cx, sy - cy)
    rest = math.hypot(tx - sx, ty - sy)
    assert step <= v_max * DT * (1 + 1e-12) + 1e-9
    assert rest <= left * v_max * DT * (1 + 1e-12) + 1e-9
    cost = power(step / DT) + budgets.energy_to_go(rest, left, DT, ROTOR, v_star)
    least = budgets.energy_to_go(dist, left + 1, DT, ROTOR, v_star)
    assert cost == pytest.approx(least, rel=1e-9, abs=1e-6)


def _random_episode(env, rng, wide: float = 1.0):
    obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
    penalties, done = 0.0, False
    while not done:
        _, _, done, _, info = env.step(rng.uniform(-wide, wide, env.action_space.shape))
        penalties += info["penalty_energy"] + info["penalty_it"]
    return score_plan(env.unwrapped.scenario, env.unwrapped.episode_plan()), penalties


_BUDGET_KEYS = ("propulsion_hor_u", "propulsion_ver_u", "propulsion_hor_j", "propulsion_ver_j", "interference")


@pytest.mark.parametrize("seed", range(4))
def test_random_play_keeps_every_budget_and_the_interference_limit(seed):
    """Uniform random actions break the budgets without the projection and never with it (random layouts)."""
    randomizer = ScenarioRandomizer()
    free = gym.make("DualUAVSecure-v0", randomizer=randomizer)
    held = gym.make("DualUAVSecure-v0", randomizer=randomizer, config={"enforce_budgets": True})
    broken = 0
    for episode in range(5):
        score, _ = _random_episode(free, np.random.default_rng([seed, episode]))
        broken += any(k in score.violations for k in _BUDGET_KEYS)
        score, penalties = _random_episode(held, np.random.default_rng([seed, episode]))
        assert not set(score.violations) & set(_BUDGET_KEYS), score.violations
        assert penalties == 0.0
    assert broken == 5  # the projection is what keeps them


def test_a_tight_scenario_is_held_too(small):
    """J with a budget just above its cheapest flight and a low Gamma: still no budget or IT violation."""
    u_hor, _ = small.minimum_budgets("u")  # the cheapest flights' average horizontal powers
    j_hor, _ = small.minimum_budgets("j")
    tight = small.replace(j_hor_budget_w=j_hor + 0.5, u_hor_budget_w=u_hor + 1.0, j_ver_budget_w=0.0,
                          gamma_w=small.gamma_w / 10)
    env = gym.make("DualUAVSecure-v0", scenario=tight, config={"enforce_budgets": True})
    rng = np.random.default_rng(3)
    for _ in range(20):
        score, penalties = _random_episode(env, rng, wide=1.5)
        assert not set(score.violations) & set(_BUDGET_KEYS), score.violations
        assert penalties == 0.0


def test_the_projection_is_the_identity_on_a_feasible_plan():
    """BCD's plan replays step for step, bit for bit, with and without the projection."""
    from solvers import solve

    plan = solve(PAPER).plan
    plans = []
    for enforce in (False, True):
        env = gym.make("DualUAVSecure-v0", config={"enforce_budgets": enforce})
        policy = PlanPolicy(PAPER, plan)
        obs, _ = env.reset(seed=0)
        done = False
        while not done:
            obs, _, done, _, _ = env.step(policy.predict(obs)[0])
        plans.append(env.unwrapped.episode_plan())
    for field in ("u", "j", "p_gd", "p_j", "schedule"):
        np.testing.assert_array_equal(getattr(plans[0], field), getattr(plans[1], field), err_msg=field)


def test_interference_scaling_keeps_the_split_and_reaches_gamma():
    gamma = PAPER.gamma_w
    scale = budgets.interference_scale(4 * gamma, gamma)
    assert scale == pytest.approx(0.25, rel=1e-15)
    assert budgets.interference_scale(0.5 * gamma, gamma) == 1.0
    # through the environment's helper: J right above P at full power with D1 (next to P) at full power
    c = C
    p_gd, p_j = core.enforce_interference(c, 0.2, 0.1, *PAPER.pu_xy_m, 50.0, *PAPER.pu_xy_m,
                                          float(PAPER.gd_pu_mean_gain[0]))
    assert p_gd / p_j == pytest.approx(2.0, rel=1e-12)
    out = physics.slot_outcome(PAPER, np.array([0.0, 0.0, 30.0]), np.array([*PAPER.pu_xy_m, 50.0]),
                               PAPER.e_track[0], p_gd, p_j, 0)
    assert out.interference == pytest.approx(gamma, rel=1e-12)


def test_rotors_the_projection_cannot_hold_are_refused(monkeypatch):
    """A rotor whose power is not convex above its least-power speed is refused, naming the setting (no rotor of
    the validated ranges tried here is such: the check guards the projection's proof)."""
    for p1, drag, p0 in ((88.63, 0.6, 79.86), (1000.0, 60.0, 5.0), (300.0, 5.0, 5.0), (1000.0, 0.6, 79.86)):
        rotor = core.StepConstants.of(PAPER.replace(u_induced_power_w=p1, u_fuselage_drag_ratio=drag,
                                                    u_blade_power_w=p0, u_hor_budget_w=5000.0)).rotor_u
        assert budgets.horizontal_power_is_convex_above_minimum(rotor, 25.0)
    monkeypatch.setattr(budgets, "horizontal_power_is_convex_above_minimum", lambda rotor, v: False)
    with pytest.raises(ValueError, match="config.enforce_budgets: U's horizontal propulsion power is not convex"):
        gym.make("DualUAVSecure-v0", config={"enforce_budgets": True})
    env = gym.make("DualUAVSecure-v0")  # without the projection nothing needs it
    with pytest.raises(ValueError, match="config.enforce_budgets"):
        env.reset(options={"config": {"enforce_budgets": True}})


def test_enforce_budgets_is_a_boolean():
    with pytest.raises(ValueError, match="config.enforce_budgets: expected true or false"):
        uav_secure_env.EnvConfig(enforce_budgets=1)
    assert uav_secure_env.EnvConfig(enforce_budgets=np.bool_(True)).enforce_budgets is True


def test_vertical_separation_by_hand():
    # 10 m apart horizontally: 15 m needs sqrt(15^2 - 10^2) = 11.18 m of height; 5 m are there
    need = math.sqrt(15.0**2 - 10.0**2)
    za, zb = budgets.separate_vertically(40.0, 45.0, 10.0, 15.0, (30.0, 50.0), (35.0, 60.0))
    assert (za, zb) == pytest.approx((40.0 - (need - 5.0) / 2, 45.0 + (need - 5.0) / 2), rel=1e-15)
    assert math.hypot(10.0, zb - za) == pytest.approx(15.0, rel=1e-12)
    # the upper one has no room: the lower one descends the whole way
    za, zb = budgets.separate_vertically(40.0, 45.0, 10.0, 15.0, (30.0, 50.0), (45.0, 45.0))
    assert (za, zb) == pytest.approx((45.0 - need, 45.0), rel=1e-15)
    # neither has room: unchanged; far enough: unchanged
    assert budgets.separate_vertically(40.0, 45.0, 10.0, 15.0, (40.0, 40.0), (45.0, 45.0)) == (40.0, 45.0)
    assert budgets.separate_vertically(40.0, 41.0, 15.0, 15.0, (30.0, 50.0), (30.0, 50.0)) == (40.0, 41.0)
    # arrays: the same rows as floats
    out = budgets.separate_vertically(np.array([40.0, 40.0]), np.array([45.0, 41.0]), np.array([10.0, 15.0]), 15.0,
                                      (np.array([30.0, 30.0]), np.array([50.0, 50.0])),
                                      (np.array([35.0, 30.0]), np.array([60.0, 50.0])))
    np.testing.assert_allclose(out[0], [40.0 - (need - 5.0) / 2, 40.0], rtol=1e-15)


def test_vertical_interval_by_hand():
    # U (20 N) at 60 m, q^F at 30 m, 2 intervals left after this move, 10 m/s, 1 s: reach [30 - 20, 30 + 20] = [30, 50]
    # after the band; the speed [50, 70]; 100 W x s of climbing budget left: up to 5 m of climb
    low, high = budgets.vertical_interval(60.0, 30.0, 100.0, 20.0, 1.0, 10.0, 2, 30.0, 150.0)
    assert (low, high) == (50.0, 50.0)
    low, high = budgets.vertical_interval(40.0, 30.0, 100.0, 20.0, 1.0, 10.0, 5, 30.0, 150.0)
    assert (low, high) == (30.0, 45.0)  # climbing 5 m more costs the 100 W x s left
    assert budgets.vertical_interval(40.0, 30.0, 100.0, 20.0, 1.0, 10.0, 0, 30.0, 150.0) == (30.0, 30.0)


def test_separation_removes_the_end_of_flight_breach():
    """U and J close at slot N - 1 at 10 m horizontally: the projection parts them within their ranges."""
    s = PAPER
    c = core.StepConstants.of(s)
    u, j = (190.0, 0.0, 40.0), (195.0, 0.0, 45.0)
    u_next, j_next = [190.0, 0.0, 40.0], [200.0, 0.0, 45.0]
    zu, zj = core.keep_apart(c, u, j, u_next, j_next, tuple(s.e_track[-1]), 1, [0.0, 0.0, 0.0, 0.0])
    assert math.hypot(10.0, zj - zu) >= 15.0 - 1e-9
    assert 30.0 <= zu <= 40.0 and 45.0 <= zj <= 60.0  # U can still land at 30 m, J at 50 m, in one move


@settings(max_examples=200, deadline=None)
@given(st.floats(-150, 150), st.floats(-60, 60), st.floats(0, 2 * math.pi), st.floats(0.0, 1.0), st.integers(2, 30),
       st.floats(0.0, 1.0))
def test_the_projected_move_fits_and_lies_at_the_boundary(cx, cy, heading, speed, left, slack):
    """Where the proposal breaks the budget, the move found fits it and lies within 1e-6 of the segment's length of
    the boundary (the point 1e-6 further towards the proposal does not fit)."""
    tx, ty, v_star = 200.0, 0.0, C.v_star_u
    if math.hypot(tx - cx, ty - cy) > left * 25.0:
        return
    px, py = cx + 25.0 * speed * math.cos(heading), cy + 25.0 * speed * math.sin(heading)
    if math.hypot(tx - px, ty - py) > left * 25.0:
        return

    def cost(x, y):
        return (power(math.hypot(x - cx, y - cy) / DT)
                + budgets.energy_to_go(math.hypot(tx - x, ty - y), left, DT, ROTOR, v_star))

    sx, sy = budgets.safe_horizontal_step(cx, cy, tx, ty, px, py, left, DT, v_star)
    least, proposed = cost(sx, sy), cost(px, py)
    if proposed <= least * (1 + 1e-9):
        return
    energy = least + slack * (proposed - least) * 0.999  # between the safe point's cost and the proposal's
    x, y = budgets.project_horizontal_energy(cx, cy, px, py, tx, ty, energy, left, DT, ROTOR, v_star)
    assert cost(x, y) <= energy * (1 + 1e-12)  # (the test rounds hypot, the function sqrt: the last digit)
    t = math.hypot(x - sx, y - sy) / max(math.hypot(px - sx, py - sy), 1e-300)  # from the safe point to the proposal
    closer = t + 1e-6
    if closer < 1.0:
        assert cost(sx + closer * (px - sx), sy + closer * (py - sy)) > energy
