"""Bad input, round three (issue #26): outputs that overwrite inputs, sweeps that lose results, hangs, config values
of the wrong type, inputs without a size bound. Each test failed before its fix; the classes are closed in
``uav_secure_env.outputs`` (a, b), ``solvers.sweep`` (c), ``agents.config_file`` (d), ``uav_secure_env.cluster`` (e)
and the scenario and file bounds (f)."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import train
from agents import training
from solvers import SolveResult, SolverSettings
from solvers.__main__ import main as solvers_main
from uav_secure_env import Scenario
from uav_secure_env.cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--max-iterations", "3", "--no-cache"]


def _cli(main, argv, capsys) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of a command line run in this process through run_cli."""
    with pytest.raises(SystemExit) as exit_:
        run_cli(lambda: main(argv))
    captured = capsys.readouterr()
    return exit_.value.code, captured.out, captured.err


def _one_line(code: int, err: str, *words: str) -> None:
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, (word, err)


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _indexed_suite(folder: Path, scenarios: dict[str, Scenario]) -> Path:
    """A suite laid out as the shipped ones: suite.json and scenarios/<id>.json."""
    (folder / "scenarios").mkdir(parents=True)
    for sid, scenario in scenarios.items():
        scenario.save(folder / "scenarios" / f"{sid}.json")
    (folder / "suite.json").write_text(json.dumps({"name": "mine", "version": 1, "scenarios": [
        {"id": sid, "file": f"scenarios/{sid}.json"} for sid in scenarios]}))
    return folder


# --- 1. an output file that is an input file -------------------------------------------------------------------

def test_a_suite_is_never_solved_into_its_own_scenario_folder(small, tmp_path, capsys):
    """`python -m solvers suite SUITE --out SUITE/scenarios` once replaced every scenario with its result."""
    suite = _indexed_suite(tmp_path / "suite", {"a": small, "b": small.replace(gamma_db=-95.0)})
    before = _snapshot(suite)
    for out in (suite / "scenarios", suite / "scenarios" / "deeper", suite, tmp_path):
        code, _, err = _cli(solvers_main, ["suite", str(suite), "--out", str(out), *FAST], capsys)
        _one_line(code, err, "--out")
        assert _snapshot(suite) == before
    # the shipped layout: results beside the scenarios, in SUITE/bcd
    code, out, _ = _cli(solvers_main, ["suite", str(suite), "--out", str(suite / "bcd"), *FAST], capsys)
    assert code in (0, 1) and sorted(p.name for p in (suite / "bcd").iterdir()) == ["a.json", "b.json", "index.json"]
    assert {k: v for k, v in _snapshot(suite).items() if not k.startswith("bcd")} == before


# --- 2. ensembles -----------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def agents_(small, tmp_path_factory):
    """Three untrained PPO agents: two of layers (16, 16) and seeds 0 and 1, one of layers (32, 32)."""
    from stable_baselines3 import PPO

    from agents import make_vec_env, save_agent

    root = tmp_path_factory.mktemp("agents")
    folders = {}
    for name, seed, arch in (("s0", 0, [16, 16]), ("s1", 1, [16, 16]), ("wide", 2, [32, 32])):
        venv = make_vec_env(small, 1, seed)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=seed,
                    policy_kwargs={"net_arch": arch})
        folders[name] = save_agent(root / name, model, venv, small, {"algo": "ppo", "num_timesteps": 64, "seed": seed})
    return folders


def test_an_ensemble_is_never_written_over_a_member_and_its_members_must_stack(agents_, tmp_path, capsys):
    """`python -m agents.ensemble A A B` once turned agent A into an ensemble; members of other layer sizes or the
    same member twice were accepted."""
    from agents.ensemble import main

    s0, s1, wide = (agents_[k] for k in ("s0", "s1", "wide"))
    before = _snapshot(s0)
    code, _, err = _cli(main, [str(s0), str(s0), str(s1)], capsys)
    _one_line(code, err, f"--out {s0}: is also member {s0}")
    code, _, err = _cli(main, [str(s0 / "inside"), str(s0), str(s1)], capsys)
    _one_line(code, err, "is inside member")
    assert _snapshot(s0) == before
    code, _, err = _cli(main, [str(tmp_path / "mixed"), str(s0), str(wide)], capsys)
    _one_line(code, err, "differ in their layer sizes")
    copy = tmp_path / "copy"
    shutil.copytree(s0, copy)
    for twice in ([str(s0), str(s0)], [str(s0), str(copy)]):
        code, _, err = _cli(main, [str(tmp_path / "twice"), *twice], capsys)
        _one_line(code, err, "each member plays once")
    assert not (tmp_path / "mixed").exists() and not (tmp_path / "twice").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy"]  # no partial folder left behind


def test_python_m_agents_ensemble_prints_no_warning_and_one_line_usage_errors():
    """It printed runpy's RuntimeWarning on every run and argparse's three-line usage for a mistake."""
    res = subprocess.run([sys.executable, "-m", "agents.ensemble"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    _one_line(res.returncode, res.stderr, "the following arguments are required")
    assert "Warning" not in res.stderr


# --- 3. a report over a training run ----------------------------------------------------------------------------

def _fake_run(folder: Path) -> Path:
    """A finished run folder as train.py leaves it (its best/ a copy of the shipped PPO agent)."""
    shutil.copytree(ROOT / "models" / "ppo", folder / "best")
    (folder / "learning_curve.csv").write_text("timesteps,asse\n2560,1.0\n")
    (folder / "summary.json").write_text(json.dumps({"policies": {"best": {}}}))
    (folder / "report.md").write_text("# PPO against BCD\n")
    return folder


def test_evaluate_never_writes_its_report_over_a_training_run(tmp_path, capsys):
    """`evaluate.py RUN/best bcd --out RUN` once replaced the run's report.md and summary.json."""
    import evaluate

    run = _fake_run(tmp_path / "run")
    before = _snapshot(run)
    for argv, words in (([str(run / "best"), "bcd", "--out", str(run)], ["holds POLICY"]),
                        (["heuristic", "--out", str(run)], ["holds a training run, not a report"]),
                        ([str(run / "best"), "--out", str(run / "best" / "eval")], ["is inside POLICY"]),
                        (["heuristic", "--out", str(run / "best" / "eval")], ["is inside an agent"]),
                        (["heuristic", "--out", str(ROOT / "models" / "ppo")], ["holds an agent, not a report"]),
                        (["heuristic", "--out", str(run / "best")], ["holds an agent"])):
        code, _, err = _cli(evaluate.report_main, argv, capsys)
        _one_line(code, err, *words)
        assert _snapshot(run) == before


# --- 4. a sweep that loses a worker -----------------------------------------------------------------------------

def _tasks(small, n: int):
    return [(f"s{i}", small.replace(gamma_db=-105.0 + i), SolverSettings(max_iterations=2)) for i in range(n)]


def test_a_sweep_survives_a_killed_worker(small):
    """One pool worker killed after the first result once made every other scenario "worker failed"."""
    from solvers.sweep import solve_many

    killed = []

    def kill_one(tid, outcome):
        if not killed:
            victim = multiprocessing.active_children()[0]
            os.kill(victim.pid, signal.SIGKILL)
            killed.append(victim.pid)

    outcomes = solve_many(_tasks(small, 3), jobs=2, use_cache=False, on_done=kill_one)
    assert killed and {o["status"] for o in outcomes.values()} == {"ok"}, outcomes


def test_only_the_scenario_that_kills_its_worker_fails(small, tmp_path):
    from solvers.sweep import _run_pool
    from sweep_jobs import die_on_the_third

    outcomes = {}
    _run_pool(_tasks(small, 5), 2, False, str(tmp_path), lambda tid, o: outcomes.__setitem__(tid, o),
              job=die_on_the_third)  # s2 kills its worker; the others report at once
    assert sorted(outcomes) == ["s0", "s1", "s2", "s3", "s4"]
    assert {tid for tid, o in outcomes.items() if o["status"] != "ok"} == {"s2"}
    assert "also when it was solved again alone" in outcomes["s2"]["message"]


def test_a_failed_rerun_never_replaces_good_results(small, tmp_path, capsys, monkeypatch):
    """A rerun whose solves failed once replaced the good results of an earlier run with failure records."""
    import solvers.sweep

    suite = _indexed_suite(tmp_path / "suite", {"a": small, "b": small.replace(gamma_db=-95.0)})
    out = tmp_path / "out"
    code, _, _ = _cli(solvers_main, ["suite", str(suite), "--out", str(out), *FAST], capsys)
    good = {sid: SolveResult.load(out / f"{sid}.json").asse for sid in ("a", "b")}
    monkeypatch.setattr(solvers.sweep, "solve_job", lambda *a: {"status": "error", "message": "worker failed: X"})
    code, stdout, _ = _cli(solvers_main, ["suite", str(suite), "--out", str(out), *FAST], capsys)
    assert code == 0 and "kept the earlier result" in stdout
    assert {sid: SolveResult.load(out / f"{sid}.json").asse for sid in ("a", "b")} == good
    rows = json.loads((out / "index.json").read_text())["scenarios"]
    assert all(r["status"] == "ok" and "kept the earlier result" in r["message"] for r in rows.values())
    # with other settings the earlier results are another run's: the failures are recorded, nothing kept
    code, _, _ = _cli(solvers_main, ["suite", str(suite), "--out", str(out), "--max-iterations", "2", "--no-cache"],
                      capsys)
    assert code == 1 and json.loads((out / "a.json").read_text())["status"] == "error"


def test_a_sweep_stopped_part_way_leaves_the_earlier_results(small, tmp_path, capsys, monkeypatch):
    """A sweep interrupted after its first result once left a folder of two runs' results (and the old index)."""
    import solvers.sweep

    suite = _indexed_suite(tmp_path / "suite", {"a": small, "b": small.replace(gamma_db=-95.0)})
    out = tmp_path / "out"
    _cli(solvers_main, ["suite", str(suite), "--out", str(out), *FAST], capsys)
    before = _snapshot(out)
    real, calls = solvers.sweep.solve_job, []

    def interrupted_second(*a):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(solvers.sweep, "solve_job", interrupted_second)
    code, _, err = _cli(solvers_main, ["suite", str(suite), "--out", str(out), "--max-iterations", "2",
                                       "--no-cache"], capsys)
    assert code == 130 and _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "suite"]  # the partial folder went with it


# --- 5. a read-only cache ---------------------------------------------------------------------------------------

def test_an_unwritable_cache_costs_the_reuse_not_the_result(small, tmp_path):
    """With a read-only cache, `solvers solve` solved for seconds, then failed on the cache and wrote nothing."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    env = {**os.environ, "UAV_SECURE_ENV_CACHE": str(blocker / "bcd"), "OMP_NUM_THREADS": "1"}
    scen, out = tmp_path / "s.json", tmp_path / "r.json"
    small.save(scen)
    res = subprocess.run([sys.executable, "-m", "solvers", "solve", "--scenario", str(scen), "--out", str(out),
                          "--max-iterations", "2"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode in (0, 1) and SolveResult.load(out).scenario == small, res.stderr
    assert res.stderr.count("\n") == 1 and "the result was not cached" in res.stderr, res.stderr


# --- 6. a suite name that is also a folder here ------------------------------------------------------------------

def test_a_shipped_suite_name_that_is_also_a_folder_here_is_an_error(small, tmp_path, monkeypatch, capsys):
    """From a folder holding ./test/mine.json, `--suite test` once graded that one scenario instead of 64."""
    from uav_secure_env.suites import load_suite

    (tmp_path / "test").mkdir()
    small.save(tmp_path / "test" / "mine.json")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"suite 'test': names both the shipped suite test and the folder ./test; "
                                         r"write ./test for the folder or shipped:test"):
        load_suite("test")
    assert len(load_suite("shipped:test").entries) == 64 and len(load_suite("./test").entries) == 1
    code, _, err = _cli(solvers_main, ["suite", "test", "--out", str(tmp_path / "o")], capsys)
    _one_line(code, err, "names both the shipped suite test")
    assert not (tmp_path / "o").exists()


# --- 7, 10, 11. config files ------------------------------------------------------------------------------------

@pytest.mark.parametrize("data, words", [
    ({"randomize": "false"}, ["randomize must be true or false, got 'false'"]),
    ({"quick": 1}, ["quick must be true or false, got 1"]),
    ({"vec_env": "bogus"}, ["vec_env must be one of ['auto', 'native', 'dummy'], got 'bogus'"]),
    ({"scenario": 5}, ["scenario must be a string or null, got 5"]),
    ({"seeds": "0 1"}, ["seeds must be a list of integers or null, got '0 1'"]),
    ({"out": ["a"]}, ["out must be a string or null, got ['a']"]),
    ({"seed": 1.5}, ["seed must be an integer, got 1.5"]),
    ({"total_timesteps": True}, ["total_timesteps must be an integer or null, got True"]),
    ({"ppo": {"net_arch": "64 64"}}, ["ppo.net_arch must be a list of integers, got '64 64'"]),
    ({"env": {"enforce_budgets": "yes"}}, ["env.enforce_budgets must be true or false, got 'yes'"]),
    ({"ppo": {"gamma": 2}}, ["ppo.gamma: must be in (0, 1]"]),
])
def test_config_values_pass_the_validation_of_their_flags(data, words, tmp_path):
    """`{"randomize": "false"}` once trained over the distribution; `{"quick": 1}` and `{"vec_env": "bogus"}` passed;
    `{"scenario": 5}` and friends ended in TypeError tracebacks."""
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError) as exc:
        train.parse_args(["--config", str(path)])
    assert str(exc.value).startswith(f"--config {path}: "), exc.value
    for word in words:
        assert word in str(exc.value), (word, str(exc.value))


def test_every_setting_refuses_a_value_of_the_wrong_type(tmp_path):
    """The class (d): whatever field of train.py's settings a config file sets, an object is refused, naming it."""
    import dataclasses

    for f in dataclasses.fields(train.Args):
        if f.name == "config":
            continue
        path = tmp_path / f"{f.name}.json"
        value = {"x": 1}
        path.write_text(json.dumps({f.name: value} if f.name not in training._SECTIONS else {f.name: [1]}))
        with pytest.raises(ValueError, match=f"--config {path}: {f.name} must be"):
            train.parse_args(["--config", str(path)])


@pytest.mark.parametrize("text, message", [
    ("ppo:\n  learning_rate: [1\nseed: 2\n", r"not valid YAML at line \d+, column \d+"),
    ("seed: !!python/object/apply:os.system ['echo hacked']\n", "not valid YAML at line 1"),
    ("seed: 1\n seed: 2\n", "not valid YAML"),
])
def test_malformed_yaml_is_one_line(text, message, tmp_path, capfd):
    path = tmp_path / "cfg.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as exc:
        train.parse_args(["--config", str(path)])
    assert "\n" not in str(exc.value) and "hacked" not in capfd.readouterr().out


def test_yaml_numbers_are_yaml_1_2_numbers(tmp_path):
    """The README's `learning_rate: 1e-4` written as YAML was refused as "got '1e-4'" (PyYAML reads YAML 1.1)."""
    path = tmp_path / "cfg.yml"
    path.write_text("ppo:\n  learning_rate: 1e-4\n  clip_range: .25\n  max_grad_norm: 5E-1\nenv:\n"
                    "  it_penalty: +2e1\nout: 1e-4\n")
    with pytest.raises(ValueError, match="out must be a string or null, got 0.0001"):
        train.parse_args(["--config", str(path)])
    path.write_text("ppo:\n  learning_rate: 1e-4\n  clip_range: .25\n  max_grad_norm: 5E-1\nenv:\n  it_penalty: +2e1\n")
    args = train.parse_args(["--config", str(path)])
    assert (args.ppo.learning_rate, args.ppo.clip_range, args.ppo.max_grad_norm) == (1e-4, 0.25, 0.5)
    assert args.env.it_penalty == 20.0


# --- 8. Ray addresses -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cmd", [["-m", "solvers", "suite", "paper", "--out", "{out}", "--ray", "127.0.0.1:1"],
                                 ["train.py", "--seeds", "0", "1", "--quick", "--out", "{out}", "--ray",
                                  "127.0.0.1:1"]])
def test_a_ray_address_where_nothing_answers_is_one_line_at_once(cmd, tmp_path):
    """Both once retried for ever (killed at 60-90 s), printing Ray's retry warnings."""
    pytest.importorskip("ray")
    out = tmp_path / "out"
    start = time.monotonic()
    res = subprocess.run([sys.executable, *[a.format(out=out) for a in cmd]], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    _one_line(res.returncode, res.stderr, "--ray 127.0.0.1:1: nothing answers at 127.0.0.1:1")
    assert time.monotonic() - start < 60 and not out.exists()


def test_a_ray_address_that_answers_but_is_no_cluster_is_one_line_in_time():
    """In a process of its own: Ray's connection thread, given up on, may end the process that started it later."""
    pytest.importorskip("ray")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    address = f"127.0.0.1:{server.getsockname()[1]}"
    script = ("from uav_secure_env.cli import run_cli\n"
              "from uav_secure_env.cluster import start_ray\n"
              f"run_cli(lambda: start_ray({address!r}, timeout_s=5))\n")
    start = time.monotonic()
    try:
        res = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    finally:
        server.close()
    assert res.returncode == 2 and time.monotonic() - start < 40, res.stderr
    errors = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and f"--ray {address}: Ray " in errors[0] and "connect" in errors[0], res.stderr
    from uav_secure_env.cluster import start_ray

    with pytest.raises(ValueError, match="--ray nonsense: expected HOST:PORT"):
        start_ray("nonsense")


# --- 9 and (f). size bounds -------------------------------------------------------------------------------------

def test_the_number_of_gds_is_bounded_before_any_work(scenario):
    """100,000 GDs validated in a second, then a solve and the demo printed nothing for 45 s and more."""
    from uav_secure_env.scenario import MAX_GDS, ScenarioError

    rows = np.random.default_rng(0).uniform(-150, 150, size=(100_000, 2)).tolist()
    start = time.perf_counter()
    with pytest.raises(ScenarioError, match=f"scenario.gd_xy_m: must be at most {MAX_GDS} GDs \\(rows\\); got K = "
                                            "100000"):
        scenario.replace(gd_xy_m=rows)
    assert time.perf_counter() - start < 1.0
    with pytest.raises(ScenarioError, match="got K = 65"):
        scenario.replace(gd_xy_m=rows[:MAX_GDS + 1])


def test_input_files_are_bounded_in_size(scenario, tmp_path, monkeypatch):
    import uav_secure_env.scenario as scenario_mod
    from uav_secure_env.scenario import ScenarioError

    path = tmp_path / "s.json"
    scenario.save(path)
    monkeypatch.setattr(scenario_mod, "MAX_FILE_BYTES", path.stat().st_size - 1)
    with pytest.raises(ScenarioError, match="scenario file .*s.json: larger than"):
        Scenario.load(path)
    config = tmp_path / "cfg.json"
    config.write_text(json.dumps({"seed": 1, "pad": " " * path.stat().st_size}))
    with pytest.raises(ValueError, match="cfg.json: larger than"):
        train.parse_args(["--config", str(config)])


# --- 12. damaged run folders under --seeds ----------------------------------------------------------------------

def test_a_damaged_finished_run_is_one_line_naming_the_file(tmp_path):
    """A summary.json without `asse` ended in a KeyError traceback; a curve of non-UTF-8 bytes in a decode error
    naming no file."""
    from agents import seeds as seeds_mod

    run = tmp_path / "ppo-seed0"
    run.mkdir()
    policy = {"asse": 5.0, "feasible": True, "violations": {}}
    summary = {"args": {"total_timesteps": 2560}, "train_s": 1.0,
               "policies": {"best": {"feasible": True, "violations": {}}, "final": policy, "bcd": {"asse": 9.0}}}
    (run / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ValueError, match=r"summary.json: damaged \(policies.best.asse missing"):
        seeds_mod.aggregate(tmp_path, {0: run}, bcd_of=lambda path: 9.0, machine="test")
    summary["policies"]["best"] = policy
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "learning_curve.csv").write_bytes(b"timesteps,asse\n\xff\xfe,1\n")
    with pytest.raises(ValueError, match="learning curve file .*learning_curve.csv: not UTF-8"):
        seeds_mod.aggregate(tmp_path, {0: run}, bcd_of=lambda path: 9.0, machine="test")


# --- 13. usage lines --------------------------------------------------------------------------------------------

def test_usage_mistakes_are_one_clear_line(tmp_path, capsys):
    import evaluate

    code, _, err = _cli(solvers_main, ["suite", "paper", "--out", str(tmp_path / "o"), "--jobs", "abc"], capsys)
    _one_line(code, err, "argument --jobs: must be an integer >= 1, got 'abc'")
    for argv in (["--animate", "score", "--plan", "p.json"], ["--animate", "score"], ["bcd", "score"]):
        code, _, err = _cli(evaluate.report_main, argv, capsys)
        _one_line(code, err, "`score` is a subcommand and comes first (python evaluate.py score --plan")


# --- (a), (b): a training run's folder, a report killed part-way -------------------------------------------------

def test_a_run_folder_holds_one_run(tmp_path, small):
    """train.py into a folder holding another run once mixed both runs' files (and --seeds then read a stale
    summary.json); now it is refused, replaced whole with --force, or continued in place by --resume."""
    from uav_secure_env.outputs import OutputError

    run = _fake_run(tmp_path / "run")
    (run / "checkpoints" / "latest").mkdir(parents=True)
    before = _snapshot(run)
    with pytest.raises(OutputError, match=f"--out {run}: holds a finished training run; continue it with --resume "
                                          f"{run / 'checkpoints' / 'latest'}, replace it with --force"):
        train.prepare_run_folder(run, train.parse_args(["--out", str(run)]))
    assert _snapshot(run) == before
    scenario = run / "scenario.json"
    small.save(scenario)
    with pytest.raises(OutputError, match="holds --scenario"):  # --force would delete it with the old run
        train.prepare_run_folder(run, train.parse_args(["--out", str(run), "--force", "--scenario", str(scenario)]))
    scenario.unlink()
    shutil.copytree(ROOT / "models" / "ppo", tmp_path / "agent")  # a copy: a broken check must not lose the real one
    (tmp_path / "report").mkdir()
    (tmp_path / "report" / "report.md").write_text("")
    (tmp_path / "report" / "metrics.json").write_text("{}")
    for name in ("report", "agent"):
        other = tmp_path / name
        with pytest.raises(OutputError, match=f"holds an? {name}, not a training run"):
            train.prepare_run_folder(other, train.parse_args(["--out", str(other), "--force"]))
    # --resume from the run's own checkpoint continues it: the finished marks go until it finishes again
    args = train.parse_args(["--out", str(run)])
    args.resume = str(run / "checkpoints" / "latest")
    train.prepare_run_folder(run, args)
    assert not (run / "summary.json").exists() and not (run / "report.md").exists() and (run / "best").is_dir()
    # --force replaces the run whole
    assert train.prepare_run_folder(run, train.parse_args(["--out", str(run), "--force"])) == run
    assert list(run.iterdir()) == []
    # a folder that holds only the run's own scenario is fine (nothing of it is touched)
    mine = tmp_path / "mine"
    mine.mkdir()
    small.save(mine / "s.json")
    train.prepare_run_folder(mine, train.parse_args(["--out", str(mine), "--scenario", str(mine / "s.json")]))
    with pytest.raises(OutputError, match="holds files that are not a training run"):
        train.prepare_run_folder(mine, train.parse_args(["--out", str(mine)]))


def test_a_report_killed_part_way_leaves_the_earlier_one(tmp_path):
    """The class (b): a report is written into a hidden partial folder and swapped in whole at the end."""
    from agents.report import resolve_policy, write_report

    out = tmp_path / "report"
    write_report(out, {"default": Scenario.paper_default()}, [resolve_policy("heuristic")], figures=False)
    before = _snapshot(out)
    proc = subprocess.Popen([sys.executable, "evaluate.py", "tour", "--suite", "val", "--figures", "none", "--out",
                             str(out)], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = tmp_path / f".report.partial-{proc.pid}"
    deadline = time.monotonic() + 120
    while not (partial / "plans").is_dir() and time.monotonic() < deadline:  # episodes being written
        time.sleep(0.05)
    proc.kill()
    proc.wait()
    assert (partial / "plans").is_dir() and _snapshot(out) == before
    # the next report takes over the dead writer's partial folder and replaces the old report whole
    write_report(out, {"default": Scenario.paper_default()}, [resolve_policy("tour")], figures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
    assert "tour" in (out / "report.md").read_text() and not (out / "plans" / "default" / "heuristic.json").exists()


def test_seeds_train_an_unfinished_seed_anew_in_a_folder_of_its_own(tmp_path, monkeypatch):
    """An unfinished seed is trained anew: its folder replaced whole (--force), never two runs' files in one."""
    from agents import seeds as seeds_mod

    out = tmp_path / "seeds"
    (out / "ppo-seed1").mkdir(parents=True)
    (out / "ppo-seed1" / "learning_curve.csv").write_text("timesteps,asse\n")  # killed before it finished
    calls = []
    monkeypatch.setattr(seeds_mod, "_run_logged", lambda cmd, log: calls.append(cmd) or 3)
    assert train.main(["--seeds", "1", "2", "--out", str(out), "--quick"]) == 1
    assert [cmd[-1] == "--force" for cmd in calls] == [True, False]  # seed 2's folder does not exist
    with pytest.raises(ValueError, match="ppo-seed1: holds a training run, not a set of seeds"):
        train.main(["--seeds", "1", "--out", str(out / "ppo-seed1")])
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"mine: holds files that are not a set of seeds \(notes.txt\)"):
        train.main(["--seeds", "1", "--out", str(tmp_path / "mine")])


def test_counts_and_batches_are_bounded(small, tmp_path, capsys):
    """(f): every count a command takes has a bound with its reason; one suite's results never go into another
    suite's folder (the shipped layout, SUITE/bcd)."""
    from solvers.sweep import MAX_JOBS, solve_many
    from uav_secure_env.vector_env import MAX_SLOT_ROWS, DualUAVSecureVectorEnv

    with pytest.raises(ValueError, match=f"--jobs: at most {MAX_JOBS} .*got {MAX_JOBS + 1}"):
        solve_many(_tasks(small, 2), jobs=MAX_JOBS + 1)
    with pytest.raises(ValueError, match=f"num_envs: at most {MAX_SLOT_ROWS // small.n_slots:,} environments"):
        DualUAVSecureVectorEnv(num_envs=MAX_SLOT_ROWS // small.n_slots + 1, scenario=small)
    with pytest.raises(ValueError, match="--n-envs: at most 65,536 environments"):
        train.parse_args(["--n-envs", "65537"])
    with pytest.raises(ValueError, match="--torch-threads: at most the"):
        train.parse_args(["--torch-threads", str((os.cpu_count() or 1) + 1)])
    other = _indexed_suite(tmp_path / "other", {"a": small})
    code, _, err = _cli(solvers_main, ["suite", "paper", "--out", str(other / "bcd")], capsys)
    _one_line(code, err, "is inside another suite's folder")


def test_the_default_layout_of_runs_is_no_kind_of_output(small, tmp_path, monkeypatch):
    """runs/ holds train.py's runs (runs/ppo-seed0), evaluate.py's runs/eval and the demo's runs/demo side by side:
    a folder of runs is not itself a set of seeds, so none of them refuses the others."""
    from uav_secure_env.outputs import claim_folder, folder_kind

    monkeypatch.chdir(tmp_path)
    _fake_run(tmp_path / "runs" / "ppo-seed0")
    _fake_run(tmp_path / "runs" / "ppo-quick-seed0")
    assert folder_kind("runs") is None
    for out, kind in (("runs/demo", "demo"), ("runs/eval", "report"), ("runs/ppo-seed1", "training run"),
                      ("runs/bcd-test", "suite's solver results"), ("runs/ppo-seeds", "set of seeds")):
        assert claim_folder(out, kind) == Path(out)


def test_a_bug_keeps_its_traceback_and_bad_input_stays_one_line(monkeypatch, capsys):
    """run_cli: a plain ValueError from a library's Python code (a bug reaching numpy) is re-raised with its
    traceback; one raised by the project's own checks is one line, exit 2; UAV_SECURE_ENV_TRACEBACK=1 keeps all."""
    import numpy as np

    from uav_secure_env import EnvConfig
    from uav_secure_env.cli import run_cli

    with pytest.raises(ValueError, match="must be non-negative"):
        run_cli(lambda: np.linspace(0.0, 1.0, num=-1))
    with pytest.raises(SystemExit) as exit_:
        run_cli(lambda: EnvConfig(residual_to="nothing"))  # a plain ValueError of the project's own checks
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "config.residual_to: must be one of" in err
    monkeypatch.setenv("UAV_SECURE_ENV_TRACEBACK", "1")
    with pytest.raises(ValueError):
        run_cli(lambda: EnvConfig(residual_to="nothing"))
