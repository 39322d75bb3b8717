"""The single environment's float fast path (uav_secure_env.float_step) against the array path it stands in for.

Each float form of a formula is checked against that formula on arrays (bit for bit: the same operations in the same
order), and the whole float step against the transition on one-row arrays over random episodes (to 1e-12: Python's
math and numpy's vectorised exp and log1p may differ in the last bit).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_secure_env import budgets, core, float_step, physics
from uav_secure_env.config import EnvConfig
from uav_secure_env.env import DualUAVSecureEnv
from uav_secure_env.randomizer import ScenarioRandomizer
from uav_secure_env.scenario import Scenario
from uav_secure_env.vector_env import DualUAVSecureVectorEnv

PAPER = Scenario.paper_default()
C = core.StepConstants.of(PAPER)
DT = C.slot_s


@settings(max_examples=300, deadline=None)
@given(st.floats(-250, 250), st.floats(-150, 150), st.floats(0, 2 * math.pi), st.floats(0.0, 1.0),
       st.integers(0, 39), st.floats(0.0, 1.2), st.floats(-1e-9, 1e-9), st.sampled_from(["u", "j"]))
def test_the_float_budget_projection_is_the_array_path_bit_for_bit(cx, cy, heading, speed, left, share, jitter, uav):
    """float_step.project_horizontal_energy (one float per coordinate, each ``where`` taking one branch) returns
    exactly the floats of budgets.project_horizontal_energy on arrays, on every branch: fits, the line search, the
    safe point itself, the last intervals (0, 1) and a UAV at its endpoint (``jitter``); and horizontal_power those
    of the physics' formula."""
    rotor, v_star = (C.rotor_u, C.v_star_u) if uav == "u" else (C.rotor_j, C.v_star_j)
    tx, ty = (200.0, 0.0) if abs(jitter) > 5e-10 else (cx + jitter, cy)
    px, py = cx + 25.0 * speed * math.cos(heading), cy + 25.0 * speed * math.sin(heading)
    sx, sy = budgets.safe_horizontal_step(cx, cy, tx, ty, px, py, left, DT, v_star)

    def cost(x, y):
        return (physics._propulsion_horizontal(math, math.hypot(x - cx, y - cy) / DT, *rotor)
                + budgets.energy_to_go(math.hypot(tx - x, ty - y), left, DT, rotor, v_star))

    # below the safe point's cost (it is taken), between it and the proposal's (the line search), above (it fits)
    energy = cost(sx, sy) + (share - 0.1) * (cost(px, py) - cost(sx, sy))
    arrays = [np.array([v]) for v in (cx, cy, px, py, tx, ty, energy)]
    x, y = float_step.project_horizontal_energy(cx, cy, px, py, tx, ty, energy, left, DT, rotor, v_star)
    xa, ya = budgets.project_horizontal_energy(*arrays[:6], arrays[6], np.array([left]), DT, rotor, v_star)
    assert type(x) is float and (x, y) == (xa[0], ya[0])
    sa = budgets.safe_horizontal_step(*(arrays[i] for i in (0, 1, 4, 5, 2, 3)), np.array([left]), DT, v_star)
    assert (sx, sy) == (sa[0][0], sa[1][0])
    speeds = np.array([0.0, speed * 25.0, v_star, 25.0])
    fast = float_step.horizontal_power(rotor)
    assert [fast(float(v)) for v in speeds] == physics._propulsion_horizontal(np, speeds, *rotor).tolist()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_float_residual_action_is_the_array_path_bit_for_bit(seed):
    """float_step.residual_action computes core.residual_action's floats exactly, clipping included, on random
    corrections, heuristic rows and positions."""
    rng = np.random.default_rng(seed)
    action = np.clip(rng.normal(0.0, 0.8, 9 + PAPER.n_gds), -1.0, 1.0)
    fixed = rng.uniform(-1.0, 1.0, 9 + PAPER.n_gds)
    u, j, ut, jt = (tuple(rng.uniform(-200.0, 200.0, 3)) for _ in range(4))
    out = float_step.residual_action(C, action.tolist(), fixed.tolist(), u, j, ut, jt)
    assert out == core.residual_action(C, action, fixed, u, j, ut, jt).tolist()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-300.0, 300.0), min_size=3, max_size=3), st.lists(st.floats(-1.0, 1.0), min_size=3,
       max_size=3), st.integers(0, 39), st.floats(-50.0, 5000.0), st.floats(-50.0, 5000.0), st.sampled_from("uj"),
       st.booleans())
def test_the_float_move_is_the_array_move_bit_for_bit(pos, velocity, left, hor_left, ver_left, uav, budgeted):
    """float_step.move gives core.move_towards's floats on one-row arrays: the endpoint, band and budget projections
    (each branch: inside or outside the reachable disc and band, the last move) and both propulsion powers."""
    pos = [pos[0], pos[1], 30.0 + abs(pos[2]) / 3.0]
    v = [velocity[0] * C.v_xy_max, velocity[1] * C.v_xy_max, velocity[2] * C.v_z_max]
    target, rotor, weight, v_star = ((C.u_end, C.rotor_u, C.weight_u, C.v_star_u) if uav == "u"
                                     else (C.j_end, C.rotor_j, C.weight_j, C.v_star_j))
    energy = (hor_left, ver_left) if budgeted else None
    fast = float_step.move(C, target, rotor, weight, v_star, pos, *v, left, energy)
    row = lambda x: np.array([x])  # noqa: E731
    slow = core.move_towards(C, target, rotor, weight, *map(row, pos), *map(row, v), row(left),
                             None if energy is None else tuple(map(row, energy)), v_star)
    assert fast == [float(x[0]) for x in slow]


CONFIGS = [EnvConfig(), EnvConfig(enforce_budgets=True), EnvConfig(gd_order="x", residual_to="tour"),
           EnvConfig(residual_to="tour-climb", gd_order="x", enforce_budgets=True)]


@settings(max_examples=24, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(range(len(CONFIGS))), st.floats(0.2, 1.0))
def test_the_float_step_is_the_transition(seed, which, spread):
    """A whole episode of the single environment (float_step) and of the transition on one-row numpy arrays (the
    vector environment of one), with the same scenario draw and random actions: the same observations, rewards,
    flags and info values."""
    config = CONFIGS[which]
    single = DualUAVSecureEnv(config=config, randomizer=ScenarioRandomizer())
    vector = DualUAVSecureVectorEnv(1, config=config, randomizer=ScenarioRandomizer())
    obs_s, _ = single.reset(seed=seed)
    obs_v, _ = vector.reset(seed=seed)
    np.testing.assert_array_equal(obs_s, obs_v[0])
    rng = np.random.default_rng(seed)
    for n in range(PAPER.n_slots):
        a = rng.uniform(-spread, spread, 9 + PAPER.n_gds)
        obs_s, r_s, term_s, _, info_s = single.step(a)
        obs_v, r_v, term_v, _, info_v = vector.step(a[None])
        np.testing.assert_allclose(obs_s, obs_v[0], rtol=1e-6, atol=1e-6)  # float32 entries of ~1e-12 close floats
        np.testing.assert_allclose(r_s, r_v[0], rtol=1e-12, atol=1e-13)
        assert term_s == bool(term_v[0]) and term_s == (n == PAPER.n_slots - 1)
        for key, value in info_s.items():
            np.testing.assert_allclose(value, info_v[key][0], rtol=1e-12, atol=1e-13, err_msg=key)
