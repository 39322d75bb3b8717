import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from uav_secure_env import Scenario, ScenarioError, ScenarioRandomizer
from uav_secure_env import units


def test_table_iii_in_si(scenario):
    s = scenario
    assert s.n_slots == 40 and s.n_gds == 4
    assert s.noise_power_w == pytest.approx(1e-13, rel=1e-12)  # -100 dBm
    assert s.rho0 == pytest.approx(1e-6, rel=1e-12)  # -60 dB
    assert s.mu == pytest.approx(1e-2, rel=1e-12)  # -20 dB
    assert s.gamma_w == pytest.approx(3.1622776601683794e-11, rel=1e-12)  # -105 dBW
    assert s.gd_xy.tolist() == [[-150, 50], [-90, -60], [60, 60], [160, -50]]
    assert s.pu_xy.tolist() == [-150, 60]
    assert s.gd_pu_mean_gain[0] == pytest.approx(1e-6 / 10**3, rel=1e-12)
    assert s.e_track[0].tolist() == [-250, 150, 85] and s.e_track[-1].tolist() == [250, -150, 85]
    assert np.allclose(np.diff(s.e_track, axis=0), np.diff(s.e_track, axis=0)[0])  # constant speed
    assert s.rotor("u") == s.rotor("j")


def test_unit_conversions():
    assert units.dbm_to_watt(30) == pytest.approx(1.0)
    assert units.watt_to_dbm(1e-13) == pytest.approx(-100.0)
    assert units.db_to_linear(-20) == pytest.approx(0.01)
    assert units.watt_to_dbw(units.dbw_to_watt(-115)) == pytest.approx(-115)
    with pytest.raises(ValueError, match="ratio"):
        units.linear_to_db(0.0)


def test_budgets_are_feasible_and_binding(scenario):
    hor_u, ver_u = scenario.minimum_budgets("u")
    hor_j, _ = scenario.minimum_budgets("j")
    assert ver_u == 0.0
    # J must cover 400 m in 39 s: about 126 W against a 130 W budget (the 4 W margin)
    assert 125.9 < hor_j < 126.1 and scenario.j_hor_budget_w - hor_j == pytest.approx(4.0, abs=0.1)
    assert hor_u == hor_j


def test_immutable_and_replace(scenario):
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.h_min_m = 10.0
    s2 = scenario.replace(gamma_db=-115, u_ver_budget_w=25.0)
    assert s2.gamma_w == pytest.approx(10**-11.5) and s2.u_ver_budget_w == 25.0
    assert scenario.gamma_w == pytest.approx(10**-10.5)
    assert scenario.replace(noise_power_dbm=-90).noise_power_w == pytest.approx(1e-12)
    with pytest.raises(ScenarioError, match="unknown keys"):
        scenario.replace(gama_w=1.0)
    with pytest.raises(ScenarioError, match="not both"):
        scenario.replace(gamma_db=-100, gamma_w=1e-10)


def test_json_round_trip(scenario, tmp_path):
    path = tmp_path / "s.json"
    s2 = scenario.replace(gd_xy_m=((0, -80), (100, 50)), pu_xy_m=(0, -60))
    s2.save(path)
    assert Scenario.load(path) == s2
    data = json.loads(path.read_text())
    assert data["gd_xy_m"] == [[0.0, -80.0], [100.0, 50.0]]
    del data["h_min_m"]
    assert Scenario.from_dict(data) == s2  # a missing key takes its default (tests/test_schema.py)
    with pytest.raises(ScenarioError, match="not valid JSON"):
        (tmp_path / "bad.json").write_text("{")
        Scenario.load(tmp_path / "bad.json")


@pytest.mark.parametrize("changes, field, allowed", [
    ({"h_min_m": 150.0}, "h_min_m", "< h_max_m"),
    ({"p_gd_avg_w": -0.1}, "p_gd_avg_w", ">= 0"),
    ({"p_gd_avg_w": 0.0}, "p_gd_avg_w", "> 0 while r_min_bps_hz > 0"),
    ({"p_j_max_w": -1.0}, "p_j_max_w", "> 0"),
    ({"duration_s": 10.0}, "u_end_m", "within 225 m horizontally"),
    ({"u_end_m": (200.0, 0.0, 150.0), "duration_s": 10.0}, "u_end_m", "horizontally"),
    ({"j_end_m": (-190.0, 0.0, 150.0), "v_z_max_mps": 1.0}, "j_end_m", "vertically"),
    ({"j_hor_budget_w": 125.0}, "j_hor_budget_w", ">= 126.0"),
    ({"u_ver_budget_w": 1.0, "u_end_m": (200.0, 0.0, 150.0)}, "u_ver_budget_w", ">= 61.53"),
    ({"r_e_m": 40.0}, "r_e_m", "closest approach"),
    ({"duration_s": 40.5}, "duration_s", "integer multiple"),
    ({"u_start_m": (0.0, 0.0, 10.0)}, "u_start_m", "altitude in"),
    ({"gd_xy_m": ((-150.0, 60.0),)}, "pu_xy_m", "apart from every GD"),
    ({"gd_xy_m": ((1.0, 2.0, 3.0),)}, "gd_xy_m", "shape"),
    ({"h_max_m": float("nan")}, "h_max_m", "finite"),
    ({"mu": 2.0}, "mu", "in \\(0, 1\\]"),
    ({"alpha_nlos": 2.0}, "alpha_nlos", ">= alpha_los"),
    ({"u_weight_n": 0.0}, "u_weight_n", "> 0"),
    ({"h_min_m": "30"}, "h_min_m", "expected a number"),
])
def test_validation_names_field_and_range(scenario, changes, field, allowed):
    with pytest.raises(ScenarioError, match=f"scenario.{field}: .*{allowed}"):
        scenario.replace(**changes)


def test_randomizer_is_seeded_and_valid(scenario):
    r = ScenarioRandomizer()
    a = [r.sample(scenario, np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    draws = [r.sample(scenario, np.random.default_rng(seed)) for seed in range(20)]
    assert len({d.gd_xy_m for d in draws}) == 20
    for d in draws:
        assert d.n_gds == scenario.n_gds
        assert np.all(np.abs(d.gd_xy) <= (r.gd_x_half_m, r.gd_y_half_m))
        assert np.abs(np.hypot(*(d.pu_xy - d.gd_xy).T)).min() <= r.pu_max_offset_m
        assert np.abs(d.gd_xy).max() <= r.max_abs_coordinate_m(scenario)


def test_cli_prints_default_scenario_json(scenario):
    out = subprocess.run([sys.executable, "-m", "uav_secure_env", "scenario"], capture_output=True, text=True,
                         check=True).stdout
    assert Scenario.from_dict(json.loads(out)) == scenario
    table = subprocess.run([sys.executable, "-m", "uav_secure_env", "scenario", "--describe"], capture_output=True,
                           text=True, check=True).stdout
    assert table.count("\n") >= len(dataclasses.fields(Scenario)) + 1 and "`pu_xy_m`" in table


def test_cli_bad_scenario_is_one_line_error(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({**Scenario.paper_default().to_dict(), "h_min_m": 500.0}))
    res = subprocess.run([sys.executable, "-m", "uav_secure_env", "scenario", "--scenario", str(path)],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "scenario.h_min_m" in res.stderr


def test_slot_averaged_budgets(scenario):
    lit = scenario.with_slot_averaged_budgets()
    assert lit.u_hor_budget_w == pytest.approx(175.0 * 40 / 39)
    assert lit.j_ver_budget_w == pytest.approx(30.0 * 40 / 39)
    assert lit.gamma_w == scenario.gamma_w and lit.n_slots == scenario.n_slots
