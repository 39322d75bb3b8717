"""uav_secure_env.benchmark.grade and evaluate.py --policy: any policy graded against BCD in one call."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.ensemble import load_agent
from uav_secure_env import Scenario, score_plan
from uav_secure_env.benchmark import grade, load_policy_reference, torch_policy
from uav_secure_env.suites import load_suite

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def general():
    torch.set_num_threads(1)
    return load_agent(ROOT / "models" / "ppo-general")


def _two_val(n=3):
    suite = load_suite("val")
    return {k: suite.scenarios[k] for k in list(suite.scenarios)[:n]}


def test_a_callable_grades_as_the_agent_and_the_ratio_is_score_plan_over_bcd(general, tmp_path):
    """The ensemble as an object and as a bare function of the observation get the same grade; each ratio is
    score_plan's ASSE of the played plan over BCD's shipped plan re-scored here (both sides in this run)."""
    from solvers import BCDPolicy, SolverSettings, solve

    scenarios = _two_val()
    as_object = grade(general, scenarios, name="general", out=tmp_path / "a")
    as_function = grade(lambda obs: general.predict(obs)[0], scenarios, name="general", config=general.env_config)
    assert as_object.summary == as_function.summary
    assert as_object.feasible == 3 and as_object.mean > 0.85
    for tag, scenario in scenarios.items():
        from agents.evaluation import play

        plan = play(general, scenario).plan
        bcd = play(BCDPolicy(solve(scenario, SolverSettings())), scenario).score  # its plan re-scored here, not
        ratio = score_plan(scenario, plan).asse / bcd.asse  # the ASSE recorded on the machine that shipped it
        assert as_object.metrics[tag]["policies"]["general"]["ratio_to_bcd"] == pytest.approx(ratio, rel=1e-9)
    assert "IQM" in str(as_object) and "feasible 3/3" in str(as_object)
    rows = list(csv.DictReader(open(tmp_path / "a" / "metrics.csv")))
    assert [r["scenario"] for r in rows] == list(scenarios)
    summary = list(csv.DictReader(open(tmp_path / "a" / "summary.csv")))
    assert float(summary[0]["mean_ratio"]) == pytest.approx(as_object.mean, rel=1e-12)
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["general"]["feasible"] == 3


def _untimed(metrics: dict) -> dict:
    """metrics.json without the times, which differ between runs."""
    timed = ("decision_s", "planning_s", "predict_s", "base_plan_s")
    return {tag: {**d, "policies": {n: {k: v for k, v in m.items() if k not in timed} for n, m in d["policies"].items()}}
            for tag, d in metrics.items()}


def test_every_form_of_a_suite(tmp_path):
    """A suite name, a loaded Suite, a folder of scenario JSONs, a Scenario and a dict grade the same plans."""
    suite = load_suite("val")
    policy = lambda obs: np.zeros(13)  # noqa: E731
    by_name, by_object = grade(policy, "val"), grade(policy, suite)
    assert _untimed(by_name.metrics) == _untimed(by_object.metrics) and by_name.suite == by_object.suite == "val"
    Scenario.paper_default().save(tmp_path / "paper.json")
    folder = grade(policy, tmp_path)
    single = grade(policy, Scenario.paper_default())
    assert _untimed(folder.metrics)["paper"] == _untimed(single.metrics)["default"]
    with pytest.raises(ValueError, match="expected a suite name"):
        grade(policy, 3)


def test_infeasible_plans_get_no_grade_and_say_why():
    result = grade(lambda obs: np.zeros(13), Scenario.paper_default(), name="zeros")
    assert result.feasible == 0 and result.mean is None
    assert "no feasible plan" in str(result)
    assert "more" in result.infeasible()["default"]  # the worst violation and how many others


def test_the_forms_of_a_policy(general):
    """f(obs, scenario) gets the scenario; batched=True gets [1, D]; a torch module and a jitted JAX function play."""
    scenario = Scenario.paper_default()
    seen = []

    def with_scenario(obs, sc):
        seen.append(sc)
        return np.zeros(13)

    grade(with_scenario, scenario)
    assert seen and all(s == scenario for s in seen)
    shapes = []

    def batched(obs):
        shapes.append(obs.shape)
        return np.zeros((1, 13))

    grade(batched, scenario, batched=True)
    assert set(shapes) == {(1, 33)}
    module = torch.nn.Linear(33, 13)
    torch.nn.init.zeros_(module.weight), torch.nn.init.zeros_(module.bias)
    assert grade(module, scenario).summary == grade(lambda o: np.zeros(13), scenario).summary
    jax = pytest.importorskip("jax")
    f = jax.jit(lambda o: jax.numpy.zeros(13) * o[0])
    assert grade(f, scenario).feasible == 0
    actor = torch_policy(lambda x: torch.zeros(x.shape[0], 13))
    assert actor(np.zeros(33, np.float32)).shape == (13,)


@pytest.mark.parametrize("action, match", [(np.zeros(12), r"shape \[12\], expected \[13\]"),
                                           (np.full(13, np.nan), "non-finite")])
def test_a_bad_action_is_one_clear_error(action, match):
    with pytest.raises(ValueError, match=match):
        grade(lambda obs: action, Scenario.paper_default(), name="mine")


def test_policy_references(tmp_path):
    (tmp_path / "mine.py").write_text("import numpy as np\n"
                                      "def make_policy():\n    return lambda obs: np.zeros(13)\n"
                                      "class Agent:\n    def predict(self, obs, deterministic=True):\n"
                                      "        return np.zeros(13), None\n")
    made = load_policy_reference(f"{tmp_path / 'mine.py'}:make_policy")
    assert callable(made) and made(np.zeros(33)).shape == (13,)
    assert hasattr(load_policy_reference(f"{tmp_path / 'mine.py'}:Agent"), "predict")
    for bad, match in [("nocolon", "MODULE:NAME"), (f"{tmp_path / 'mine.py'}:nothing", "has no nothing"),
                       ("no_such_module_here:f", "cannot import")]:
        with pytest.raises(ValueError, match=match):
            load_policy_reference(bad)


def test_evaluate_policy_flag(tmp_path):
    """`python evaluate.py --policy FILE.py:NAME --suite DIR`: the grade line, the CSV; a bad reference is one line."""
    (tmp_path / "mine.py").write_text("import numpy as np\ndef make_policy():\n    return lambda obs: np.zeros(13)\n")
    suite = tmp_path / "suite"
    suite.mkdir()
    Scenario.paper_default().save(suite / "paper.json")
    cmd = [sys.executable, "evaluate.py", "--policy", f"{tmp_path / 'mine.py'}:make_policy", "--suite", str(suite),
           "--out", str(tmp_path / "out"), "--figures", "none"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "make_policy: feasible 0/1, no feasible plan" in proc.stdout
    assert (tmp_path / "out" / "summary.csv").is_file()
    proc = subprocess.run(cmd[:3] + ["nowhere.py:f"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and proc.stderr.strip().count("\n") == 0 and "nowhere.py is not a file" in proc.stderr


def test_evaluate_with_no_policy_lists_every_shipped_folder():
    import evaluate

    shipped = [Path(p).name for p in evaluate.shipped_agents()]
    assert {"ppo", "sac", "ppo-general"} <= set(shipped)


def test_grade_where_it_plays_skips_a_suite_of_another_k(small, tmp_path, capsys):
    from uav_secure_env.benchmark import grade_where_it_plays

    folder = tmp_path / "k2"
    folder.mkdir()
    small.save(folder / "small.json")  # K = 2: the K = 4 policy cannot play it
    grades = grade_where_it_plays(lambda obs: np.zeros(13), Scenario.paper_default(), ["scenario", str(folder)],
                                  name="zeros")
    out = capsys.readouterr().out
    assert list(grades) == ["scenario"] and grades["scenario"].feasible == 0
    assert "grade: zeros on the paper's default scenario: feasible 0/1" in out
    assert f"grade on {folder}: skipped (its scenarios have K = [2] GDs, the policy 4)" in out
    assert grade_where_it_plays(lambda obs: np.zeros(13), Scenario.paper_default(), [str(folder)],
                                verbose=False) == {}
    assert capsys.readouterr().out == ""
