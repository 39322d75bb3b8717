"""Conventions a library relies on (issue #27): where a suite's results come from and how many solves ran at once,
the episode's horizon as Gymnasium, SB3 and gymnax see it, the ``eval/feasible`` TensorBoard scalar and a progress
bar that ends at its total."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.logger import KVWriter, Logger

import train
from agents.callbacks import BCDEvalCallback, SuiteEvalCallback
from agents.factory import make_vec_env
from solvers.__main__ import main as solvers_main
from uav_secure_env import DualUAVSecureEnv, Scenario
from uav_secure_env.cli import run_cli
from uav_secure_env.scenario import MAX_SLOTS

torch.set_num_threads(1)


def _solvers(argv: list[str], capsys) -> tuple[int, str]:
    """Exit code and stdout of ``python -m solvers ARGV`` run in this process."""
    with pytest.raises(SystemExit) as exit_:
        run_cli(lambda: solvers_main(argv))
    return exit_.value.code, capsys.readouterr().out


def _scenario_lines(stdout: str) -> list[str]:
    return [line for line in stdout.splitlines() if line.startswith("[")]


# --------------------------------------------------------------------------- python -m solvers suite: sources, jobs

def test_a_shipped_suite_says_shipped_on_every_line(tmp_path, monkeypatch, capsys):
    """An empty cache: every result is the suite's shipped one, and each line says so (it said "cached")."""
    monkeypatch.setenv("UAV_SECURE_ENV_CACHE", str(tmp_path / "empty-cache"))
    code, out = _solvers(["suite", "paper", "--out", str(tmp_path / "out")], capsys)
    assert code == 0, out
    lines = _scenario_lines(out)
    assert len(lines) == 5 and all(line.endswith(", shipped") for line in lines), out
    assert "cached" not in out and "1 solve(s) at once" in out.splitlines()[0]
    index = json.loads((tmp_path / "out" / "index.json").read_text())
    assert {row["source"] for row in index["scenarios"].values()} == {"shipped"}
    assert index["workers"] == 1 and not (tmp_path / "empty-cache").exists()  # nothing solved, nothing cached


def test_cache_then_solved_with_resolve_and_the_old_no_cache(tmp_path, small, monkeypatch, capsys):
    """A folder's scenario: solved (and cached) the first time, from the cache the second, solved again with
    --resolve (which reads and writes no cache), and --no-cache is the same flag."""
    monkeypatch.setenv("UAV_SECURE_ENV_CACHE", str(tmp_path / "cache"))
    folder = tmp_path / "suite"
    folder.mkdir()
    small.save(folder / "base.json")
    argv = ["suite", str(folder), "--out", str(tmp_path / "out"), "--max-iterations", "2"]
    sources = []
    for extra in ([], [], ["--resolve"], ["--no-cache"]):
        code, out = _solvers(argv + extra, capsys)
        assert code == 0, out
        (line,) = _scenario_lines(out)
        sources.append(json.loads((tmp_path / "out" / "index.json").read_text())["scenarios"]["base"]["source"])
        if extra:
            assert "--resolve: every scenario solved now, nothing cached" in out.splitlines()[0]
            assert ", solved in " in line
    assert sources == ["solved", "cache", "solved", "solved"]
    assert len(list((tmp_path / "cache").glob("*.json"))) == 1  # the first run's; --resolve wrote none


def test_the_help_says_what_resolve_skips(capsys):
    with pytest.raises(SystemExit):
        solvers_main(["suite", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--resolve, --no-cache" in text
    assert "read neither the BCD results shipped with the suites nor the result cache ($UAV_SECURE_ENV_CACHE" in text


class _Ref:
    """A Ray object reference of :class:`_FakeRay`: the task's outcome (hashable by identity, as Ray's)."""

    def __init__(self, value):
        self.value = value


class _FakeRay(types.ModuleType):
    """Just enough of Ray for ``solvers.sweep._run_ray``: a running session of ``cpus`` CPUs that runs each task when
    it is submitted."""

    def __init__(self, cpus: float):
        super().__init__("ray")
        self.cpus = cpus

    def is_initialized(self):
        return True  # start_ray then uses the session as it is

    def cluster_resources(self):
        return {"CPU": self.cpus}

    def remote(self, **_options):
        return lambda fn: types.SimpleNamespace(remote=lambda *args: _Ref(fn(*args)))

    def wait(self, refs, num_returns=1):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref.value

    def shutdown(self):
        raise AssertionError("a session this run did not start is left running")


@pytest.mark.parametrize("jobs, cpus, shown", [(1, 3.0, 3), (2, 8.0, 5)])
def test_ray_prints_the_solves_it_runs_at_once(tmp_path, monkeypatch, capsys, jobs, cpus, shown):
    """--ray without --jobs used every CPU of Ray while the header said "1 job(s)": it now says Ray's CPUs, at most
    one per scenario (5 in the paper suite)."""
    monkeypatch.setitem(sys.modules, "ray", _FakeRay(cpus))
    monkeypatch.setenv("UAV_SECURE_ENV_CACHE", str(tmp_path / "cache"))
    argv = ["suite", "paper", "--out", str(tmp_path / "out"), "--ray"] + (["--jobs", str(jobs)] if jobs > 1 else [])
    code, out = _solvers(argv, capsys)
    assert code == 0, out
    assert f"backend ray, {shown} solve(s) at once" in out.splitlines()[0], out
    assert json.loads((tmp_path / "out" / "index.json").read_text())["workers"] == shown


# --------------------------------------------------------------------------- the horizon: Gymnasium, SB3, gymnax

def _wrappers(env) -> list[str]:
    names = []
    while isinstance(env, gym.Wrapper):
        names.append(type(env).__name__)
        env = env.env
    return names


def test_the_registered_spec_has_no_time_limit():
    """The episode is the scenario's N slots, which the environment ends itself: no fixed max_episode_steps (it
    was 100,000 while an episode is 40 slots), no TimeLimit, in the single and the vector environment."""
    env = gym.make("DualUAVSecure-v0")
    assert env.spec.max_episode_steps is None
    assert "TimeLimit" not in _wrappers(env)
    assert env.unwrapped.scenario.n_slots == 40
    envs = gym.make_vec("DualUAVSecure-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert envs.unwrapped.max_episode_steps is None
    limited = gym.make("DualUAVSecure-v0", max_episode_steps=5)  # a limit of one's own still cuts episodes
    limited.reset(seed=0)
    ends = [limited.step(limited.action_space.sample())[2:4] for _ in range(5)]
    assert ends[-1] == (False, True) and all(end == (False, False) for end in ends[:-1])


def _episode_ends(env, seed: int = 0) -> list[tuple[bool, bool]]:
    """(terminated, truncated) of every step of one episode with random actions, reset to its end."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    ends = []
    while not ends or not any(ends[-1]):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        ends.append((terminated, truncated))
    return ends


@pytest.mark.parametrize("duration_s", [16.0, 57.0])
def test_an_episode_of_any_n_ends_terminated_never_truncated(small, duration_s):
    scenario = small.replace(duration_s=duration_s)
    env = gym.make("DualUAVSecure-v0", scenario=scenario)
    ends = _episode_ends(env)
    assert len(ends) == scenario.n_slots == int(duration_s)
    assert ends[-1] == (True, False) and all(end == (False, False) for end in ends[:-1])


def test_the_longest_allowed_episode_ends_terminated_not_truncated():
    """N = MAX_SLOTS: the old registered TimeLimit (100,000 steps) also flagged its last step truncated."""
    scenario = Scenario.paper_default().replace(duration_s=float(MAX_SLOTS))
    env = gym.make("DualUAVSecure-v0", scenario=scenario, disable_env_checker=True)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(MAX_SLOTS - 1):
        _, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
    assert env.step(action)[2:4] == (True, False)


class _Rollouts(BaseCallback):
    """Records, per vector step, SB3's dones, its ``TimeLimit.truncated`` flags and the rewards as the environment gave
    them, and checks at each rollout's end that the buffer holds those rewards (no value bootstrapped into them)."""

    def __init__(self):
        super().__init__()
        self.dones, self.cut, self.rewards, self.as_given = [], [], [], []

    def _on_step(self) -> bool:
        self.dones.append(self.locals["dones"].copy())
        self.cut.append([info.get("TimeLimit.truncated", False) for info in self.locals["infos"]])
        self.rewards.append(self.locals["rewards"].copy())  # before SB3 adds gamma * V(s') for a truncation
        return True

    def _on_rollout_end(self) -> None:
        got = self.model.rollout_buffer.rewards
        self.as_given.append(np.array_equal(got, np.asarray(self.rewards[-self.model.n_steps:], dtype=got.dtype)))


def _rollouts(venv, steps: int = 2 * 12 * 4) -> _Rollouts:
    """PPO on ``venv`` (2 environments, rollouts of 12 steps) for ``steps`` steps, with :class:`_Rollouts` watching."""
    model = PPO("MlpPolicy", venv, n_steps=12, batch_size=24, n_epochs=1, seed=0, device="cpu", verbose=0)
    rollouts = _Rollouts()
    model.learn(total_timesteps=steps, callback=rollouts)
    return rollouts


@pytest.mark.parametrize("vectorization", ["dummy", "native"])
def test_sb3_sees_every_episode_end_as_terminal(small, vectorization):
    """SB3's check_env passes, and a PPO rollout (rollouts of 12 steps cut the 16-slot episodes) ends every episode
    after N steps with ``TimeLimit.truncated`` False: nothing is bootstrapped at the mission's end."""
    check_env(DualUAVSecureEnv(scenario=small), warn=True)
    check_env(gym.make("DualUAVSecure-v0", scenario=small), warn=True)
    rollouts = _rollouts(make_vec_env(small, 2, seed=0, vectorization=vectorization))  # 48 steps per environment
    dones = np.asarray(rollouts.dones)
    assert dones.shape == (48, 2) and rollouts.as_given == [True] * 4
    for i in range(2):
        assert np.flatnonzero(dones[:, i]).tolist() == [15, 31, 47]
    assert not np.asarray(rollouts.cut).any()


def test_a_time_limit_of_ones_own_is_bootstrapped_by_sb3(small):
    """The control of the test above: episodes cut at 10 of 16 slots are ``TimeLimit.truncated`` and SB3 adds the
    value of their last observation to the reward (the rollouts' rewards are no longer the environment's)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(gym.make("DualUAVSecure-v0", scenario=small, max_episode_steps=10))] * 2)
    rollouts = _rollouts(venv)
    cut = np.asarray(rollouts.cut)
    assert np.flatnonzero(cut[:, 0]).tolist() == [9, 19, 29, 39] and not all(rollouts.as_given)


def test_the_jax_env_ends_terminated_and_truncates_only_a_shorter_limit(small):
    """gymnax's step: the last of N slots is terminated and not truncated (gymnax's default time test flagged both);
    a shorter max_steps_in_episode truncates the episodes it cuts, and max_steps_in_episode is N by default."""
    jax = pytest.importorskip("jax")
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    env = DualUAVSecureJaxEnv(small)
    params = env.default_params
    assert params.max_steps_in_episode == small.n_slots == 16
    action = np.zeros(env.action_space(params).shape, dtype=np.float32)

    def ends(p, steps):
        @jax.jit
        def play(key):
            _, state = env.reset(key, p)

            def one(state, key):
                _, state, _, terminated, truncated, _ = env.step(key, state, action, p)
                return state, (terminated, truncated)

            return jax.lax.scan(one, state, jax.random.split(key, steps))[1]

        terminated, truncated = play(jax.random.key(0))
        return np.asarray(terminated), np.asarray(truncated)

    terminated, truncated = ends(params, 2 * 16)
    assert np.flatnonzero(terminated).tolist() == [15, 31] and not truncated.any()
    terminated, truncated = ends(params.replace(max_steps_in_episode=5), 10)
    assert not terminated.any() and np.flatnonzero(truncated).tolist() == [4, 9]


# --------------------------------------------------------------------------- TensorBoard: eval/feasible

class _Values(KVWriter):
    """An SB3 logger output that keeps every dump's values."""

    def __init__(self):
        self.dumps: list[dict] = []

    def write(self, key_values, key_excluded, step=0):
        self.dumps.append(dict(key_values))

    def close(self):
        pass


@pytest.mark.parametrize("suite", [False, True])
def test_eval_feasible_is_logged_beside_the_other_eval_scalars(small, tmp_path, suite):
    settings = train.run_settings(train.parse_args(["--quick"]))
    venv = make_vec_env(small, 2, seed=0, vectorization="dummy")
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu", verbose=0)
    values = _Values()
    model.set_logger(Logger(folder=None, output_formats=[values]))
    if suite:
        scenarios = {"a": small, "b": small.replace(gamma_db=-95.0)}
        callback = SuiteEvalCallback(small, scenarios, {"a": 1.0, "b": 1.0}, 32, tmp_path / "run", settings)
    else:
        callback = BCDEvalCallback(small, 1.0, 32, tmp_path / "run", settings)
    model.learn(total_timesteps=3 * 32, callback=callback)
    graded = [d for d in values.dumps if "eval/feasible" in d]
    assert len(graded) >= 2
    curve = (tmp_path / "run" / "learning_curve.csv").read_text().splitlines()
    header, rows = curve[0].split(","), [line.split(",") for line in curve[1:]]
    assert len(rows) == len(graded)
    for dump, row in zip(graded, rows):
        if suite:
            assert dump["eval/feasible"] == dump["eval/feasible_fraction"] == float(row[header.index("feasible_fraction")])
            assert {"eval/score", "eval/mean_ratio_all"} <= set(dump)
        else:
            assert dump["eval/feasible"] == (1.0 if row[header.index("feasible")] == "True" else 0.0)
            assert {"eval/asse", "eval/ratio_to_bcd", "eval/return"} <= set(dump)


# --------------------------------------------------------------------------- the progress bar's total

@pytest.mark.parametrize("resumed", [False, True])
def test_the_progress_bar_ends_at_its_total_the_steps_trained(small, resumed):
    """SB3's bar counted total_timesteps and ended past it (2,001,920 / 2,000,000); train.py's bar's total is the
    steps learn takes, whole rollouts, and the bar ends exactly there, for a resumed run too."""
    venv = make_vec_env(small, 2, seed=0, vectorization="dummy")
    model = PPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0, device="cpu", verbose=0)
    assert train.steps_trained(model, 2_000_000) == 2_000_000  # 50,000 rollouts of 40
    assert train.steps_trained(model, 50) == 80 and train.steps_trained(model, 0) == 0
    big = PPO("MlpPolicy", make_vec_env(small, 64, seed=0, vectorization="native"), n_steps=40, device="cpu")
    assert train.steps_trained(big, 2_000_000) == 2_001_920  # the default run: 782 rollouts of 64 x 40
    start = 0
    if resumed:
        model.learn(total_timesteps=40)
        start = model.num_timesteps
    bar = train.WholeRolloutsProgressBar()
    model.learn(total_timesteps=50, callback=bar, reset_num_timesteps=not resumed)
    assert model.num_timesteps - start == 80
    assert bar.pbar.total == bar.pbar.n == 80


def test_the_progress_bar_of_sac_counts_whole_vector_steps(small):
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", make_vec_env(small, 3, seed=0, vectorization="dummy"), train_freq=2, learning_starts=0,
                batch_size=8, buffer_size=200, device="cpu", seed=0)
    assert train.steps_trained(model, 13) == 18  # three vector steps of 2 x 3
    bar = train.WholeRolloutsProgressBar()
    model.learn(total_timesteps=13, callback=bar)
    assert model.num_timesteps == bar.pbar.total == bar.pbar.n == 18


# --------------------------------------------------------------------------- train.py --help: the generalist's recipe

def test_the_help_names_the_generalists_recipe():
    """train.py's docstring (its --help) gives the command that trained models/ppo-general: each flag it names is a
    setting of the shipped seed0, and every setting of seed0 that differs from the defaults is named."""
    doc = train.__doc__
    start = doc.index("python train.py --randomize --env.enforce-budgets")
    command = doc[start:doc.index("#", start)].replace("\\\n", " ").split()[2:]
    args, given = train.parse(command)
    shipped = json.loads((Path(train.__file__).parent / "models/ppo-general/seed0/settings.json").read_text())
    ours = json.loads(json.dumps(train.run_settings(args)))  # (tuples as the file's lists)
    defaults = json.loads(json.dumps(train.run_settings(train.parse_args([]))))
    for section in ("config", "env_config"):  # fields added since seed0 was trained are at their defaults
        assert {k: ours[section][k] for k in shipped[section]} == shipped[section], section
        assert all(ours[section][k] == defaults[section][k] for k in set(ours[section]) - set(shipped[section]))
    assert args.total_timesteps == shipped["total_timesteps"] and args.randomize == shipped["randomize"]
    defaults = train.run_settings(train.parse_args([]))
    differs = {f"env.{k}" for k, v in shipped["env_config"].items() if defaults["env_config"][k] != v}
    differs |= {f"ppo.{k}" for k, v in shipped["config"].items() if json.loads(json.dumps(defaults["config"][k])) != v}
    assert differs <= given
