"""evaluate.py never prints a wrong grade (issue #14): paths stay paths, agents keep their normalisation, outputs
are never overwritten, infeasible plans get no % of BCD, and plans carry their scenario."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents import TrainedAgent, play
from agents.agent import AgentError
from agents.report import (describe_violation, distinct_names, ranked, resolve_policy, violations, write_report,
                           _metrics)
from uav_secure_env import Plan, PlanPolicy, Scenario, score_plan, straight_line_plan
from uav_secure_env.policies import tour_plan

ROOT = Path(__file__).resolve().parents[1]
PPO = ROOT / "models" / "ppo"


@pytest.fixture()
def agent_copy(tmp_path):
    """A copy of the shipped paper-scenario agent at ``tmp_path / name``."""
    def copy(name: str) -> Path:
        dst = tmp_path / name
        shutil.copytree(PPO, dst)
        return dst

    return copy


def test_a_folder_named_like_a_policy_is_an_error_that_says_how_to_write_each(agent_copy, monkeypatch):
    folder = agent_copy("bcd")
    monkeypatch.chdir(folder.parent)
    with pytest.raises(ValueError, match=r"\./bcd for the folder or named:bcd for the policy"):
        resolve_policy("bcd")
    assert resolve_policy("named:bcd").folder is None
    spec = resolve_policy("./bcd")
    assert spec.folder == Path("./bcd") and spec.name != "bcd"  # never the reference's name
    with pytest.raises(ValueError, match="named:nonsense"):
        resolve_policy("named:nonsense")


def test_an_agent_folder_named_bcd_is_graded_against_the_solver(agent_copy, scenario, tmp_path):
    """`cp -r models/ppo bcd; python evaluate.py ./bcd heuristic` once graded everything against the agent."""
    from solvers import solve

    spec = resolve_policy(str(agent_copy("bcd")))
    metrics = write_report(tmp_path / "out", {"paper": scenario}, [spec, resolve_policy("heuristic")],
                           figures=False)["paper"]
    bcd = solve(scenario).asse  # the shipped result's ASSE, recorded on the machine that made the suite
    assert metrics["bcd_asse"] == pytest.approx(bcd, rel=1e-6)  # its replay here: rounding across CPUs only
    agent = metrics["policies"][spec.name]
    assert agent["ratio_to_bcd"] == pytest.approx(agent["asse"] / bcd, rel=1e-6) and agent["ratio_to_bcd"] < 1.0


def test_an_agent_without_its_normalization_file_does_not_load(agent_copy):
    folder = agent_copy("ppo")
    (folder / "normalization.json").unlink()
    with pytest.raises(AgentError, match="normalization.json is missing"):
        TrainedAgent.load(folder)


def test_saved_agents_record_whether_they_are_normalised(agent_copy, tmp_path):
    from agents import save_agent

    agent = TrainedAgent.load(PPO)
    raw = save_agent(tmp_path / "raw", agent.model, None, agent.scenario, agent.settings)
    assert json.loads((raw / "settings.json").read_text())["normalized"] is False
    assert TrainedAgent.load(raw)._norm is None
    shutil.copy(PPO / "normalization.json", raw / "normalization.json")  # contradicts the settings
    with pytest.raises(AgentError, match="remove one of them"):
        TrainedAgent.load(raw)


def test_two_runs_best_folders_are_told_apart_and_one_folder_twice_is_an_error(agent_copy):
    a, b = agent_copy("a/best"), agent_copy("b/best")
    names = [s.name for s in distinct_names([resolve_policy(str(a)), resolve_policy(str(b)), resolve_policy("bcd")])]
    assert names == ["ppo:a/best", "ppo:b/best", "bcd"]
    with pytest.raises(ValueError, match="given twice"):
        distinct_names([resolve_policy(str(a)), resolve_policy(str(a.parent / ".." / "a" / "best"))])
    with pytest.raises(ValueError, match="given twice"):
        distinct_names([resolve_policy("tour"), resolve_policy("tour")])


def test_scenario_files_whose_outputs_would_share_a_name_are_refused(tmp_path):
    import evaluate

    with pytest.raises(ValueError, match="--scenario: .*must differ"):
        evaluate.report_main(["heuristic", "--scenario", str(tmp_path / "a" / "my scen.json"), "--scenario",
                              str(tmp_path / "b" / "my_scen.json"), "--out", str(tmp_path / "out")])


@pytest.fixture(scope="module")
def strict_gamma():
    """The paper's scenario at Gamma = -115 dB (the shipped PPO breaks it; the straight line misses R_min)."""
    return Scenario.paper_default().replace(gamma_db=-115.0)


def test_an_infeasible_plan_gets_no_ratio_and_its_violations_in_units(strict_gamma):
    reference = play(PlanPolicy(strict_gamma, tour_plan(strict_gamma)), strict_gamma)
    assert reference.score.feasible
    agent = play(TrainedAgent.load(PPO), strict_gamma)
    m = _metrics(strict_gamma, agent, 0.0, reference)
    assert not m["feasible"] and m["ratio_to_bcd"] is None and m["ratio_to_bcd_exact"] is None
    worst = m["worst_violation"]
    c = agent.score.constraints["interference"]
    assert worst["constraint"] == "interference" and worst["unit"] == "W"
    assert worst["excess_fraction"] == pytest.approx((c.value - c.limit) / c.limit, rel=1e-12)
    assert "W > 3.162e-12 W" in describe_violation(worst) and "% over" in describe_violation(worst)
    feasible = _metrics(strict_gamma, reference, 0.0, reference)
    assert feasible["ratio_to_bcd"] == 1.0 and feasible["violations"] == [] and feasible["worst_violation"] is None


def test_violations_are_sorted_worst_first_with_short_and_over(strict_gamma):
    score = score_plan(strict_gamma, straight_line_plan(strict_gamma))
    found = violations(score)
    by_excess = sorted(score.violations, key=lambda n: -score.constraints[n].excess_fraction)
    assert [v["constraint"] for v in found] == by_excess
    r_min = next(v for v in found if v["constraint"] == "r_min")
    assert r_min["unit"] == "bps/Hz" and "% short" in describe_violation(r_min)


def test_ranking_puts_every_feasible_plan_above_every_infeasible_one():
    rows = {"a": {"status": "ok", "feasible": False, "asse": 9.0, "worst_violation": {"excess_fraction": 0.5}},
            "b": {"status": "ok", "feasible": True, "asse": 1.0},
            "c": {"status": "failed", "message": "no"},
            "d": {"status": "ok", "feasible": True, "asse": 3.0},
            "e": {"status": "ok", "feasible": False, "asse": 0.1, "worst_violation": {"excess_fraction": 0.01}},
            "f": {"status": "ok", "feasible": False, "asse": 0.1, "worst_violation": {"excess_fraction": None}}}
    assert ranked(rows) == ["d", "b", "e", "a", "f", "c"]


def test_plans_carry_their_scenario_and_score_uses_it(strict_gamma, tmp_path, capsys):
    import evaluate

    plan = play(TrainedAgent.load(PPO), strict_gamma).plan
    path = tmp_path / "plan.json"
    plan.save(path, strict_gamma)
    again, own = Plan.load_with_scenario(path)
    assert again == plan and own == strict_gamma
    assert evaluate.score_main(["--plan", str(path)]) == 0
    scored = json.loads(capsys.readouterr().out)
    assert scored["feasible"] is False and "interference" in scored["violations"]  # on its own scenario
    other = tmp_path / "paper.json"
    Scenario.paper_default().save(other)
    with pytest.raises(ValueError, match="gamma_w"):
        evaluate.score_main(["--plan", str(path), "--scenario", str(other)])
    mine = tmp_path / "same.json"
    strict_gamma.save(mine)
    assert evaluate.score_main(["--plan", str(path), "--scenario", str(mine)]) == 0  # the same scenario: fine


def test_a_plan_saved_with_a_scenario_of_another_size_is_refused(small, scenario, tmp_path):
    plan = straight_line_plan(small)
    with pytest.raises(Exception, match="slots"):
        plan.save(tmp_path / "p.json", scenario)
    path = tmp_path / "q.json"
    data = plan.to_dict()
    data["scenario"] = scenario.to_dict()
    path.write_text(json.dumps(data))
    with pytest.raises(Exception, match=f"plan file {path}: plan: has 16 slots"):
        Plan.load_with_scenario(path)


def test_play_warms_a_policy_up_outside_the_timed_decisions(small):
    """SAC's (or any agent's) one-off set-up on its first call is not counted as decision time."""
    class Slow:
        def __init__(self):
            self.inner, self.warmed = PlanPolicy(small, straight_line_plan(small)), []

        def warm_up(self, obs):
            self.warmed.append(obs.copy())
            import time
            time.sleep(0.3)  # what a first call may cost

        def predict(self, obs, deterministic=True):
            return self.inner.predict(obs, deterministic=deterministic)

    policy = Slow()
    episode = play(policy, small)
    assert len(policy.warmed) == 1 and episode.decision_s < 0.3
    assert episode.plan == play(PlanPolicy(small, straight_line_plan(small)), small).plan



def test_a_report_over_scenarios_of_several_k_is_broken_down_by_k_and_gamma(tmp_path):
    """Four wide scenarios (K = 2, 3, 4, 5; their BCD results are shipped): the report has a table by K and one by
    Gamma bin, and slices.json holds each slice's row, the summary's row of that slice's scenarios alone."""
    from agents.grade_table import gamma_bin, grade_row
    from uav_secure_env.suites import load_suite

    suite = load_suite("val-wide")
    scenarios = {e.id: e.scenario for e in suite.entries[:4]}
    metrics = write_report(tmp_path / "r", scenarios, [resolve_policy("tour")], figures=False)
    text = (tmp_path / "r" / "report.md").read_text()
    assert "## By K" in text and "## By Gamma" in text and "| 3 · tour |" in text
    slices = json.loads((tmp_path / "r" / "slices.json").read_text())
    assert list(slices["k"]) == ["2", "3", "4", "5"]
    for tag, s in scenarios.items():
        row = metrics[tag]["policies"]["tour"]
        want = grade_row({tag: row["ratio_to_bcd"]}, {tag: row["feasible"]})
        assert slices["k"][str(s.n_gds)]["tour"] == json.loads(json.dumps(want))
    bins = {gamma_bin(10 * np.log10(s.gamma_w)) for s in scenarios.values()}
    if len(bins) > 1:  # a slicing is written only where the scenarios differ in it
        assert set(slices["gamma"]) == bins
    else:
        assert "gamma" not in slices
