"""The solver under faults (issue 6): an infeasible scenario, budgets at their bare minimum, Clarabel failing.

Whatever happens, ``solve`` returns a feasible plan with the status of every failed solve, or raises
one clear ``SolverError``; it never returns (or writes) a NaN.
"""

import dataclasses
import json
import math
import runpy
import sys
import types

import cvxpy as cp
import numpy as np
import pytest
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL
from cvxpy.reductions.solvers.conic_solvers.scs_conif import SCS

from solvers import SolverError, SolverSettings, solve
from solvers.params import NonFiniteParameterError, ParameterPack
from uav_secure_env import score_plan


def assert_sound(scenario, result):
    """A returned result: finite plan, feasible by score_plan, monotone history from R_min on, strict JSON."""
    plan = result.plan
    for key in ("u", "j", "p_gd", "p_j"):
        assert np.all(np.isfinite(getattr(plan, key))), key
    score = score_plan(scenario, plan)
    assert score.feasible, score.violations
    assert result.feasible and math.isfinite(result.asse) and result.asse == score.asse
    first_feasible = next(i for i, h in enumerate(result.history) if h["feasible"])  # after phase 1, if any
    asse = [h["asse"] for h in result.history[first_feasible:]]
    assert all(b >= a - 1e-12 for a, b in zip(asse, asse[1:])), asse
    json.dumps(result.to_dict(), allow_nan=False)  # no NaN anywhere in the result


def test_tiny_gamma_is_a_clear_infeasibility_report(small, tmp_path, monkeypatch, capsys):
    scenario = small.replace(gamma_db=-140.0)
    report = r"no feasible plan: phase 1 reached a smallest R_min shortfall of [0-9.e-]+ bps/Hz .* r_min \(p01r"
    with pytest.raises(SolverError, match=report) as err:
        solve(scenario, SolverSettings(max_iterations=2), use_cache=False)
    assert isinstance(err.value, ValueError) and "\n" not in str(err.value)
    assert "straight" in err.value.violations and "r_min" in err.value.violations["straight"]
    # python -m solvers solve: one line on stderr, exit code 2, no result file
    path, out = tmp_path / "s.json", tmp_path / "r.json"
    scenario.save(path)
    monkeypatch.setattr(sys, "argv", ["python -m solvers", "solve", "--scenario", str(path), "--out", str(out),
                                      "--no-cache"])
    monkeypatch.delitem(sys.modules, "solvers.__main__", raising=False)  # as a fresh `python -m` would run it
    with pytest.raises(SystemExit) as exit_:
        runpy.run_module("solvers", run_name="__main__", alter_sys=True)
    assert exit_.value.code == 2
    stderr = capsys.readouterr().err
    assert stderr.startswith("error: no feasible plan") and stderr.count("\n") == 1 and "r_min" in stderr
    assert not out.exists()


def test_bare_minimum_budgets_give_a_feasible_plan_or_a_clear_report(small):
    (u_hor, u_ver), (j_hor, j_ver) = small.minimum_budgets("u"), small.minimum_budgets("j")
    scenario = small.replace(u_hor_budget_w=u_hor, u_ver_budget_w=u_ver, j_hor_budget_w=j_hor, j_ver_budget_w=j_ver)
    try:
        result = solve(scenario, SolverSettings(max_iterations=3), use_cache=False)
    except SolverError as exc:  # acceptable, if it names what cannot be met
        assert "no feasible" in str(exc) and exc.violations
        return
    assert_sound(scenario, result)
    for failure in result.failed_solves:  # flying at the bare minimum leaves P2.3b little or no room
        assert failure["attempts"] and not failure["accepted"] or failure["status"].startswith("optimal")


class Faults:
    """Replaces Clarabel's (and optionally SCS's) solve per call: ``plan[i]`` is what the i-th Clarabel call does."""

    def __init__(self, monkeypatch, plan: dict[int, str], scs_fails_after: set[int] = frozenset()):
        self.plan, self.scs_fails_after, self.calls, self.last = plan, scs_fails_after, 0, None
        real_clarabel, real_scs = CLARABEL.solve_via_data, SCS.solve_via_data
        faults = self

        def clarabel(solver, data, warm_start, verbose, solver_opts, solver_cache=None):
            i, faults.last = faults.calls, faults.calls
            faults.calls += 1
            kind = faults.plan.get(i)
            if kind == "error":
                raise cp.error.SolverError("injected Clarabel failure")
            if kind == "infeasible":
                return types.SimpleNamespace(status="PrimalInfeasible", x=None, z=None, s=None, obj_val=math.nan,
                                             solve_time=0.0, iterations=0)
            result = real_clarabel(solver, data, warm_start, verbose, solver_opts, solver_cache)
            if kind == "nan":
                return types.SimpleNamespace(status="AlmostSolved", x=np.full(len(result.x), np.nan), z=None,
                                             s=None, obj_val=math.nan, solve_time=0.0, iterations=1)
            if kind == "junk":  # finite but wrong: a plan far from the solution
                return types.SimpleNamespace(status="AlmostSolved", x=np.asarray(result.x) + 3.0, z=None, s=None,
                                             obj_val=result.obj_val, solve_time=0.0, iterations=1)
            return result

        def scs(solver, data, warm_start, verbose, solver_opts, solver_cache=None):
            if faults.last in faults.scs_fails_after:
                raise cp.error.SolverError("injected SCS failure")
            return real_scs(solver, data, warm_start, verbose, solver_opts, solver_cache)

        monkeypatch.setattr(CLARABEL, "solve_via_data", clarabel)
        monkeypatch.setattr(SCS, "solve_via_data", scs)


def test_clarabel_failures_fall_back_or_keep_the_best_plan(small, monkeypatch, tmp_path):
    # one start: Clarabel call i serves iteration i // 4 + 1, block ("P2.1", "P2.2b", "P2.3b", "P2.4b")[i % 4]
    faults = Faults(monkeypatch, {0: "error", 1: "infeasible", 2: "nan", 3: "junk", 6: "error", 7: "infeasible"},
                    scs_fails_after={2, 6, 7})
    result = solve(small, SolverSettings(max_iterations=3, starts=("straight",)), use_cache=False)
    assert faults.calls >= 8
    assert_sound(small, result)
    failed = {(f["iteration"], f["block"]): f for f in result.failed_solves}
    # P2.1: Clarabel raised, SCS solved the LP
    assert failed[(1, "P2.1")]["attempts"][0] == "CLARABEL:error (SolverError)"
    assert failed[(1, "P2.1")]["attempts"][1].startswith("SCS:")
    # P2.2b: Clarabel said infeasible, SCS was tried next
    assert failed[(1, "P2.2b")]["attempts"][0] == "CLARABEL:infeasible"
    assert failed[(1, "P2.2b")]["attempts"][1].startswith("SCS:")
    # P2.3b: a NaN answer is a failed solve, and with SCS failing too the plan is kept
    assert failed[(1, "P2.3b")]["attempts"] == ["CLARABEL:optimal_inaccurate (non-finite values)",
                                                "SCS:error (SolverError)"]
    assert not failed[(1, "P2.3b")]["accepted"]
    # P2.4b: a finite but wrong answer is re-scored, not trusted
    assert failed[(1, "P2.4b")]["attempts"] == ["CLARABEL:optimal_inaccurate"]
    junk = next(b for b in result.history[1]["blocks"] if b["block"] == "P2.4b")
    assert not junk["accepted"] or junk["feasible"]
    for key in ((2, "P2.3b"), (2, "P2.4b")):  # both solvers failed: reported, block rejected, trust radius halved
        assert failed[key]["attempts"][-1] == "SCS:error (SolverError)" and not failed[key]["accepted"]
    blocks = {b["block"]: b for b in result.history[3]["blocks"]}
    assert blocks["P2.3b"]["trust_m"] < SolverSettings().horizontal_trust_m
    assert result.asse > result.history[0]["asse"]  # the blocks that worked still improved the plan
    path = tmp_path / "r.json"
    result.save(path)
    assert json.loads(path.read_text())["failed_solves"] == json.loads(json.dumps(result.failed_solves))


def test_a_non_finite_sca_point_skips_the_block(small, monkeypatch):
    import solvers.horizontal as horizontal

    real, calls = horizontal.trajectory_point, []

    def poisoned(scenario, plan):
        pt = real(scenario, plan)
        calls.append(1)
        if len(calls) == 1:
            pt = {**pt, "f_c": np.full_like(pt["f_c"], np.nan)}
        return pt

    monkeypatch.setattr(horizontal, "trajectory_point", poisoned)
    result = solve(small, SolverSettings(max_iterations=2, starts=("straight",)), use_cache=False)
    assert_sound(small, result)
    first = next(b for b in result.history[1]["blocks"] if b["block"] == "P2.3b")
    assert first["status"] == "error (non-finite values in the SCA point (f_c))" and not first["accepted"]
    with pytest.raises(NonFiniteParameterError, match="y0"):
        pack = ParameterPack({"y0": 2, "a": (2, 2)}, "test")
        pack["y0"], pack["a"] = [1.0, np.inf], np.eye(2)
        pack.commit()


def test_results_with_nan_are_refused_and_writes_are_atomic(small, monkeypatch, tmp_path):
    result = solve(small, SolverSettings(max_iterations=1), use_cache=False)
    path = tmp_path / "r.json"
    result.save(path)
    before = path.read_text()
    history = [dict(h) for h in result.history]
    history[1] = {**history[1], "asse": math.nan}
    bad = dataclasses.replace(result, history=history)
    with pytest.raises(SolverError, match=r"non-finite value at result\.history\[1\]\.asse"):
        bad.save(path)
    assert path.read_text() == before

    import uav_secure_env.scenario as scenario_module

    def crash(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(scenario_module.os, "replace", crash)
    with pytest.raises(OSError):
        result.save(path)
    assert path.read_text() == before  # the old file is intact and no temporary file is left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
