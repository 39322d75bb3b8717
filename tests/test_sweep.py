"""``solvers.sweep`` and ``python -m solvers suite``: every backend gives the same results, a failure is a row."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from solvers import SolveResult, SolverSettings
from solvers.__main__ import main
from solvers.sweep import solve_many
from uav_secure_env import Scenario
from uav_secure_env.cli import run_cli

REPO = Path(__file__).parents[1]
#: Few iterations and no cache: every run really solves, quickly.
FAST = ["--max-iterations", "3", "--no-cache"]
SETTINGS = SolverSettings(max_iterations=3)


def _suite_folder(folder: Path, scenarios: dict[str, Scenario]) -> Path:
    folder.mkdir(parents=True)
    for sid, scenario in scenarios.items():
        scenario.save(folder / f"{sid}.json")
    return folder


def _cli(args: list[str], cache: Path) -> subprocess.CompletedProcess:
    """``python -m solvers suite ARGS`` in a subprocess, with its own cache folder."""
    env = {**os.environ, "UAV_SECURE_ENV_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "solvers", "suite", *args, *FAST], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300, check=False)


def _in_process(argv: list[str], capsys) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``python -m solvers ARGV`` run in this process."""
    with pytest.raises(SystemExit) as exit_:
        run_cli(lambda: main(argv))
    captured = capsys.readouterr()
    return exit_.value.code, captured.out, captured.err


@pytest.fixture(scope="module")
def two(tmp_path_factory, small) -> dict:
    """A two-scenario folder (the small scenario, and it with Gamma = -95 dB) solved by ``--jobs 2``."""
    root = tmp_path_factory.mktemp("sweep")
    scenarios = {"base": small, "gamma95": small.replace(gamma_db=-95.0)}
    folder = _suite_folder(root / "suite", scenarios)
    out = root / "pool"
    proc = _cli([str(folder), "--out", str(out), "--jobs", "2"], root / "cache-pool")
    return {"root": root, "folder": folder, "scenarios": scenarios, "out": out, "proc": proc}


def test_process_pool_writes_every_result_and_the_index(two) -> None:
    proc, out = two["proc"], two["out"]
    assert proc.returncode == 0, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    assert "suite suite: 2/2 scenario(s) solved feasibly" in proc.stdout
    index = json.loads((out / "index.json").read_text())
    assert index["backend"] == "processes" and index["jobs"] == index["workers"] == 2 and index["cache"] is None
    assert index["suite"] == "suite" and index["version"] is None and index["wall_s"] > 0
    assert sorted(index["scenarios"]) == ["base", "gamma95"]
    for sid, row in index["scenarios"].items():
        result = SolveResult.load(out / f"{sid}.json")
        assert row["status"] == "ok" and row["feasible"] and row["message"] is None and not row["cached"]
        assert row["source"] == "solved"  # FAST has --no-cache (--resolve)
        assert row["asse"] == result.asse and row["asse_exact"] == result.asse_exact
        assert row["iterations"] == result.iterations <= 3
        assert result.scenario == two["scenarios"][sid]
    assert index["scenarios"]["base"]["asse"] != index["scenarios"]["gamma95"]["asse"]
    assert not list(out.glob(".*.tmp")), "a temporary file was left behind"

    # the same tasks solved serially in this process, through the API: the same numbers
    seen = []
    tasks = [(sid, scenario, SETTINGS) for sid, scenario in two["scenarios"].items()]
    outcomes = solve_many(tasks, use_cache=False, on_done=lambda sid, outcome: seen.append(sid))
    assert list(outcomes) == seen == ["base", "gamma95"]
    for sid, outcome in outcomes.items():
        assert outcome["status"] == "ok"
        assert outcome["result"]["asse"] == pytest.approx(index["scenarios"][sid]["asse"], rel=1e-12, abs=0)


def test_ray_gives_the_same_asse_as_the_process_pool(two) -> None:
    pytest.importorskip("ray")
    out = two["root"] / "ray"
    proc = _cli([str(two["folder"]), "--out", str(out), "--jobs", "2", "--ray"], two["root"] / "cache-ray")
    assert proc.returncode == 0, f"stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    ray_index = json.loads((out / "index.json").read_text())
    pool_index = json.loads((two["out"] / "index.json").read_text())
    assert ray_index["backend"] == "ray" and ray_index["ray_address"] is None
    assert "backend ray, 2 solve(s) at once" in proc.stdout.splitlines()[0] and ray_index["workers"] == 2
    assert all(", solved in " in line for line in proc.stdout.splitlines() if line.startswith("["))
    assert sorted(ray_index["scenarios"]) == sorted(pool_index["scenarios"])
    for sid, row in ray_index["scenarios"].items():
        pool = pool_index["scenarios"][sid]
        assert row["status"] == "ok" and row["feasible"] and row["iterations"] == pool["iterations"]
        assert row["asse"] == pytest.approx(pool["asse"], rel=1e-12, abs=0)
        assert row["asse_exact"] == pytest.approx(pool["asse_exact"], rel=1e-12, abs=0)
        assert SolveResult.load(out / f"{sid}.json").asse == row["asse"]


def test_a_failed_scenario_is_a_row_of_the_index(tmp_path, small, capsys) -> None:
    folder = _suite_folder(tmp_path / "mixed", {"good": small, "unreachable": small.replace(r_min_bps_hz=50.0)})
    out = tmp_path / "out"
    code, stdout, _ = _in_process(["suite", str(folder), "--out", str(out), *FAST], capsys)
    assert code == 1
    assert "1/2 scenario(s) solved feasibly; not: unreachable (solver_error)" in stdout
    rows = json.loads((out / "index.json").read_text())["scenarios"]
    assert rows["good"]["status"] == "ok" and rows["good"]["feasible"]
    bad = rows["unreachable"]
    assert bad["status"] == "solver_error" and "no feasible" in bad["message"]
    assert bad["asse"] is None and bad["feasible"] is None
    record = json.loads((out / "unreachable.json").read_text())
    assert record["status"] == "solver_error" and record["message"] == bad["message"]
    assert Scenario.from_dict(record["scenario"]).r_min_bps_hz == 50.0
    assert SolveResult.load(out / "good.json").asse == rows["good"]["asse"]


@pytest.mark.parametrize("flags, message", [
    (["--jobs", "0"], "error: argument --jobs: must be an integer >= 1, got 0"),
    (["--scheme", "nope"], "error: argument --scheme: invalid choice: 'nope'"),
    (["--out-is-input"], "is the suite's own folder"),
    (["--no-such-suite"], "error: suite: 'no-such-suite' is neither a shipped suite"),
    (["--no-out"], "error: the following arguments are required: --out"),
    (["--ray-missing"], "error: --ray: Ray is not installed; pip install -e '.[ray]'"),
])
def test_bad_input_is_one_error_line(tmp_path, small, capsys, monkeypatch, flags, message) -> None:
    folder = _suite_folder(tmp_path / "suite", {"base": small})
    out = tmp_path / "out"
    argv = ["suite", str(folder), "--out", str(out), *FAST]
    if flags == ["--out-is-input"]:
        argv[3] = str(folder)
    elif flags == ["--no-such-suite"]:
        argv[1] = "no-such-suite"
    elif flags == ["--no-out"]:
        del argv[2:4]
    elif flags == ["--ray-missing"]:
        monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
        argv.append("--ray")
    else:
        argv += flags
    code, _, stderr = _in_process(argv, capsys)
    assert code == 2 and stderr.startswith("error: ") and stderr.count("\n") == 1, stderr
    assert message in stderr
    assert not (out / "index.json").exists() and sorted(p.name for p in folder.iterdir()) == ["base.json"]
