import json
import math
import subprocess
import sys

import numpy as np
import pytest

from uav_secure_env import Plan, PlanError, score_plan, straight_line_plan
from uav_secure_env import physics


@pytest.fixture
def plan(scenario):
    return straight_line_plan(scenario)


def test_json_has_exactly_the_schema_keys(plan, tmp_path):
    path = tmp_path / "p.json"
    plan.save(path)
    data = json.loads(path.read_text())
    assert set(data) == {"u", "j", "p_gd", "p_j", "schedule"}
    assert np.shape(data["u"]) == (40, 3) and np.shape(data["schedule"]) == (40,)
    assert all(isinstance(k, int) for k in data["schedule"])
    assert Plan.load(path) == plan


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("p_j"), "missing \\['p_j'\\]"),
    (lambda d: d.update(extra=1), "unknown \\['extra'\\]"),
    (lambda d: d.update(u=d["u"][:-1]), "plan.j: expected shape \\[39, 3\\]"),
    (lambda d: d.update(p_gd=[float("nan")] * 40), "plan.p_gd: values must be finite"),
    (lambda d: d.update(schedule=[0.5] * 40), "plan.schedule: expected integers"),
    (lambda d: d.update(schedule=[-2] * 40), "plan.schedule: values must be >= -1"),
])
def test_malformed_plans_name_the_field(plan, mutate, field):
    data = plan.to_dict()
    mutate(data)
    with pytest.raises(PlanError, match=field):
        Plan.from_dict(data)


def test_plan_must_fit_scenario(scenario, plan):
    with pytest.raises(PlanError, match="N = 20"):
        score_plan(scenario.replace(duration_s=20.0, u_end_m=(0, 0, 30), j_end_m=(0, 0, 50)), plan)
    bad = Plan(u=plan.u, j=plan.j, p_gd=plan.p_gd, p_j=plan.p_j, schedule=np.full(40, 4))
    with pytest.raises(PlanError, match="\\[-1, 3\\]"):
        score_plan(scenario, bad)


def test_score_by_hand(scenario, plan):
    score = score_plan(scenario, plan)
    sse = []
    for n in range(40):
        k = plan.schedule[n]
        out = physics.slot_outcome(scenario, plan.u[n], plan.j[n], scenario.e_track[n], plan.p_gd[n], plan.p_j[n], k)
        sse.append(float(out.sse))
    assert score.asse == pytest.approx(sum(sse) / 40, rel=1e-12)
    assert score.gd_sse.sum() == pytest.approx(score.asse, rel=1e-12)
    assert score.asse_exact >= score.asse  # the LoS-only rate is a lower bound
    assert score.feasible, score.violations
    c = score.constraints
    assert c["propulsion_hor_u"].value == pytest.approx(float(physics.propulsion_power_horizontal(
        400 / 39, **scenario.rotor("u"))), rel=1e-9)
    assert c["speed_xy_j"].value == pytest.approx(400 / 39, rel=1e-12)
    assert c["distance_u_j"].value == pytest.approx(20.0, rel=1e-12)  # U at 30 m right below J at 50 m
    assert c["gd_power_avg"].value <= scenario.p_gd_avg_w
    expected = {"speed_xy_u", "speed_z_u", "altitude_min_u", "altitude_max_u", "start_u", "end_u", "propulsion_hor_u",
                "propulsion_ver_u", "distance_u_j", "distance_u_e", "distance_j_e", "gd_power_avg", "gd_power_max",
                "gd_power_min", "jam_power_avg", "jam_power_max", "jam_power_min", "interference", "r_min"}
    assert expected | {n.replace("_u", "_j") for n in expected if n.endswith("_u")} <= set(c)


def test_violations_are_reported_with_slack(scenario, plan):
    u = plan.u.copy()
    u[20, 0] += 60.0  # a 60 m jump: over V_xy = 25 m/s
    u[5, 2] = 10.0  # below H_min
    broken = Plan(u=u, j=plan.j, p_gd=np.full(40, 0.1), p_j=plan.p_j, schedule=plan.schedule)
    score = score_plan(scenario, broken)
    assert not score.feasible
    v = score.violations
    assert {"speed_xy_u", "altitude_min_u", "gd_power_avg", "interference"} <= set(v)
    assert v["altitude_min_u"] == pytest.approx(20.0)
    assert v["gd_power_avg"] == pytest.approx(0.05)
    assert score.constraints["altitude_min_u"].slack == pytest.approx(-20.0)
    assert math.isfinite(score.asse)


def test_idle_slots_carry_no_power(scenario, plan):
    sched = plan.schedule.copy()
    sched[:10] = -1
    p = Plan(u=plan.u, j=plan.j, p_gd=np.full(40, 0.2), p_j=plan.p_j, schedule=sched)
    score = score_plan(scenario, p)
    assert score.constraints["gd_power_avg"].value == pytest.approx(0.2 * 30 / 40)
    assert np.all(score.slots["sse"][:10] == 0)


def test_evaluate_score_cli(scenario, plan, tmp_path):
    path = tmp_path / "p.json"
    plan.save(path)
    res = subprocess.run([sys.executable, "evaluate.py", "score", "--plan", str(path)], capture_output=True, text=True,
                         check=True)
    data = json.loads(res.stdout)
    assert data["asse"] == pytest.approx(score_plan(scenario, plan).asse, rel=1e-15)
    assert data["constraints"]["interference"]["sense"] == "<="
    path.write_text('{"u": []}')
    res = subprocess.run([sys.executable, "evaluate.py", "score", "--plan", str(path)], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.startswith("error: plan") and "Traceback" not in res.stderr
