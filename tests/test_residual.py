"""EnvConfig.residual_to="tour": the action corrects the loitering-tour heuristic; zeros replay it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401
from uav_secure_env import (DualUAVSecureEnv, EnvConfig, Scenario, ScenarioError, ScenarioRandomizer,
                            observation_layout, physics, policies, score_plan)
from uav_secure_env.scenario import constant_speed_track
from uav_secure_env.policies import tour_plan

PAPER = Scenario.paper_default()


def _play(env, actions_of):
    obs, _ = env.reset(seed=0)
    done, total = False, 0.0
    while not done:
        obs, reward, done, _, _ = env.step(actions_of(obs))
        total += reward
    return env.unwrapped.episode_plan(), total


@pytest.mark.parametrize("config", [{}, {"gd_order": "x"}, {"gd_order": "x", "enforce_budgets": True},
                                    {"residual_to": "tour-climb"},
                                    {"residual_to": "tour-climb", "enforce_budgets": True}])
def test_zero_corrections_replay_the_heuristic(config):
    config = {"residual_to": "tour", **config}
    for scenario in (PAPER, ScenarioRandomizer().sample(PAPER, np.random.default_rng(4))):
        env = gym.make("DualUAVSecure-v0", scenario=scenario, config=config)
        plan, total = _play(env, lambda obs: np.zeros(13, dtype=np.float32))
        tour = tour_plan(scenario, climb=config["residual_to"] == "tour-climb")
        np.testing.assert_allclose(plan.u, tour.u, rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan.j, tour.j, rtol=0, atol=1e-9)
        np.testing.assert_allclose(plan.p_gd, tour.p_gd, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(plan.p_j, tour.p_j, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(plan.schedule, tour.schedule)
        score = score_plan(scenario, tour)
        assert score.feasible and total == pytest.approx(score.asse, rel=1e-9)


def test_a_correction_moves_the_uav_and_overrules_the_schedule():
    env = gym.make("DualUAVSecure-v0", config={"residual_to": "tour"})
    env.reset(seed=0)
    tour = tour_plan(PAPER)
    a = np.zeros(13)
    a[1] = 0.2  # U: +0.2 V_xy = 5 m/s north of the heuristic's move
    base = int(tour.schedule[0])
    wanted = (base + 1) % 4
    a[8 + wanted] = 1.0  # another GD's score -0.5 + 1 would tie with the heuristic's +0.5 ...
    a[8 + (base if base >= 0 else 4)] = -0.1  # ... and wins once the heuristic's is lowered
    _, _, _, _, info = env.step(a)
    assert info["scheduled"] == wanted
    v = (tour.u[1, :2] - tour.u[0, :2]) / PAPER.slot_s + np.array([0.0, 5.0])
    v *= min(1.0, PAPER.v_xy_max_mps / np.hypot(*v))  # the speed disc (p01k)
    np.testing.assert_allclose(env.unwrapped._state.u[:2], tour.u[0, :2] + v * PAPER.slot_s, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="residual_to: fixed when the environment is made"):
        env.reset(options={"config": {"residual_to": "none"}})


def test_the_observation_carries_the_heuristics_next_move_and_powers():
    env = gym.make("DualUAVSecure-v0", config={"residual_to": "tour"})
    lay = observation_layout(4, residual=True)
    assert env.observation_space.shape == (lay["base_powers"].stop,) == (41,)
    obs, _ = env.reset(seed=0)
    tour = tour_plan(PAPER)
    for n in range(3):
        step = tour.u[n + 1] - tour.u[n]
        np.testing.assert_allclose(obs[lay["base_u"]], [step[0] / 200.0, step[1] / 200.0, step[2] / 60.0], atol=1e-6)
        np.testing.assert_allclose(obs[lay["base_powers"]], [2 * tour.p_gd[n] / PAPER.p_gd_max_w - 1,
                                                             2 * tour.p_j[n] / PAPER.p_j_max_w - 1], atol=1e-6)
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(np.zeros(13, dtype=np.float32))


# ---------------------------------------------------------------------------- the tour's speed-up is exact
def _reference_tour_track(scenario: Scenario, order: tuple[int, ...] | None = None) -> np.ndarray | None:
    """tour_track as written before its candidates shared their geometry and skipped by mean speed (session 6)."""
    s = scenario
    start, end = s.endpoints("u")
    n_int = s.n_slots - 1
    gds = s.gd_xy[list(policies.axis_order(s) if order is None else order)]
    rotor = s.rotor("u")
    v_loiter = policies._grid_least_power_speed(s, "u")
    half = 0.5 * v_loiter * s.slot_s
    p_loiter = float(physics.propulsion_power_horizontal(v_loiter, **rotor))
    speed_limit, power_limit = s.v_xy_max_mps * (1 - 1e-9), s.u_hor_budget_w * (1 - 1e-6)
    z = constant_speed_track(start, end, s.n_slots)[:, 2]
    for loiter_total in range(n_int - len(gds) - 1, -1, -1):
        per_gd = np.full(len(gds), loiter_total // len(gds))
        per_gd[: loiter_total % len(gds)] += 1
        points = [start[:2]]
        legs = []  # (from, to) of the travel legs, in order, with the loiter points between them
        loiter_paths = []
        for k, w in enumerate(gds):
            nxt = gds[k + 1] if k + 1 < len(gds) else end[:2]
            prev = points[-1]
            heading = (nxt - prev) / max(np.linalg.norm(nxt - prev), 1e-12)
            a_pt, b_pt = w - half * heading, w + half * heading
            shuttle = [a_pt if i % 2 == 0 else b_pt for i in range(per_gd[k] + 1)]
            legs.append((prev, shuttle[0]))
            loiter_paths.append(shuttle)
            points.append(shuttle[-1])
        legs.append((points[-1], end[:2]))
        lengths = np.array([np.linalg.norm(b - a) for a, b in legs])
        travel = n_int - loiter_total
        if travel < len(legs):
            continue
        slots = np.maximum(1, np.floor(lengths / lengths.sum() * travel)).astype(int)
        while slots.sum() < travel:  # give the spare intervals to the fastest legs
            slots[np.argmax(lengths / slots)] += 1
        while slots.sum() > travel:
            slots[np.argmin(np.where(slots > 1, lengths / slots, np.inf))] -= 1
        # the check below on the speeds and powers of the legs and loiters, without building the track:
        # skip a tour that fails it by more than 1e-6 relative (rounding is ~1e-13), which it would fail too
        leg_speed = lengths / (slots * s.slot_s)
        mean_power = (loiter_total * p_loiter + (slots * physics.propulsion_power_horizontal(leg_speed, **rotor)).sum()
                      ) / n_int
        if leg_speed.max() > speed_limit * (1 + 1e-6) or mean_power > power_limit * (1 + 1e-6):
            continue
        track = [start[:2]]
        for leg, ((a, b), m) in enumerate(zip(legs, slots)):
            for i in range(1, m + 1):
                track.append(a + (b - a) * i / m)
            if leg < len(loiter_paths):
                track.extend(loiter_paths[leg][1:])
        xy = np.array(track)
        if len(xy) != s.n_slots:
            continue
        xy[-1] = end[:2]
        speed = np.hypot(*np.diff(xy, axis=0).T) / s.slot_s
        power = physics.propulsion_power_horizontal(speed, **rotor).mean()
        if speed.max() <= speed_limit and power <= power_limit:
            return np.column_stack([xy, z])
    return None


def test_tour_track_is_the_straightforward_search_bit_for_bit():
    """tour_track shares the legs between loiter counts of one parity and skips tours whose mean leg speed breaks
    V_xy before counting their slots (2.2x faster); on 200 distribution draws and 40 missions of other lengths and
    budgets its tracks are identical, bit for bit, to the search written out in full."""
    rng = np.random.default_rng(7)
    draws = [ScenarioRandomizer().sample(PAPER, rng) for _ in range(200)]
    while len(draws) < 240:
        try:
            draws.append(PAPER.replace(duration_s=float(rng.integers(16, 90)),
                                       u_hor_budget_w=float(rng.uniform(150.0, 230.0))))
        except ScenarioError:  # a budget below what the mission needs
            pass
    for s in draws:
        fast, reference = policies.tour_track(s), _reference_tour_track(s)
        assert (fast is None) == (reference is None)
        assert fast is None or np.array_equal(fast, reference)


def test_a_residual_base_is_built_once_per_scenario_base_and_order():
    """``core.residual_base`` keeps what it built: the same object again (its arrays read-only, so no caller can
    change another's base), another for another GD order or scenario, and its build time kept with it."""
    from uav_secure_env import core

    s = Scenario.paper_default().replace(gamma_db=-101.5)  # a scenario no other test builds first
    config = EnvConfig(residual_to="tour-climb")
    first = core.residual_base(s, config)
    assert core.residual_base(s, config) is first
    assert core.residual_base_seconds(s, config) > 0.0
    for a in (first.u, first.j, first.fixed):
        assert not a.flags.writeable
    assert core.residual_base(s, EnvConfig(residual_to="tour-climb", gd_order="x")) is not first
    assert core.residual_base(s.replace(gamma_db=-101.0), config) is not first
    assert core.residual_base(s, EnvConfig()) is None and core.residual_base_seconds(s, EnvConfig()) == 0.0


def test_an_environment_builds_its_base_at_its_first_reset_not_when_made(monkeypatch):
    """Making an environment (for its spaces, as loading an agent does) plans nothing; the episode, and its base, start
    at ``reset()``, and a step before it is refused in one line."""
    from uav_secure_env import core

    built = []
    real = core.residual_base
    monkeypatch.setattr(core, "residual_base", lambda s, c: built.append(s) or real(s, c))
    s = Scenario.paper_default().replace(gamma_db=-102.5)
    env = DualUAVSecureEnv(scenario=s, config=EnvConfig(residual_to="tour-climb"))
    size = max(part.stop for part in observation_layout(4, True).values())
    assert built == [] and env.slot == 0 and env.observation_space.shape == (size,)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    with pytest.raises(RuntimeError, match="episode_plan"):
        env.episode_plan()
    obs, _ = env.reset(seed=0)
    assert built == [s] and env.observation_space.contains(obs)
    env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    assert env.slot == 1
