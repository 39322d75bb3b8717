"""Robustness: random and extreme actions, odd scenarios, malformed files, interrupted saves.

Every bad input must end in a correct result or a one-line error naming the problem; nothing
may be lost. The fuzz test plays >= 100,000 random-action steps on randomised and edge-case
scenarios and checks every observation, reward and info value.
"""

import json
import math
import os
import stat
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401  (registers the environment)
from uav_secure_env import DualUAVSecureEnv, Plan, PlanError, Scenario, ScenarioError, ScenarioRandomizer
from uav_secure_env import score_plan, straight_line_plan
from uav_secure_env.cli import run_cli
from uav_secure_env.scenario import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------- fuzzing
def _edge_scenarios(base: Scenario) -> list[Scenario]:
    """Scenarios at the edges of what validation allows."""
    return [
        base.replace(r_e_m=0.0),  # perfect knowledge of E
        base.replace(gamma_db=-200.0),  # an interference threshold nothing can meet
        base.replace(p_j_max_w=1e-9, p_j_avg_w=1e-10),  # a jammer that can barely jam
        base.replace(p_gd_avg_w=0.0, p_j_avg_w=0.0, r_min_bps_hz=0.0),  # no power budget at all
        base.replace(r_min_bps_hz=0.0, d_min_m=0.0),  # constraints switched off
        base.replace(r_min_bps_hz=1e3, d_min_m=1e3),  # constraints nobody can meet
        base.replace(h_min_m=30.0, h_max_m=30.0 + 1e-6, u_start_m=(*base.u_start_m[:2], 30.0),
                     u_end_m=(*base.u_end_m[:2], 30.0), j_start_m=(*base.j_start_m[:2], 30.0),
                     j_end_m=(*base.j_end_m[:2], 30.0)),  # a razor-thin altitude band
        base.replace(duration_s=2.0, u_end_m=(base.u_start_m[0] + 10.0, *base.u_start_m[1:]),
                     j_end_m=(base.j_start_m[0] + 10.0, *base.j_start_m[1:])),  # N = 2
        base.replace(gd_xy_m=((0.0, 100.0),), pu_xy_m=(0.0, 105.0)),  # K = 1
        base.replace(u_hor_budget_w=1e6, u_ver_budget_w=1e6, j_hor_budget_w=1e6, j_ver_budget_w=1e6,
                     noise_power_dbm=-150.0),  # budgets that never bind, a very quiet channel
    ]


def _action(rng: np.random.Generator, size: int) -> np.ndarray:
    """Mostly uniform in [-3, 3]; now and then extreme finite values that the environment must clip."""
    a = rng.uniform(-3.0, 3.0, size)
    r = rng.random()
    if r < 0.1:
        idx = rng.integers(0, size, rng.integers(1, size + 1))
        a[idx] = rng.choice([1e30, -1e30, 3.0e38, -3.0e38, 1.7e308, -1.7e308, 1e-300, -0.0], len(idx))
    elif r < 0.2:
        a = np.sign(a)  # the corners of the box
    if rng.random() < 0.3:
        with np.errstate(over="ignore"):
            a = a.astype(np.float32)  # +-1.7e308 become +-inf in float32: keep float32 entries finite
        a[~np.isfinite(a)] = np.float32(3.0e38)
    return a


def _check_step(env, obs, reward, info, where: str) -> None:
    space = env.observation_space
    assert obs.dtype == np.float32 and np.all(np.isfinite(obs)), (where, obs)
    assert space.contains(obs), (where, obs[(obs < space.low) | (obs > space.high)])
    assert isinstance(reward, float) and math.isfinite(reward), (where, reward)
    bad = {k: v for k, v in info.items() if not math.isfinite(v)}
    assert not bad, (where, bad)


def _play(env, rng, steps: int, where: str) -> int:
    """Random-action steps with a reset at every episode end; returns the number of steps played."""
    obs, info = env.reset(seed=int(rng.integers(2**31)))
    assert env.observation_space.contains(obs)
    size = env.action_space.shape[0]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(_action(rng, size))
        _check_step(env, obs, reward, info, where)
        if terminated or truncated:
            plan = env.unwrapped.episode_plan()
            score = score_plan(env.unwrapped.scenario, plan)
            assert math.isfinite(score.asse) and math.isfinite(score.asse_exact), where
            assert all(math.isfinite(c.value) for c in score.constraints.values()), where
            obs, info = env.reset()
            assert env.observation_space.contains(obs), where
    return steps


def test_fuzz_random_and_extreme_actions(scenario, small):
    """>= 100,000 steps: randomised scenarios (a new one on every reset) and edge-case scenarios."""
    rng = np.random.default_rng(20240611)
    played = 0
    randomizer = ScenarioRandomizer()
    # through gymnasium.make (with its wrappers), a new scenario on every reset
    for base, steps in ((scenario, 40_000), (small, 20_000)):
        env = gym.make("DualUAVSecure-v0", scenario=base, randomizer=randomizer)
        played += _play(env, rng, steps, f"gym.make, randomised around K = {base.n_gds}")
        env.close()
    # the class directly, randomised
    env = DualUAVSecureEnv(scenario=scenario, randomizer=ScenarioRandomizer(gd_min_separation_m=0.0))
    played += _play(env, rng, 15_000, "direct, randomised")
    # edge-case scenarios, directly and through gymnasium.make
    for i, edge in enumerate(_edge_scenarios(scenario) + _edge_scenarios(small)):
        env = DualUAVSecureEnv(scenario=edge) if i % 2 else gym.make("DualUAVSecure-v0", scenario=edge)
        played += _play(env, rng, 1_300, f"edge scenario {i}")
        env.close()
    assert played >= 100_000


def test_jammer_exactly_on_eavesdropper_with_zero_radius(scenario):
    s = scenario.replace(r_e_m=0.0, j_start_m=tuple(scenario.e_start_m))
    env = DualUAVSecureEnv(scenario=s)
    env.reset(seed=0)
    a = -np.ones(env.action_space.shape)  # no jamming power, GD 1 scheduled
    a[8] = 1.0
    obs, reward, _, _, info = env.step(a)
    _check_step(env, obs, reward, info, "J on E")
    a[7] = 1.0  # full jamming power at zero distance: E's rate is (numerically) zero
    obs, reward, _, _, info = env.step(a)
    _check_step(env, obs, reward, info, "J on E, jamming")


@pytest.mark.parametrize("action, match", [
    (np.full(13, np.nan), "finite"),
    (np.r_[np.zeros(12), np.inf], "finite"),
    (np.r_[-np.inf, np.zeros(12)], "finite"),
    (np.zeros(12), "shape"),
    (np.zeros(14), "shape"),
    (np.zeros((1, 13)), "shape"),
    (0.5, "shape"),
    (["a"] * 13, "numbers"),
    ([None] * 13, "numbers|finite"),  # numpy reads None as NaN
    ("0" * 13, "shape|numbers"),
])
def test_bad_actions_are_value_errors_and_change_nothing(scenario, action, match):
    for env in (DualUAVSecureEnv(scenario=scenario), gym.make("DualUAVSecure-v0", scenario=scenario)):
        obs0, _ = env.reset(seed=3)
        with pytest.raises(ValueError, match=match):
            env.step(action)
        assert env.unwrapped.slot == 0  # the rejected action played no slot
        obs, reward, *_ = env.step(np.zeros(13))
        assert env.unwrapped.slot == 1 and math.isfinite(reward)


# ---------------------------------------------------------------------------------------------- scenarios
@pytest.mark.parametrize("changes, message", [
    ({"p_gd_max_w": -1.0}, "scenario.p_gd_max_w: must be > 0"),
    ({"u_ver_budget_w": -1.0}, "scenario.u_ver_budget_w: must be >= 0"),
    ({"h_min_m": 200.0}, "scenario.h_min_m: must be < h_max_m"),
    ({"h_min_m": "30"}, "scenario.h_min_m: expected a number"),
    ({"h_min_m": None}, "scenario.h_min_m: expected a number"),
    ({"h_min_m": True}, "scenario.h_min_m: expected a number"),
    ({"h_min_m": [30.0]}, "scenario.h_min_m: expected a number"),
    ({"h_min_m": float("inf")}, "scenario.h_min_m: must be finite"),
    ({"gamma_w": float("nan")}, "scenario.gamma_w: must be finite"),
    ({"duration_s": 10**400}, "scenario.duration_s: must be a finite number"),
    ({"duration_s": 1e12}, "scenario.duration_s: must be at most 100000 slots"),
    ({"slot_s": 1e-9}, "scenario.duration_s: must be at most 100000 slots"),
    ({"u_start_m": (0.0, 0.0)}, "scenario.u_start_m: expected shape \\[3\\]"),
    ({"u_start_m": "abc"}, "scenario.u_start_m: expected numbers"),
    ({"u_start_m": (True, 0.0, 30.0)}, "scenario.u_start_m: expected numbers"),
    ({"u_start_m": (float("nan"), 0.0, 30.0)}, "scenario.u_start_m: must be finite"),
    ({"gd_xy_m": ()}, "scenario.gd_xy_m: expected shape \\[K >= 1, 2\\]"),
    ({"gd_xy_m": ((1.0, 2.0), (3.0,))}, "scenario.gd_xy_m: expected numbers"),
    ({"gd_xy_m": ((1e10, 0.0),)}, "scenario.gd_xy_m: must be coordinates within"),
    ({"v_xy_max_mps": 1e300}, "scenario.v_xy_max_mps: must be <="),
    ({"plos_a": 1e12}, "scenario.plos_a: must be in \\(0, 90\\]"),
    ({"plos_b": 50.0}, "scenario.plos_b: must be in \\(0, 5\\]"),
    ({"alpha_los": 100.0, "alpha_nlos": 200.0}, "scenario.alpha_los: must be in \\(0, 10\\]"),
    ({"noise_power_w": 1e-320}, "scenario.noise_power_w: must be large enough"),
    ({"h_min_m": 1e-300}, "scenario.noise_power_w: must be large enough"),
    ({"gamma_w": 1e-320, "pu_xy_m": (-150.0, 50.001)}, "scenario.gamma_w: must be large enough"),
    ({"u_tip_speed_mps": 1e-200}, "scenario.u_rotor.tip_speed_mps: must be a value for which U's rotor"),
    ({"j_induced_velocity_mps": 1e-200}, "scenario.j_rotor.induced_velocity_mps: must be a value for which J's rotor"),
    ({"gamma_db": 1e6}, "scenario.gamma_db: .* out of range"),
    ({"gamma_db": "loud"}, "scenario.gamma_db: expected a number"),
    ({"gamma_db": -100.0, "gamma_w": 1e-10}, "not both"),
    ({"gama_w": 1.0}, "unknown keys \\['gama_w'\\]"),
])
def test_bad_scenarios_name_the_field_and_range(scenario, changes, message):
    with pytest.raises(ScenarioError, match=message):
        scenario.replace(**changes)
    plain = {k: v for k, v in changes.items() if k in scenario.to_dict()}
    if plain == changes:  # the same through from_dict (a JSON file's path)
        with pytest.raises(ScenarioError, match=message):
            Scenario.from_dict({**scenario.to_dict(), **changes})


def test_from_dict_rejects_non_objects_and_unknown_keys(scenario):
    for data in ([1, 2], None, "x", 3.0):
        with pytest.raises(ScenarioError, match="expected a JSON object"):
            Scenario.from_dict(data)
    data = scenario.to_dict()
    del data["r_e_m"]
    assert Scenario.from_dict(data) == scenario  # a missing key takes its default (tests/test_schema.py)
    with pytest.raises(ScenarioError, match="unknown keys"):
        Scenario.from_dict({**scenario.to_dict(), "colour": "red"})


def _broken_files(tmp_path: Path, good: str) -> dict[str, tuple[Path, str]]:
    """name -> (path, expected message) of the ways a JSON file can be broken."""
    files = {"truncated": good[: len(good) // 2], "not JSON": "hello", "empty": "", "a list": "[1, 2]",
             "deep": "[" * 100_000 + "]" * 100_000, "huge integer": "1" * 5000}
    out = {}
    for name, text in files.items():
        path = tmp_path / f"{name.replace(' ', '_')}.json"
        path.write_text(text)
        out[name] = (path, {"truncated": "not valid JSON", "not JSON": "not valid JSON", "empty": "not valid JSON",
                            "a list": "expected a JSON object", "deep": "not usable JSON",
                            "huge integer": "not usable JSON"}[name])
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    out["binary"] = (binary, "not UTF-8")
    folder = tmp_path / "folder.json"
    folder.mkdir()
    out["a folder"] = (folder, "cannot read")
    out["missing"] = (tmp_path / "missing.json", "cannot read \\(No such file")
    return out


def test_broken_scenario_and_plan_files_are_clear_errors(scenario, tmp_path):
    for name, (path, message) in _broken_files(tmp_path, scenario.to_json()).items():
        with pytest.raises(ScenarioError, match=message):
            Scenario.load(path)
        with pytest.raises(PlanError, match=message if name != "a list" else "plan: expected a JSON object"):
            Plan.load(path)
    bad = tmp_path / "bad_value.json"
    bad.write_text(scenario.to_json().replace('"r_e_m": 10.0', '"r_e_m": NaN'))
    with pytest.raises(ScenarioError, match=f"scenario file {bad}: scenario.r_e_m: must be finite"):
        Scenario.load(bad)


# ---------------------------------------------------------------------------------------------- plans
@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(p_gd=[-1.0] * 40), "plan.p_gd: powers must be >= 0 W, got -1.0 in slot 1"),
    (lambda d: d.update(p_j=[0.01] * 39 + [-0.5]), "plan.p_j: powers must be >= 0 W, got -0.5 in slot 40"),
    (lambda d: d.update(p_gd=[True] * 40), "plan.p_gd: expected a 1-D array of numbers"),
    (lambda d: d.update(p_gd="0.1"), "plan.p_gd: expected a 1-D array of numbers"),
    (lambda d: d.update(u=[[1e200, 0.0, 30.0]] * 40), "plan.u: values must be within"),
    (lambda d: d.update(j=[[0.0, 0.0]] * 40), "plan.j: expected shape \\[40, 3\\]"),
    (lambda d: d.update(p_j=[float("inf")] * 40), "plan.p_j: values must be finite"),
    (lambda d: d.update(schedule=[0, True] + [0] * 38), "plan.schedule: expected"),
    (lambda d: d.update(schedule=[1e300] * 40), "plan.schedule: values must be GD indices"),
    (lambda d: d.update(schedule=[float("nan")] * 40), "plan.schedule: expected integers"),
    (lambda d: d.update(schedule=["0"] * 40), "plan.schedule: expected integers"),
    (lambda d: d.update(schedule=[0] * 39), "plan.schedule: expected shape \\[40\\]"),
])
def test_bad_plans_name_the_field(scenario, mutate, message):
    data = straight_line_plan(scenario).to_dict()
    mutate(data)
    with pytest.raises(PlanError, match=message):
        Plan.from_dict(data)


def test_plan_against_the_scenario(scenario, small):
    plan = straight_line_plan(scenario)
    with pytest.raises(PlanError, match="has 40 slots, the scenario has N = 16"):
        score_plan(small, plan)
    data = plan.to_dict()
    data["schedule"] = [3] * 40
    with pytest.raises(PlanError, match="plan.schedule: values must be in \\[-1, 1\\] for K = 2"):
        score_plan(small.replace(duration_s=40.0, u_end_m=(80.0, 0.0, 30.0)), Plan.from_dict(data))


# ---------------------------------------------------------------------------------------------- agent folders
@pytest.fixture(scope="module")
def agent_folder(small, tmp_path_factory):
    """An untrained PPO agent on the small scenario, saved as train.py would (with normalisation)."""
    from stable_baselines3 import PPO

    from agents import make_vec_env, save_agent

    venv = make_vec_env(small, 1, 0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=0)
    folder = tmp_path_factory.mktemp("agent") / "best"
    save_agent(folder, model, venv, small, {"algo": "ppo", "num_timesteps": 0})
    return folder, model, venv


def _copy(folder: Path, dest: Path) -> Path:
    import shutil

    shutil.copytree(folder, dest)
    return dest


def _pickle_only(folder):
    """The folder without its weights-only files (SB3's model.zip alone, loaded with trust_pickle)."""
    for name in ("policy.safetensors", "policy.json"):
        (folder / name).unlink()
    return folder


@pytest.mark.parametrize("damage, message", [
    (lambda f: (_pickle_only(f) / "model.zip").unlink(), "no policy.safetensors with policy.json and no model.zip"),
    (lambda f: (_pickle_only(f) / "model.zip").write_bytes((f / "model.zip").read_bytes()[:3000]),
     "cannot load it as a PPO"),
    (lambda f: (_pickle_only(f) / "model.zip").write_text("not a zip"), "cannot load it as a PPO"),
    (lambda f: (f / "policy.safetensors").write_bytes((f / "policy.safetensors").read_bytes()[:3000]),
     "policy.safetensors: cannot read it"),
    (lambda f: (f / "policy.json").write_text("{"), "policy.json: not valid JSON"),
    (lambda f: (f / "settings.json").unlink(), "settings.json: cannot read"),
    (lambda f: (f / "settings.json").write_text('{"algo": "ppo"'), "settings.json: not valid JSON"),
    (lambda f: (f / "settings.json").write_text('["ppo"]'), "settings.json: expected a JSON object"),
    (lambda f: (f / "settings.json").write_text('{"algo": "dqn"}'), "settings.algo must be one of"),
    (lambda f: (_pickle_only(f) / "settings.json").write_text('{"algo": "sac"}'), "cannot load it as a SAC model"),
    (lambda f: (f / "settings.json").write_text('{"algo": "sac"}'), "a ppo policy, but settings.json says algo"),
    (lambda f: (f / "scenario.json").unlink(), "scenario.json: cannot read"),
    (lambda f: (f / "scenario.json").write_text("{"), "scenario.json: not valid JSON"),
    (lambda f: (f / "normalization.json").write_text("[1]"), "normalization.json: expected a JSON object"),
    (lambda f: (f / "normalization.json").write_text("{"), "normalization.json: not valid JSON"),
    (lambda f: (f / "normalization.json").write_text('{"mean": [0], "var": [1], "epsilon": 1e-8, "clip_obs": 10}'),
     "mean must have 27 entries"),
    (lambda f: (f / "normalization.json").write_text(json.dumps({
        "mean": [float("nan")] * 27, "var": [1] * 27, "epsilon": 1e-8, "clip_obs": 10})), "mean must be finite"),
    (lambda f: (f / "normalization.json").write_text(json.dumps({
        "mean": [0] * 27, "var": [1] * 27, "clip_obs": 10})), "missing keys \\['epsilon'\\]"),
    (lambda f: (f / "scenario.json").write_text(Scenario.paper_default().to_json()),  # trained for K = 2
     "K = 4|33 entries"),
])
def test_damaged_agent_folders_are_agent_errors(agent_folder, tmp_path, damage, message):
    from agents import AgentError, TrainedAgent

    folder = _copy(agent_folder[0], tmp_path / "agent")
    damage(folder)
    with pytest.raises(AgentError, match=message):
        TrainedAgent.load(folder, trust_pickle=not (folder / "policy.json").exists())


def test_agent_folder_for_another_k_is_named(agent_folder, tmp_path):
    from agents import AgentError, TrainedAgent

    folder = _copy(agent_folder[0], tmp_path / "agent")
    (folder / "normalization.json").unlink()  # past the statistics' own size check, to the network's
    settings = json.loads((folder / "settings.json").read_text())
    (folder / "settings.json").write_text(json.dumps({**settings, "normalized": False}))
    (folder / "scenario.json").write_text(Scenario.paper_default().to_json())
    with pytest.raises(AgentError, match="a folder trained for another K"):
        TrainedAgent.load(folder)


def test_agent_paths_that_are_not_agents(agent_folder, tmp_path):
    from agents import AgentError, TrainedAgent

    with pytest.raises(AgentError, match="does not exist"):
        TrainedAgent.load(tmp_path / "nowhere")
    (tmp_path / "file").write_text("x")
    with pytest.raises(AgentError, match="not a folder"):
        TrainedAgent.load(tmp_path / "file")
    partial = _copy(agent_folder[0], tmp_path / "best.tmp")
    with pytest.raises(AgentError, match="unfinished save"):
        TrainedAgent.load(partial)


# ---------------------------------------------------------------------------------------------- atomic saves
def test_interrupted_agent_save_keeps_the_previous_folder(agent_folder, small, tmp_path, monkeypatch):
    from agents import TrainedAgent, save_agent

    src, model, venv = agent_folder
    folder = _copy(src, tmp_path / "latest")
    (folder / "notes.txt").write_text("kept")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}

    def crash(*args, **kwargs):
        raise KeyboardInterrupt  # Ctrl-C in the middle of the save, after model.zip was written

    monkeypatch.setattr(type(venv), "save", crash)
    with pytest.raises(KeyboardInterrupt):
        save_agent(folder, model, venv, small, {"algo": "ppo", "num_timesteps": 99})
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # untouched
    assert (tmp_path / "latest.tmp").is_dir()  # the partial save, never loaded
    assert TrainedAgent.load(folder).settings["num_timesteps"] == 0
    # the next save replaces the partial one and carries over files that are not the agent's
    save_agent(folder, model, venv, small, {"algo": "ppo", "num_timesteps": 7})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest"]
    assert TrainedAgent.load(folder).settings["num_timesteps"] == 7
    assert (folder / "notes.txt").read_text() == "kept"


def test_agent_save_interrupted_between_its_renames(agent_folder, small, tmp_path):
    from agents import TrainedAgent, save_agent

    src, model, venv = agent_folder
    old = _copy(src, tmp_path / "latest.old")
    new = _copy(src, tmp_path / "latest.tmp")
    (new / "settings.json").write_text(json.dumps({"algo": "ppo", "num_timesteps": 5}))
    # the folder is missing: loading reads the completed new copy and changes nothing on disk
    assert TrainedAgent.load(tmp_path / "latest").settings["num_timesteps"] == 5
    assert old.is_dir() and new.is_dir() and not (tmp_path / "latest").exists()
    # the next save completes the swap first
    save_agent(tmp_path / "latest", model, venv, small, {"algo": "ppo", "num_timesteps": 6})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest"]
    assert TrainedAgent.load(tmp_path / "latest").settings["num_timesteps"] == 6


def test_atomic_write_text_keeps_old_file_and_usual_permissions(tmp_path, monkeypatch):
    path = tmp_path / "report.md"
    atomic_write_text(path, "old\n")
    umask = os.umask(0o022)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask

    def crash(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", crash)
    with pytest.raises(OSError):
        atomic_write_text(path, "new\n")
    monkeypatch.undo()
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["report.md"]


def test_learning_curve_survives_a_cut_line(tmp_path):
    from agents.callbacks import _append_row, _prepare_curve
    from agents.report import _read_curve

    curve = tmp_path / "learning_curve.csv"
    _prepare_curve(curve, fresh=True)
    _append_row(curve, [1000, 1.0, 0.5, 1.0, 1.1, 0.25, True])
    with open(curve, "a") as fh:
        fh.write("2000,2.0,0.")  # killed in the middle of a write
    _prepare_curve(curve, fresh=False)  # the resumed run cuts the partial line
    _append_row(curve, [3000, 3.0, 0.5, 1.0, 1.1, 0.5, False])
    lines = curve.read_text().splitlines()
    assert lines[0].startswith("timesteps,") and len(lines) == 3 and lines[2].startswith("3000,")
    with open(curve, "a") as fh:
        fh.write("garbage,,\n4000,x,y,z,w,v,True\n")
    assert [r["timesteps"] for r in _read_curve(curve)] == [1000, 3000]  # bad rows skipped, not fatal
    _prepare_curve(curve, fresh=True)  # a new run into the same folder starts a new curve
    assert curve.read_text().splitlines() == [lines[0]]


# ---------------------------------------------------------------------------------------------- command lines
def _cli(monkeypatch, capsys, main, argv: list[str]) -> tuple[int, str]:
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exc:
        run_cli(main)
    return exc.value.code, capsys.readouterr().err


def _assert_one_line_error(code, err, *words):
    assert code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, (word, err)


def test_cli_bad_inputs_are_one_line_errors(monkeypatch, capsys, tmp_path, scenario, agent_folder):
    import evaluate

    from uav_secure_env.__main__ import main as env_main

    files = _broken_files(tmp_path, scenario.to_json())
    for name, (path, _) in files.items():
        code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", "score", "--plan", str(path)])
        _assert_one_line_error(code, err, "plan")
        code, err = _cli(monkeypatch, capsys, env_main, ["uav_secure_env", "scenario", "--scenario", str(path)])
        _assert_one_line_error(code, err, "scenario")
    code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", "score", "--plan"])
    _assert_one_line_error(code, err, "--plan")
    # an agent trained for K = 2 on the K = 4 default scenario; damaged weights
    code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", str(agent_folder[0]), "heuristic",
                                                          "--out", str(tmp_path / "out")])
    _assert_one_line_error(code, err, "K = 2", "K = 4")
    damaged = _copy(agent_folder[0], tmp_path / "damaged")
    (damaged / "policy.safetensors").write_bytes(b"\x08\x00 truncated")
    code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", str(damaged), "--out", str(tmp_path / "o")])
    _assert_one_line_error(code, err, "policy.safetensors")
    code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", "heuristic", "--scenario", "a/s.json",
                                                          "--scenario", "b/s.json"])
    _assert_one_line_error(code, err, "--scenario")
    (tmp_path / "taken").write_text("a file")
    code, err = _cli(monkeypatch, capsys, evaluate.main, ["evaluate.py", "heuristic", "--out",
                                                          str(tmp_path / "taken" / "report")])
    _assert_one_line_error(code, err, "taken")


def test_cli_keeps_tracebacks_for_bugs(monkeypatch):
    def buggy():
        return None + 1  # a real bug, not a user mistake

    with pytest.raises(TypeError):
        run_cli(buggy)


def test_train_resume_of_damaged_checkpoints_is_one_line(agent_folder, tmp_path, monkeypatch, capsys):
    import train

    damaged = _copy(agent_folder[0], tmp_path / "latest")
    (damaged / "scenario.json").write_text("[]")
    code, err = _cli(monkeypatch, capsys, train.main, ["train.py", "--resume", str(damaged)])
    _assert_one_line_error(code, err, "--resume", "scenario")
    code, err = _cli(monkeypatch, capsys, train.main, ["train.py", "--resume", str(agent_folder[0]), "--algo", "sac"])
    _assert_one_line_error(code, err, "PPO checkpoint")
    code, err = _cli(monkeypatch, capsys, train.main, ["train.py", "--n-envs", "zero"])
    _assert_one_line_error(code, err, "--n-envs")
    code, err = _cli(monkeypatch, capsys, train.main, ["train.py", "--n-envs", "0"])
    _assert_one_line_error(code, err, "--n-envs")


def test_cli_subprocess_error_is_one_line(tmp_path):
    """The real entry point: no traceback, one line, exit code 2."""
    path = tmp_path / "s.json"
    path.write_bytes(b"\x00\xff")
    res = subprocess.run([sys.executable, "-m", "uav_secure_env", "scenario", "--scenario", str(path)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "not UTF-8" in res.stderr, res.stderr
