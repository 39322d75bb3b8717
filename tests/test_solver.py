"""The BCD/SCA solver on a reduced scenario (small N): monotone, feasible, bounds tight, policy exact."""

import json
import subprocess
import sys

import cvxpy as cp
import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401
from solvers import SCHEMES, BCDPolicy, SolverSettings, initial_plan, solve
from solvers.convex import solve_problem
from solvers.power import power_surrogate
from uav_secure_env import physics, score_plan


@pytest.fixture(scope="module")
def results(small, tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    return {scheme: solve(small, SolverSettings(scheme=scheme, max_iterations=8), cache_dir=cache)
            for scheme in SCHEMES}, cache


def test_initial_plans_are_feasible(small, scenario):
    for s in (small, scenario):
        for scheme in SCHEMES:
            score = score_plan(s, initial_plan(s, scheme))
            assert score.feasible, (scheme, score.violations)


def test_true_asse_never_decreases_and_plan_is_feasible(small, results):
    for scheme, result in results[0].items():
        first_feasible = next(i for i, h in enumerate(result.history) if h["feasible"])  # after phase 1, if any
        asse = [h["asse"] for h in result.history[first_feasible:]]
        assert all(b >= a - 1e-12 for a, b in zip(asse, asse[1:])), (scheme, asse)
        assert result.feasible and score_plan(small, result.plan).feasible
        assert result.asse == pytest.approx(score_plan(small, result.plan).asse, rel=1e-15)
        assert result.asse > asse[0] + 0.05, (scheme, asse)  # the blocks do optimise
        accepted = [b for h in result.history[1:] for b in h["blocks"] if b["accepted"]]
        assert accepted, scheme
        for b in (b for h in result.history[1:] for b in h["blocks"]):
            assert b["status"] in ("optimal", "optimal_inaccurate") or not b["accepted"]
            assert np.isfinite(b["asse"]) if "asse" in b else True


def test_surrogates_are_tight_lower_bounds(results):
    """Each block's surrogate optimum is at least the ASSE of its expansion point (tight there: that
    point is feasible and scores its true value) and at most the true ASSE of its solution."""
    for scheme, result in results[0].items():
        for prev, h in zip(result.history, result.history[1:]):
            current = prev["asse"]
            for b in h["blocks"]:
                if b["status"] != "optimal" or "asse" not in b or b["phase"] == 1:
                    continue  # phase 1's objective weighs the GDs short of R_min more (solvers.phase1)
                if b["block"] != "P2.1":  # P2.1 is the relaxed LP: an upper bound of the rounded schedule
                    assert b["surrogate"] <= b["asse"] + 1e-5, (scheme, b)
                assert b["surrogate"] >= current - 1e-5, (scheme, b, current)
                if b["accepted"]:
                    current = b["asse"]


def test_schemes_hold_their_fixed_blocks(small, results):
    res = results[0]
    start = {scheme: initial_plan(small, scheme) for scheme in SCHEMES}
    assert np.allclose(res["fuoj"].plan.u, start["fuoj"].u, atol=1e-6)
    assert np.allclose(res["uj2d"].plan.u[:, 2], start["uj2d"].u[:, 2]) and np.allclose(
        res["uj2d"].plan.j[:, 2], start["uj2d"].j[:, 2])
    assert np.array_equal(res["ujnp"].plan.p_j, start["ujnp"].p_j)
    assert res["proposed"].asse >= max(res[s].asse for s in ("fuoj", "ujnp", "uj2d")) - 1e-9


def test_bcd_policy_return_equals_asse(small, results):
    result = results[0]["proposed"]
    env = gym.make("DualUAVSecure-v0", scenario=small)
    policy = BCDPolicy(result)
    obs, _ = env.reset(seed=0)
    ret, done = 0.0, False
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        done = terminated or truncated
    assert ret == pytest.approx(result.asse, rel=1e-9)


def test_result_json_and_cache(small, results, tmp_path):
    res, cache = results
    result = res["proposed"]
    path = tmp_path / "r.json"
    result.save(path)
    data = json.loads(path.read_text())
    assert set(data["plan"]) == {"u", "j", "p_gd", "p_j", "schedule"} and data["asse"] == result.asse
    assert data["history"][0]["iteration"] == 0 and "P2.3b" in data["timings"]["blocks"]
    assert data["timings"]["blocks"]["P2.3b"]["solver_iterations"] > 0
    assert data["failed_solves"] == json.loads(json.dumps(result.failed_solves))  # every non-optimal solve, listed
    again = solve(small, SolverSettings(scheme="proposed", max_iterations=8), cache_dir=cache)
    assert again.asse == result.asse and again.cache_key == result.cache_key
    assert again.timings == result.timings  # served from the cache, not re-solved
    assert (result.source, again.source) == ("solved", "cache")  # and it says so


def test_cli_solve(small, tmp_path):
    scen, out = tmp_path / "s.json", tmp_path / "r.json"
    small.save(scen)
    res = subprocess.run([sys.executable, "-m", "solvers", "solve", "--scenario", str(scen), "--scheme", "uj2d",
                          "--out", str(out), "--max-iterations", "2", "--no-cache"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "result of a" not in res.stdout  # solved now, not a reused result
    data = json.loads(out.read_text())
    assert data["asse"] == pytest.approx(score_plan(small, uav_secure_env.Plan.from_dict(data["plan"])).asse)
    scored = subprocess.run([sys.executable, "evaluate.py", "score", "--plan", str(tmp_path / "p.json"),
                             "--scenario", str(scen)], capture_output=True, text=True)
    assert scored.returncode == 2  # the plan file does not exist: one-line error
    uav_secure_env.Plan.from_dict(data["plan"]).save(tmp_path / "p.json")
    scored = subprocess.run([sys.executable, "evaluate.py", "score", "--plan", str(tmp_path / "p.json"),
                             "--scenario", str(scen)], capture_output=True, text=True, check=True)
    assert json.loads(scored.stdout)["asse"] == pytest.approx(data["asse"], rel=1e-12)


def test_power_surrogate_is_tight_global_lower_bound(scenario):
    rng = np.random.default_rng(3)
    s = scenario
    for _ in range(300):
        c_u, c_j, c_l, c_n = rng.uniform(0.1, 300), rng.uniform(0, 1e3), rng.uniform(0, 50), rng.uniform(0, 1)
        w_u, w_l = rng.uniform(0.1, 1), rng.uniform(0, 1)
        p0, pj0, p, pj = rng.uniform(0, 1, 4)
        true = (w_u * np.log1p(c_u * p) - w_l * np.log1p(c_l * p / (1 + c_j * pj))
                - (1 - w_l) * np.log1p(c_n * p / (1 + c_j * pj))) / np.log(2)
        at0 = (w_u * np.log1p(c_u * p0) - w_l * np.log1p(c_l * p0 / (1 + c_j * pj0))
               - (1 - w_l) * np.log1p(c_n * p0 / (1 + c_j * pj0))) / np.log(2)
        args = (c_u, w_u, c_j, c_l, c_n, w_l, 1 - w_l)
        assert power_surrogate(*args, p, pj, p0, pj0) <= true + 1e-12
        assert power_surrogate(*args, p0, pj0, p0, pj0) == pytest.approx(at0, abs=1e-12)
    # the surrogate's pieces are the physics module's rates: with SNRs from the scenario they agree
    p_w, pj_w = 0.05, 0.02
    h_u, _ = physics.ground_to_air_gains(40.0, rho0=s.rho0, mu=s.mu, alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos)
    rate_u = physics.rate_gd_to_u_lower_bound(p_w, 0.0, 40.0, rho0=s.rho0, alpha_los=s.alpha_los, plos_a=s.plos_a,
                                              plos_b=s.plos_b, noise_power=s.noise_power_w)
    w_u = physics.los_probability(90.0, a=s.plos_a, b=s.plos_b)
    got = power_surrogate(s.p_gd_max_w * h_u / s.noise_power_w, w_u, 0.0, 0.0, 0.0, 0.0, 0.0, p_w / s.p_gd_max_w,
                          pj_w / s.p_j_max_w, p_w / s.p_gd_max_w, pj_w / s.p_j_max_w)
    assert got == pytest.approx(float(rate_u), rel=1e-12)


def test_failed_solves_are_reported_not_hidden():
    x = cp.Variable()
    infeasible = cp.Problem(cp.Maximize(x), [x >= 1, x <= 0])
    report = solve_problem("broken", infeasible)
    assert not report.usable
    assert [a.split(":")[0] for a in report.attempts] == ["CLARABEL", "SCS"]
    assert report.objective is None


@pytest.mark.parametrize("which", ["small", "default"])
def test_trajectory_bounds_are_tight_at_the_expansion_point(small, scenario, which):
    """With a zero trust radius the subproblem can only keep the current trajectory: it must be
    feasible there and its surrogate must equal the plan's true ASSE (every bound tight)."""
    from solvers.horizontal import HorizontalSubproblem
    from solvers.vertical import VerticalSubproblem

    s = small if which == "small" else scenario
    plan = initial_plan(s, "proposed")
    true = score_plan(s, plan).asse
    for sub in (HorizontalSubproblem(s), VerticalSubproblem(s)):
        sub.set_point(plan, 0.0)
        report = solve_problem("tight", sub.problem)
        assert report.usable, report
        assert report.objective == pytest.approx(true, rel=1e-5)


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match="settings.scheme"):
        SolverSettings(scheme="best")
    with pytest.raises(ValueError, match="settings.starts"):
        SolverSettings(starts=("spiral",))
    with pytest.raises(ValueError, match="settings.max_iterations"):
        SolverSettings(max_iterations=0)


def test_long_missions_have_a_feasible_start(scenario):
    """At T = 60 s J's constant speed (6.8 m/s) would cost more than its 130 W: it shuttles at v* instead."""
    from solvers.initial import cruise_track
    from uav_secure_env.plan import propulsion_profile

    s = scenario.replace(duration_s=60.0)
    j = cruise_track(s, "j")
    hor, _ = propulsion_profile(s, j, "j")
    assert hor.mean() <= s.j_hor_budget_w
    assert np.array_equal(j[0], s.endpoints("j")[0]) and np.array_equal(j[-1], s.endpoints("j")[1])
    assert score_plan(s, initial_plan(s, "proposed", "tour")).feasible
