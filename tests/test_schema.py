"""The scenario file format can grow (issue #25 item 4): schema_version, defaults for missing keys, the nested rotor,
cache keys that stay the same for old files, and shipped files that fail to load are reported."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solvers.bcd import SolverSettings
from solvers.result import SOLVER_REVISION, cache_key
from solvers.shipped import shipped_index
from uav_secure_env import Scenario, ScenarioError
from uav_secure_env import scenario as scenario_module
from uav_secure_env.scenario import SCHEMA_VERSION, V1_KEYS, Rotor
from uav_secure_env.suites import SUITES_DIR

#: the suites shipped before the schema existed, whose files stay version 1 (the wide suites came later, in version 2)
V1_SUITES = ("paper", "test", "val")
SCENARIO_FILES = sorted(p for s in V1_SUITES for p in (SUITES_DIR / s / "scenarios").glob("*.json"))
RESULT_FILES = sorted(p for s in V1_SUITES for p in (SUITES_DIR / s / "bcd").glob("*.json") if p.name != "index.json")
#: every shipped BCD result (or failure record) of every suite
ALL_RESULT_FILES = sorted(p for p in SUITES_DIR.glob("*/bcd/*.json") if p.name != "index.json")
V1_DEFAULT = json.loads((SUITES_DIR / "paper" / "scenarios" / "default.json").read_text())


@pytest.fixture
def fresh_notes(monkeypatch):
    """Forget which sets of missing keys this process has noted, so a test sees its own note."""
    monkeypatch.setattr(scenario_module, "_NOTED_MISSING", set())


def _settings(data: dict) -> SolverSettings:
    s = data["settings"]
    return SolverSettings(**{**s, "solvers": tuple(s["solvers"]), "starts": tuple(s["starts"])})


def _old_key(v1: dict, settings: SolverSettings) -> str:
    """The cache key as computed before schema_version existed: SHA-256 of the old ``to_dict()`` (every field, flat,
    floats and lists of floats), the settings and the solver revision."""
    old = {k: np.asarray(v, dtype=float).tolist() if isinstance(v, list) else float(v) for k, v in v1.items()}
    payload = json.dumps({"scenario": old, "settings": settings.to_dict(), "revision": SOLVER_REVISION},
                         sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


def test_shipped_files_are_version_1():
    assert len(SCENARIO_FILES) == len(RESULT_FILES) == 85
    for path in SCENARIO_FILES:
        assert set(json.loads(path.read_text())) == V1_KEYS, path
    newer = sorted(p for p in SUITES_DIR.glob("*/scenarios/*.json") if p not in set(SCENARIO_FILES))
    assert len(newer) == 35 + 161  # val-wide and test-wide, written with the schema: version 2
    for path in newer:
        assert json.loads(path.read_text())["schema_version"] == SCHEMA_VERSION == 2, path


def test_keys_of_old_files_are_unchanged():
    """The key of every shipped scenario file is the one the pre-schema formula gives its flat dict, and the key of
    every shipped result is the one recorded in it (a SHA-256 of text, the same on every machine)."""
    settings = SolverSettings()
    for path in SCENARIO_FILES:
        raw = json.loads(path.read_text())
        scenario = Scenario.load(path)
        assert cache_key(scenario, settings) == _old_key(raw, settings), path
        assert scenario.canonical_dict() == {k: np.asarray(v, dtype=float).tolist() for k, v in raw.items()}
    for path in ALL_RESULT_FILES:  # every shipped result (or recorded failure), of either version, has its key
        data = json.loads(path.read_text())
        assert cache_key(Scenario.from_dict(data["scenario"]), _settings(data)) == data["cache_key"], path
    assert len(shipped_index()) == len(ALL_RESULT_FILES) == 85 + 196


def test_a_new_parameter_with_a_default_keeps_every_file_and_key(fresh_notes, caplog):
    """A Scenario with one more field (with a default) still loads every shipped file, gives each the same cache key,
    so finds every shipped result; the missing key is noted once for all of them."""
    windy = dataclasses.make_dataclass(
        "WindyScenario", [("wind_mps", float, dataclasses.field(default=0.0, metadata={
            "unit": "m/s", "doc": "mean wind speed", "source": "a parameter added after version 2"}))],
        bases=(Scenario,), frozen=True)
    index = shipped_index()
    settings = SolverSettings()
    with caplog.at_level(logging.WARNING, logger="uav_secure_env.scenario"):
        for path in SCENARIO_FILES:
            scenario = windy.load(path)
            assert scenario.wind_mps == 0.0
            key = cache_key(scenario, settings)
            assert key == cache_key(Scenario.load(path), settings)
            assert index[key] == path.parent.parent / "bcd" / path.name
        for path in RESULT_FILES:
            data = json.loads(path.read_text())
            assert cache_key(windy.from_dict(data["scenario"]), _settings(data)) == data["cache_key"], path
    notes = [r.getMessage() for r in caplog.records if "wind_mps" in r.getMessage()]
    assert len(notes) == 1 and "default" in notes[0] and str(SCENARIO_FILES[0]) in notes[0]
    # set away from its default, the new parameter is part of the key
    paper = windy.from_dict(V1_DEFAULT)
    assert "wind_mps" not in paper.canonical_dict() and paper.to_dict()["wind_mps"] == 0.0
    windier = paper.replace(wind_mps=3.0)
    assert windier.canonical_dict()["wind_mps"] == 3.0
    assert cache_key(windier, settings) != cache_key(paper, settings)
    assert windy.from_dict(windier.to_dict()) == windier
    assert "wind_mps" in [row["key"] for row in windy.describe()]


def test_missing_key_takes_its_default_and_is_noted_once_on_stderr(tmp_path):
    """Two version-1 files without r_e_m and one without u_weight_n: two lines on stderr, one per set of keys."""
    for name, key in (("a", "r_e_m"), ("b", "r_e_m"), ("c", "u_weight_n")):
        (tmp_path / f"{name}.json").write_text(json.dumps({k: v for k, v in V1_DEFAULT.items() if k != key}))
    code = ("import sys; from uav_secure_env import Scenario\n"
            "for name in 'abc': s = Scenario.load(sys.argv[1] + '/' + name + '.json'); print(s.r_e_m, s.weight('u'))")
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["10.0", "20.0"] * 3
    lines = run.stderr.splitlines()
    assert len(lines) == 2, run.stderr
    assert str(tmp_path / "a.json") in lines[0] and "no r_e_m" in lines[0] and "default" in lines[0]
    assert str(tmp_path / "c.json") in lines[1] and "no u_weight_n" in lines[1]


def test_missing_keys_of_a_version_2_file_name_the_nested_field(fresh_notes, caplog):
    data = Scenario.paper_default().replace(u_hor_budget_w=180.0).to_dict()
    del data["u_rotor"]["weight_n"], data["j_rotor"]
    with caplog.at_level(logging.WARNING, logger="uav_secure_env.scenario"):
        scenario = Scenario.from_dict(data, source="s.json")
        Scenario.from_dict(data, source="t.json")
    assert scenario == Scenario.paper_default().replace(u_hor_budget_w=180.0)
    [note] = [r.getMessage() for r in caplog.records]
    assert "s.json (schema_version 2) has no j_rotor, u_rotor.weight_n: using the defaults" in note


@pytest.mark.parametrize("data, message", [
    ({**V1_DEFAULT, "wind_mps": 1.0}, r"^scenario: unknown keys \['wind_mps'\]"),
    ({**V1_DEFAULT, "u_rotor": {}}, r"^scenario: unknown keys \['u_rotor'\] \(a file without schema_version is "
                                    "version 1"),
    ({"schema_version": 2, "u_tip_speed_mps": 100.0}, r"^scenario: unknown keys \['u_tip_speed_mps'\]"),
    ({"schema_version": 2, "u_rotor": {"tip_speed": 100.0}}, r"^scenario.u_rotor: unknown keys \['tip_speed'\]"),
    ({"schema_version": 2, "u_rotor": 100.0}, r"^scenario.u_rotor: expected an object with keys"),
    ({"schema_version": 2, "u_rotor": {"tip_speed_mps": 0.0}}, r"^scenario.u_rotor.tip_speed_mps: must be > 0"),
    ({**V1_DEFAULT, "u_tip_speed_mps": -1.0}, r"^scenario.u_tip_speed_mps: must be > 0"),
    ({**V1_DEFAULT, "schema_version": 3}, r"^scenario.schema_version: 3 is newer than this code reads \(1 to 2\)"),
    ({**V1_DEFAULT, "schema_version": "2"}, r"^scenario.schema_version: must be an integer in \[1, 2\]; got '2'"),
    ({**V1_DEFAULT, "schema_version": True}, r"^scenario.schema_version: must be an integer in \[1, 2\]"),
    ({**V1_DEFAULT, "schema_version": 0}, r"^scenario.schema_version: must be an integer in \[1, 2\]"),
])
def test_unknown_keys_and_newer_versions_are_one_line_errors(data, message, tmp_path):
    assert SCHEMA_VERSION == 2
    with pytest.raises(ScenarioError, match=message) as info:
        Scenario.from_dict(data)
    assert "\n" not in str(info.value)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match=f"^scenario file {path}: {message[1:]}"):
        Scenario.load(path)


def test_round_trip_of_a_non_default_rotor(tmp_path):
    rotor = Rotor(tip_speed_mps=100.0, disc_area_m2=0.4, weight_n=25.0)
    s = Scenario.paper_default().replace(u_rotor=rotor, j_rotor={"blade_power_w": 70.0})
    assert s.j_rotor == Rotor(blade_power_w=70.0) and hash(s) == hash(s.replace())
    data = s.to_dict()
    assert data["schema_version"] == SCHEMA_VERSION and data["u_rotor"]["tip_speed_mps"] == 100.0
    assert "u_tip_speed_mps" not in data
    assert Scenario.from_dict(json.loads(json.dumps(data))) == s
    s.save(tmp_path / "s.json")
    assert Scenario.load(tmp_path / "s.json") == s
    # the physics sees the record: keyword arguments of propulsion_power_horizontal, the weight of (speedz)
    assert s.rotor("u")["tip_speed"] == 100.0 and s.rotor("u")["air_density"] == s.air_density_kg_m3
    assert s.weight("u") == 25.0 and s.weight("j") == 20.0
    # the same scenario as a version-1 file (flat keys), and through replace's version-1 keys
    flat = {**V1_DEFAULT, "u_tip_speed_mps": 100, "u_disc_area_m2": 0.4, "u_weight_n": 25, "j_blade_power_w": 70}
    assert Scenario.from_dict(flat) == s
    assert Scenario.paper_default().replace(u_tip_speed_mps=100.0, u_disc_area_m2=0.4, u_weight_n=25.0,
                                            j_blade_power_w=70.0) == s
    assert s.canonical_dict() == {k: np.asarray(v, dtype=float).tolist() for k, v in flat.items()}
    assert cache_key(s, SolverSettings()) != cache_key(Scenario.paper_default(), SolverSettings())
    with pytest.raises(ScenarioError, match="give u_rotor or u_tip_speed_mps, not both"):
        s.replace(u_rotor=rotor, u_tip_speed_mps=90.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rotor.tip_speed_mps = 90.0
    with pytest.raises(ScenarioError, match=r"rotor.weight_n: must be > 0; got 0.0"):
        Rotor(weight_n=0.0)
    with pytest.raises(ScenarioError, match=r"rotor: unknown keys \['tip'\]"):
        rotor.replace(tip=1.0)


def test_describe_lists_the_rotor_constants():
    rows = {row["key"]: row for row in Scenario.describe()}
    assert rows["u_rotor.tip_speed_mps"]["default"] == 120.0 and rows["u_rotor.tip_speed_mps"]["unit"] == "m/s"
    assert rows["j_rotor.weight_n"]["doc"].startswith("J's weight W")
    assert "u_rotor" not in rows and "u_tip_speed_mps" not in rows
    assert len(rows) == len(V1_KEYS)


def test_a_shipped_result_that_fails_to_load_is_reported(tmp_path, caplog):
    good = RESULT_FILES[0]
    folder = tmp_path / "suite" / "bcd"
    folder.mkdir(parents=True)
    (folder / "good.json").write_text(good.read_text())
    (folder / "broken.json").write_text("{")
    data = json.loads(good.read_text())
    (folder / "no_scenario.json").write_text(json.dumps({k: v for k, v in data.items() if k != "scenario"}))
    (folder / "stale.json").write_text(json.dumps({**data, "cache_key": "0" * 64}))
    with caplog.at_level(logging.WARNING, logger="solvers.shipped"):
        index = shipped_index(tmp_path)
    assert list(index.values()) == [folder / "good.json"]
    notes = [r.getMessage() for r in caplog.records]
    assert len(notes) == 3 and all("\n" not in n for n in notes)
    assert f"{folder / 'broken.json'}: cannot be read (JSONDecodeError" in notes[0]
    assert f"{folder / 'no_scenario.json'}: cannot be read (no key 'scenario')" in notes[1]
    assert f"1 shipped results (the first: {folder / 'stale.json'}) were recorded under other cache keys" in notes[2]


def test_cli_describe_lists_the_nested_keys():
    table = subprocess.run([sys.executable, "-m", "uav_secure_env", "scenario", "--describe"], capture_output=True,
                           text=True, check=True).stdout
    assert "| `u_rotor.tip_speed_mps` | 120.0 | m/s | U's rotor blade tip speed U_tip |" in table


def test_new_files_are_written_as_the_current_version(tmp_path):
    Scenario.paper_default().save(tmp_path / "s.json")
    data = json.loads(Path(tmp_path / "s.json").read_text())
    assert data["schema_version"] == SCHEMA_VERSION and set(data["u_rotor"]) == {f.name for f in
                                                                                 dataclasses.fields(Rotor)}
