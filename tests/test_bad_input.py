"""Bad input, round two (issue #15): empty paths, outputs that would overwrite inputs, scenarios that validate
but could not be used; each ends in one line naming the field, and nothing is lost."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("argv", [["train.py", "--resume", ""], ["train.py", "--scenario", " "],
                                  ["train.py", "--out", ""]])
def test_train_py_refuses_empty_path_flags(argv, monkeypatch):
    """`python train.py --resume ""` (an unset variable) once started a fresh 2M-step run."""
    import sys

    import train

    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(ValueError, match=f"{argv[1]}: must be a path, got an empty string"):
        train.parse_args(argv[1:])


@pytest.mark.parametrize("cmd", [
    ["-m", "solvers", "solve", "--scenario", "{s}", "--out", "{s}"],
    ["-m", "uav_secure_env", "demo", "--scenario", "{d}/plan.json", "--out", "{d}"],
    ["evaluate.py", "heuristic", "--scenario", "{d}/report.md", "--out", "{d}"],
    ["-m", "solvers", "solve", "--out", ""],
])
def test_an_output_that_would_overwrite_an_input_is_a_one_line_error(cmd, small, tmp_path):
    """`python -m solvers solve --scenario s.json --out s.json` once overwrote the scenario with the result."""
    import subprocess
    import sys

    folder = tmp_path / "out"
    folder.mkdir()
    scen = tmp_path / "s.json"
    for path in (scen, folder / "plan.json", folder / "report.md"):
        small.save(path)
    before = {p: p.read_bytes() for p in (scen, folder / "plan.json", folder / "report.md")}
    args = [a.format(s=scen, d=folder) for a in cmd]
    res = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr
    assert "overwrite" in res.stderr or "empty string" in res.stderr, res.stderr
    assert {p: p.read_bytes() for p in before} == before  # nothing lost


def test_a_scenario_too_long_for_the_solver_says_so_in_one_line(scenario):
    """10,000 slots passed validation (the environment plays them) and died in numpy inside the solver."""
    from solvers import solve
    from solvers.bcd import MAX_SOLVER_SLOTS, SolverError

    long = scenario.replace(duration_s=float(MAX_SOLVER_SLOTS + 1))  # the environment takes it
    with pytest.raises(SolverError, match=f"scenario.duration_s: .*at most {MAX_SOLVER_SLOTS}"):
        solve(long, use_cache=False)


@pytest.mark.parametrize("damage, message", [
    (lambda f: _edit(f / "settings.json", algo=["ppo"]), "settings.algo must be one of"),
    (lambda f: _edit(f / "settings.json", algo={"name": "ppo"}), "settings.algo must be one of"),
    (lambda f: _edit(f / "normalization.json", mean=lambda m: [str(v) for v in m]), "mean must be a list of numbers"),
    (lambda f: _edit(f / "normalization.json", var=lambda v: [True] * len(v)), "var must be a list of numbers"),
])
def test_agent_folders_with_wrong_types_are_refused_when_loaded(damage, message, tmp_path):
    """A list as `algo` gave a TypeError traceback; strings as normalisation numbers failed only at predict time."""
    import shutil

    from agents import AgentError, TrainedAgent

    folder = tmp_path / "agent"
    shutil.copytree(ROOT / "models" / "ppo", folder)
    damage(folder)
    with pytest.raises(AgentError, match=message):
        TrainedAgent.load(folder)


def _edit(path: Path, **changes) -> None:
    """Rewrite a JSON object's keys: a value, or a function of the old value."""
    import json

    data = json.loads(path.read_text())
    data.update({k: v(data[k]) if callable(v) else v for k, v in changes.items()})
    path.write_text(json.dumps(data))


@pytest.mark.parametrize("cmd", [["evaluate.py", "heuristic", "--seed", "-1"],
                                 ["-m", "uav_secure_env", "demo", "--seed", "-1"],
                                 ["evaluate.py", "heuristic", "--seed", "x"]])
def test_negative_seeds_are_a_one_line_error(cmd, tmp_path):
    """They once ended in a gymnasium traceback after the set-up."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, *cmd, "--out", str(tmp_path / "o")], cwd=ROOT, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "--seed: must be an integer >= 0" in res.stderr, \
        res.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("bad, kind", [([True] * 13, "booleans"), ([0.5 + 1j] * 13, "complex numbers"),
                                       (["0.5"] * 13, "strings"), ([0.5] * 12 + [None], "object values"),
                                       ([0.5] * 12 + [True], "booleans")])
def test_actions_are_real_numbers_in_every_env(bad, kind):
    """`env.step([True] * 13)` once played True as 1; complex actions lost their imaginary part; "0.5" passed."""
    import gymnasium as gym
    import numpy as np

    import uav_secure_env  # noqa: F401
    from uav_secure_env.multiagent import DualUAVSecureParallelEnv
    from uav_secure_env.vector_env import DualUAVSecureVectorEnv

    env = gym.make("DualUAVSecure-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action: expected real numbers, got {kind}"):
        env.step(bad)
    vec = DualUAVSecureVectorEnv(num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=f"actions: expected real numbers, got {kind}"):
        vec.step([bad, bad])
    par = DualUAVSecureParallelEnv()
    par.reset(seed=0)
    u, j = bad[:9], bad[9:]
    with pytest.raises(ValueError, match=f"actions\\['[UJ]'\\]: expected real numbers, got {kind}"):
        par.step({"U": u, "J": j})
    env.step(np.zeros(13, dtype=np.int64))  # integers are numbers


@pytest.mark.parametrize("field", ["p_gd", "p_j", "u"])
def test_plan_numbers_given_as_strings_are_refused_like_string_schedules(field, small):
    from uav_secure_env import Plan, PlanError, straight_line_plan

    data = straight_line_plan(small).to_dict()
    data[field] = [[str(v) for v in row] for row in data[field]] if field == "u" else [str(v) for v in data[field]]
    with pytest.raises(PlanError, match=f"plan.{field}: expected a [12]-D array of numbers"):
        Plan.from_dict(data)


def test_api_arguments_of_the_wrong_type_are_named():
    import gymnasium as gym

    import uav_secure_env  # noqa: F401
    from uav_secure_env.multiagent import DualUAVSecureParallelEnv

    env = gym.make("DualUAVSecure-v0")
    for options in ("x", [1, 2]):
        with pytest.raises(ValueError, match="options: expected a dict"):
            env.reset(options=options)
        with pytest.raises(ValueError, match="options: expected a dict"):
            DualUAVSecureParallelEnv().reset(options=options)
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="seed: expected an integer >= 0"):
            env.reset(seed=seed)
    from uav_secure_env.vector_env import DualUAVSecureVectorEnv

    vec = DualUAVSecureVectorEnv(num_envs=2)
    for seed in (-1, "3", [0, -2], 1.5):
        with pytest.raises(ValueError, match="seed: "):
            vec.reset(seed=seed)
    with pytest.raises(ValueError, match="options: expected a dict"):
        vec.reset(options="x")
    with pytest.raises(ValueError, match="randomizer: expected a ScenarioRandomizer or None, got str"):
        gym.make("DualUAVSecure-v0", randomizer="yes")
    with pytest.raises(ValueError, match="config.position_scale_m: must be >= 0.001 m"):
        gym.make("DualUAVSecure-v0", config={"position_scale_m": 1e-40})


def test_a_resumed_run_drops_the_curve_rows_of_steps_it_never_saved(tmp_path):
    """After SIGTERM and --resume the curve once held two rows for one step, with different ASSE."""
    from agents.callbacks import _prepare_curve

    curve = tmp_path / "learning_curve.csv"
    curve.write_text("timesteps,asse\n100,1.0\n200,2.0\n300,3.0\nbad,row\n310,3.1")  # a cut last line too
    _prepare_curve(curve, fresh=False, fields=("timesteps", "asse"), resumed_at=200)  # the checkpoint's step
    assert curve.read_text() == "timesteps,asse\n100,1.0\n200,2.0\nbad,row\n"
    _prepare_curve(curve, fresh=False, fields=("timesteps", "asse"), resumed_at=200)  # idempotent
    assert curve.read_text() == "timesteps,asse\n100,1.0\n200,2.0\nbad,row\n"


def test_two_reports_into_one_folder_are_refused_while_the_first_runs(small, tmp_path):
    """Two evaluate.py runs on one --out once left a folder mixing both runs' files."""
    import subprocess
    import sys

    from agents.report import resolve_policy, write_report

    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / f".out.partial-{holder.pid}").mkdir()  # a live writer's folder in the making
        with pytest.raises(ValueError, match=f"another run \\(process {holder.pid}\\) is writing"):
            write_report(out, {"small": small}, [resolve_policy("heuristic")], figures=False)
    finally:
        holder.kill()
        holder.wait()
    # its writer gone, its partial folder is stale: removed, and the report written whole
    write_report(out, {"small": small}, [resolve_policy("heuristic")], figures=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and (out / "report.md").is_file()


def test_ctrl_c_while_train_py_loads_its_libraries_is_one_line():
    """Ctrl-C during torch's and SB3's import once printed a KeyboardInterrupt traceback."""
    import signal
    import subprocess
    import sys
    import time

    if not Path("/proc/self/maps").exists():
        pytest.skip("needs /proc to see when torch is loading")
    proc = subprocess.Popen([sys.executable, "train.py", "--quick"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    maps, deadline = Path(f"/proc/{proc.pid}/maps"), time.monotonic() + 60
    while "libtorch" not in maps.read_text() and time.monotonic() < deadline:  # torch's import has begun
        time.sleep(0.005)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and err.strip() == "interrupted", err


def test_an_interference_limit_too_large_to_matter_is_refused_by_validation(scenario):
    """`gamma_w: 1e308` solved but printed about 100 lines of RuntimeWarning from ratios to Gamma."""
    from uav_secure_env.scenario import MAX_GAMMA_W, ScenarioError

    with pytest.raises(ScenarioError, match="scenario.gamma_w: must be <= 1000 W \\(30 dBW\\)"):
        scenario.replace(gamma_w=1e308)
    assert scenario.replace(gamma_w=MAX_GAMMA_W).gamma_w == MAX_GAMMA_W


def test_score_plan_and_the_randomizer_name_arguments_of_the_wrong_type(scenario):
    import numpy as np

    from uav_secure_env import ScenarioRandomizer, score_plan, straight_line_plan

    with pytest.raises(ValueError, match="scenario: expected a Scenario, got str"):
        score_plan("x", straight_line_plan(scenario))
    with pytest.raises(ValueError, match="plan: expected a Plan"):
        score_plan(scenario, straight_line_plan(scenario).to_dict())
    with pytest.raises(ValueError, match="base: expected a Scenario"):
        ScenarioRandomizer().sample("x", np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng: expected a numpy.random.Generator"):
        ScenarioRandomizer().sample(scenario, 0)


def test_ctrl_c_while_a_finished_cli_exits_is_ignored():
    """`evaluate.py` interrupted while exiting once printed "Exception ignored in atexit" (and exited 0)."""
    import signal
    import subprocess
    import sys
    import time

    script = ("import atexit, sys, time\n"
              "from uav_secure_env.cli import run_cli\n"
              "def main():\n"
              "    atexit.register(time.sleep, 1.5)  # a library's exit handler, registered during the run\n"
              "    print('done', flush=True)\n"
              "    return 0\n"
              "run_cli(main)\n")
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline() == "done\n"
    time.sleep(0.5)  # inside the exit handler's sleep
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and err == "", err


def test_ctrl_c_while_python_m_solvers_loads_is_one_line():
    """Ctrl-C while `python -m solvers` imported cvxpy once printed a KeyboardInterrupt traceback."""
    import signal
    import subprocess
    import sys
    import time

    if not Path("/proc/self/maps").exists():
        pytest.skip("needs /proc to see when cvxpy is loading")
    proc = subprocess.Popen([sys.executable, "-m", "solvers", "solve", "--out", "unused.json"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    maps, deadline = Path(f"/proc/{proc.pid}/maps"), time.monotonic() + 60
    while "numpy" not in maps.read_text() and time.monotonic() < deadline:  # the heavy imports have begun
        time.sleep(0.002)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err and err.strip() == "interrupted", err
    assert not (ROOT / "unused.json").exists()


@pytest.mark.parametrize("flag, value", [("--epsilon", "inf"), ("--epsilon", "nan"), ("--epsilon", "-1")])
def test_a_non_finite_solver_flag_is_refused_before_the_solve(flag, value, tmp_path):
    """`--epsilon inf` was accepted and failed only after the whole solve, on its result."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "solvers", "solve", flag, value, "--out", str(tmp_path / "r.json"),
                          "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "settings.epsilon: must be a finite number >= 0" in res.stderr, res.stderr
    assert not (tmp_path / "r.json").exists()  # refused by SolverSettings, before any solve


def test_solver_and_agent_entry_points_name_arguments_of_the_wrong_type(scenario):
    from agents import AgentError, TrainedAgent
    from solvers import solve
    from uav_secure_env import PlanPolicy, straight_line_plan

    for call, message in ((lambda: solve("x"), "scenario: expected a Scenario or None, got str"),
                          (lambda: solve(scenario, "x"), "settings: expected a SolverSettings or None, got str"),
                          (lambda: solve(scenario, start_plan="x"), "start_plan: expected a Plan or None, got str"),
                          (lambda: PlanPolicy("x", straight_line_plan(scenario)), "scenario: expected a Scenario"),
                          (lambda: PlanPolicy(scenario, "x"), "plan: expected a Plan")):
        with pytest.raises(ValueError, match=message):
            call()
    with pytest.raises(AgentError, match="agent folder: expected a path, got int"):
        TrainedAgent.load(3)
