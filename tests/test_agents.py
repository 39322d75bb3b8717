"""Agents: save/load round trip, resume, learning on a small scenario, and train.py's run folder."""

import json
import signal

import numpy as np
import pytest

from agents import TrainedAgent, make_vec_env, play, save_agent
from agents.config import PPOConfig


@pytest.fixture(scope="module")
def run(small, tmp_path_factory):
    """One short PPO run through train.py on the small scenario (BCD solved with few iterations)."""
    import train

    folder = tmp_path_factory.mktemp("run")
    scen = folder / "scenario.json"
    small.save(scen)
    code = train.main(["--scenario", str(scen), "--out", str(folder), "--total-timesteps", "24000", "--n-envs", "4",
                       "--eval-freq", "6000", "--checkpoint-freq", "6000", "--seed", "3"])
    assert code == 0
    return folder, scen


class RandomPolicy:
    def __init__(self, space, seed):
        self.space = space
        self.space.seed(seed)

    def predict(self, obs, deterministic=True):
        return self.space.sample(), None


def test_run_folder_and_report(run):
    folder, _ = run
    for sub in ("best", "final", "checkpoints/latest"):
        for name in ("model.zip", "normalization.json", "vecnormalize.pkl", "scenario.json", "settings.json"):
            assert (folder / sub / name).is_file(), (sub, name)
    text = (folder / "report.md").read_text()
    assert "| bcd |" in text and "| best |" in text and "% of BCD" in text
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["policies"]["bcd"]["ratio_to_bcd"] == pytest.approx(1.0)
    # the end of training grades with evaluate.py's writer: its report and metrics are the summary's source
    metrics = json.loads((folder / "eval" / "metrics.json").read_text())["scenario"]["policies"]
    for name in ("best", "final", "bcd"):
        assert summary["policies"][name]["asse"] == metrics[name]["asse"]
        assert summary["policies"][name]["feasible"] == metrics[name]["feasible"]
    assert "## Provenance" in (folder / "eval" / "report.md").read_text()
    curve = (folder / "learning_curve.csv").read_text().splitlines()
    assert curve[0].startswith("timesteps,") and len(curve) >= 4


def test_trained_policy_beats_random(run, small):
    folder, _ = run
    agent = TrainedAgent.load(folder / "best")
    trained = play(agent, small).episode_return
    env_space = make_vec_env(small, 1, 0, normalize=False).action_space
    random_returns = [play(RandomPolicy(env_space, seed), small).episode_return for seed in range(5)]
    assert trained > np.mean(random_returns) + 1.0, (trained, random_returns)


def test_save_load_round_trip_gives_identical_actions(run, small, tmp_path):
    folder, _ = run
    agent = TrainedAgent.load(folder / "final")
    venv = make_vec_env(small, 1, 0)
    copy = save_agent(tmp_path / "copy", agent.model, None, small, agent.settings)
    again = TrainedAgent.load(copy)
    again._norm = agent._norm  # the copy was saved without statistics: compare the networks alone
    obs = np.random.default_rng(0).normal(size=(20, venv.observation_space.shape[0])).astype(np.float32)
    for o in obs:
        a1, _ = agent.predict(o)
        a2, _ = again.predict(o)
        assert np.array_equal(a1, a2)


def test_resume_continues_the_step_count(run, tmp_path):
    import train

    folder, scen = run
    latest = folder / "checkpoints" / "latest"
    before = json.loads((latest / "settings.json").read_text())["num_timesteps"]
    out = tmp_path / "resumed"  # a run of its own (never inside the other run's folder)
    code = train.main(["--scenario", str(scen), "--out", str(out), "--resume", str(latest), "--n-envs", "4",
                       "--total-timesteps", str(before + 4000), "--eval-freq", "100000", "--seed", "3"])
    assert code == 0
    after = json.loads((out / "final" / "settings.json").read_text())["num_timesteps"]
    assert before < after < before + 4000 + PPOConfig().rollout_size  # PPO stops at the end of a rollout


@pytest.mark.parametrize("n_envs", [1, 3, 8, 64, 100, 5000])
def test_ppo_updates_on_the_same_rollout_size_for_any_number_of_envs(n_envs):
    cfg = PPOConfig()
    kw = cfg.sb3_kwargs(n_envs)
    rollout = kw["n_steps"] * n_envs
    assert kw["n_steps"] >= 1 and cfg.rollout_size - n_envs < rollout <= max(cfg.rollout_size, n_envs)
    assert kw["batch_size"] == min(cfg.batch_size, rollout)
    assert "rollout_size" not in kw and kw["policy_kwargs"] == {"net_arch": [64, 64], "log_std_init": -1.0,
                                                                 "optimizer_kwargs": {"fused": True}}
    assert PPOConfig().sb3_kwargs(64)["n_steps"] == 40  # the default: one 40-slot episode per environment


def test_anneal_lr_decays_the_step_size_linearly_to_zero_over_the_run(small):
    """``PPOConfig.anneal_lr``: SB3's optimiser steps at ``learning_rate * progress_remaining`` (zero at the end of
    the learn call); off by default, which keeps the step size constant."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    assert PPOConfig().sb3_kwargs(4)["learning_rate"] == 3e-4
    cfg = PPOConfig(anneal_lr=True, rollout_size=64, batch_size=32, n_epochs=1)
    model = PPO("MlpPolicy", gym.make("DualUAVSecure-v0", scenario=small), verbose=0, **cfg.sb3_kwargs(1))
    assert [model.lr_schedule(p) for p in (1.0, 0.25, 0.0)] == [3e-4, pytest.approx(7.5e-5, rel=1e-12), 0.0]
    from stable_baselines3.common.callbacks import BaseCallback

    class StepSizes(BaseCallback):
        def __init__(self):
            super().__init__()
            self.seen = []

        def _on_rollout_start(self) -> None:
            self.seen.append(self.model.policy.optimizer.param_groups[0]["lr"])

        def _on_step(self) -> bool:
            return True

    seen = StepSizes()
    model.learn(192, callback=seen)  # three rollouts of 64 steps, each followed by an update
    steps = seen.seen + [model.policy.optimizer.param_groups[0]["lr"]]
    assert steps == pytest.approx([3e-4, 2e-4, 1e-4, 0.0], rel=1e-9, abs=1e-15)
    with pytest.raises(ValueError, match="ppo.anneal_lr: must be true or false"):
        PPOConfig(anneal_lr=1)


def test_bad_flags_are_one_line_errors(tmp_path):
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "train.py", "--algo", "dqn"], capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.strip().startswith("error: invalid choice 'dqn' for argument '--algo'")
    res = subprocess.run([sys.executable, "train.py", "--resume", str(tmp_path / "none"), "--quick"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "no model.zip" in res.stderr and "Traceback" not in res.stderr


def test_evaluate_report_has_every_section(run, tmp_path):
    import subprocess
    import sys

    folder, scen = run
    out = tmp_path / "report"
    res = subprocess.run([sys.executable, "evaluate.py", str(folder / "best"), "bcd", "heuristic", "random",
                          "--scenario", str(scen), "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    metrics = json.loads((out / "metrics.json").read_text())[scen.stem]
    names = set(metrics["policies"])
    assert len(names) == 4 and {"bcd", "heuristic", "random"} <= names
    for m in metrics["policies"].values():
        for key in ("asse", "asse_exact", "ratio_to_bcd", "ratio_to_bcd_exact", "violations", "worst_violation",
                    "energy", "gd_sse", "decision_s"):
            assert key in m
    assert metrics["policies"]["bcd"]["ratio_to_bcd"] == pytest.approx(1.0)
    text = (out / "report.md").read_text()
    for heading in ("% of BCD", "exact-SE ASSE", "per-GD SSE", "worst violation", "average propulsion power / budget",
                    "decision time", "## Policies", "## Provenance"):
        assert heading in text
    for png in (f"{scen.stem}_trajectories.png", f"{scen.stem}_time_series.png"):
        assert (out / png).stat().st_size > 10_000
    assert list(out.glob("learning_curve_*.png"))
    # every episode is a plan that evaluate.py score re-scores to the same ASSE
    for plan in (out / "plans" / scen.stem).glob("*.json"):
        scored = subprocess.run([sys.executable, "evaluate.py", "score", "--plan", str(plan), "--scenario", str(scen)],
                                capture_output=True, text=True, check=True)
        name = next(n for n in names if n.replace(":", "_") == plan.stem)
        assert json.loads(scored.stdout)["asse"] == pytest.approx(metrics["policies"][name]["asse"], rel=1e-12)
    res = subprocess.run([sys.executable, "evaluate.py", "nonsense"], capture_output=True, text=True)
    assert res.returncode == 2 and "not a folder" in res.stderr


#: Relative tolerance of a replayed return against the one recorded in the agent folder. The policy's forward
#: pass goes through torch's CPU kernels, which round differently on other instruction sets (a machine with
#: another CPU replays the shipped PPO agent 5.7e-9 away from the recorded return), so the recorded value is
#: only a cross-machine reference to about 1e-6; bit-exact replay is a same-machine, same-build property.
REPLAY_REL = 1e-6
#: The floor of the shipped PPO agent's ratio to BCD: below the lowest seed of the README's seed table
#: (``models/ppo/seed_table.md``: 73.0 % to 96.4 % over seeds 0-7 on an Intel Xeon), with room for
#: rounding across machines.
PPO_FLOOR = 0.70


def _replay_shipped(name: str, scenario):
    from pathlib import Path

    agent = TrainedAgent.load(Path(__file__).parents[1] / "models" / name)
    assert agent.settings["algo"] == name and agent.scenario == scenario
    return agent, play(agent, scenario)


def test_shipped_ppo_agent_replays_its_evaluation_above_the_seed_floor(scenario):
    """models/ppo, the best/ of `python train.py` (defaults, seed 0; seed 0 of the README's seed table).

    The replay matches the evaluation that chose it as best/ to REPLAY_REL (not bit for bit: another CPU
    rounds torch's kernels differently), meets every constraint with no penalty paid, and keeps PPO_FLOOR of
    BCD, a floor every seed of the table clears. The constraints it meets exactly (speed, altitude, end
    points, average powers) are met by the environment's projection of the action, not by a margin that
    rounding could cross; its propulsion budgets and interference keep slack above 1e-3 relative.
    """
    from solvers import solve

    agent, episode = _replay_shipped("ppo", scenario)
    assert episode.score.feasible, episode.score.violations
    assert agent.settings["best_eval"]["feasible"]
    assert episode.episode_return == pytest.approx(agent.settings["best_eval"]["return"], rel=REPLAY_REL)
    assert episode.episode_return == pytest.approx(episode.score.asse, rel=1e-12)  # no penalty paid
    assert episode.score.asse >= PPO_FLOOR * solve(scenario).asse


def test_shipped_sac_agent_replays_its_recorded_evaluation(scenario):
    """models/sac, the best/ of `python train.py --algo sac` (resumed to 600k steps), graded deterministically.

    It reaches 83.8 % of BCD (see README); this checks that the shipped folder reproduces the evaluation
    that chose it as best/ to REPLAY_REL, meets every constraint and keeps 80 % of BCD.
    """
    from solvers import solve

    agent, episode = _replay_shipped("sac", scenario)
    assert episode.episode_return == pytest.approx(agent.settings["best_eval"]["return"], rel=REPLAY_REL)
    assert episode.score.feasible and agent.settings["best_eval"]["feasible"], episode.score.violations
    assert episode.score.asse >= 0.8 * solve(scenario).asse


def test_a_first_signal_stops_training_at_the_next_step_and_a_second_one_at_once():
    """The first SIGINT/SIGTERM is recorded (no exception inside a library's lock); a second one raises."""
    from agents import training

    stop = training._StopOnSignal()
    training._received.clear()
    assert stop._on_step()
    training._interrupt(signal.SIGTERM, None)
    assert not stop._on_step() and training._received == [signal.SIGTERM]
    with pytest.raises(KeyboardInterrupt):
        training._interrupt(signal.SIGINT, None)
    training._received.clear()


def test_killed_training_resumes_to_the_same_final_step_count(small, tmp_path):
    """SIGINT and SIGTERM mid-run: a loadable checkpoint, then --resume alone reaches the requested total.

    Both runs go in parallel to keep the test short; PPO updates every ``rollout_size`` (2,560) steps,
    so the total is five updates and the signal arrives after the first checkpoint.
    """
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    scen = tmp_path / "small.json"
    small.save(scen)
    rollout = PPOConfig().rollout_size  # PPO's steps per update: checkpoints fall on its multiples
    total = 5 * rollout
    runs = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        out = tmp_path / sig.name
        cmd = [sys.executable, "train.py", "--scenario", str(scen), "--out", str(out), "--n-envs", "8",
               "--total-timesteps", str(total), "--checkpoint-freq", str(rollout), "--eval-freq", "1000000",
               "--seed", "4"]
        runs[sig] = (out, subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                           text=True))
    deadline = time.monotonic() + 180
    pending = dict(runs)
    while pending and time.monotonic() < deadline:
        for sig, (out, proc) in list(pending.items()):
            if (out / "checkpoints" / "latest" / "settings.json").is_file():
                assert proc.poll() is None, "the run ended before it could be interrupted: raise `total`"
                proc.send_signal(sig)
                del pending[sig]
        time.sleep(0.05)
    assert not pending, "no checkpoint appeared"
    for sig, (out, proc) in runs.items():
        try:
            log, _ = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:  # train.py dumps every thread's stack on SIGUSR1: show where it hangs
            proc.send_signal(signal.SIGUSR1)
            time.sleep(5)
            proc.kill()
            raise AssertionError(f"{sig.name}: no exit 120 s after the signal:\n{proc.communicate()[0][-8000:]}")
        assert proc.returncode == 128 + sig, log
        assert "Traceback" not in log and "--resume" in log, log
        latest = out / "checkpoints" / "latest"
        agent = TrainedAgent.load(latest)
        steps = json.loads((latest / "settings.json").read_text())["num_timesteps"]
        assert 0 < steps < total and steps % rollout == 0 and agent.model.num_timesteps == steps
        assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["latest"]  # no partial save left
    resumed = {sig: subprocess.Popen([sys.executable, "train.py", "--resume", str(out / "checkpoints" / "latest")],
                                     cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
               for sig, (out, _) in runs.items()}
    for sig, proc in resumed.items():
        log, _ = proc.communicate(timeout=300)
        assert proc.returncode == 0, log
        out = runs[sig][0]
        steps = [int(line.split(",")[0]) for line in (out / "learning_curve.csv").read_text().splitlines()[1:]]
        assert steps == sorted(set(steps)), steps  # one row per step: the unsaved steps' rows were dropped
        for sub in ("final", "checkpoints/latest"):  # the same folder: --resume carries on the run's settings
            assert json.loads((out / sub / "settings.json").read_text())["num_timesteps"] == total
            assert TrainedAgent.load(out / sub).model.num_timesteps == total
        assert (out / "report.md").is_file()


def test_sac_trains_saves_and_reloads(small, tmp_path):
    """train.py --algo sac end to end: gradient steps happen (past learning_starts) and best/ reloads."""
    import train

    scen = tmp_path / "scenario.json"
    small.save(scen)
    code = train.main(["--algo", "sac", "--scenario", str(scen), "--out", str(tmp_path / "run"),
                       "--total-timesteps", "2400", "--n-envs", "2", "--eval-freq", "1200",
                       "--checkpoint-freq", "1200", "--seed", "1"])
    assert code == 0
    agent = TrainedAgent.load(tmp_path / "run" / "final", trust_pickle=True)  # the SB3 model, its counters
    assert agent.settings["algo"] == "sac" and agent.model.num_timesteps == 2400
    assert agent.model._n_updates > 0  # SAC updated its networks after learning_starts
    obs = np.zeros(agent.model.observation_space.shape, dtype=np.float32)
    assert np.array_equal(agent.predict(obs)[0], agent.predict(obs)[0])
    assert TrainedAgent.load(tmp_path / "run" / "best").settings["algo"] == "sac"


def test_randomized_training_is_graded_and_selected_on_the_val_suite(tmp_path):
    """train.py --randomize: a learning curve over the val suite, best/ ranked by feasible count, a suite
    report, and --resume keeps the mode; --randomize refuses another base scenario."""
    import subprocess
    import sys

    out = tmp_path / "general"
    cmd = [sys.executable, "train.py", "--randomize", "--total-timesteps", "2560", "--n-envs", "16",
           "--eval-freq", "1280", "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    header = (out / "learning_curve.csv").read_text().splitlines()[0].split(",")
    assert {"feasible_fraction", "score", "mean_ratio_all"} <= set(header)
    best = json.loads((out / "best" / "settings.json").read_text())
    assert best["randomize"] and best["best_eval"]["suite_size"] == 16
    summary = json.loads((out / "summary.json").read_text())
    assert summary["suite"] == "val" and len(summary["policies"]["best"]["ratios"]) == 16
    assert "graded on suite val" in (out / "report.md").read_text()
    res = subprocess.run([sys.executable, "train.py", "--resume", str(out / "checkpoints" / "latest"),
                          "--total-timesteps", "5120"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "summary.json").read_text())["args"]["randomize"] is True
    scen = tmp_path / "other.json"
    TrainedAgent.load(out / "best").scenario.replace(r_e_m=5.0).save(scen)
    res = subprocess.run([sys.executable, "train.py", "--randomize", "--scenario", str(scen), "--quick"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.strip().startswith("error: --randomize")


#: The floor of the shipped generalist's mean ratio to BCD on the first 16 ``test`` scenarios: below each of
#: the README's five seeds on them (93.8-94.4 %) and the ensemble (94.7 %), with room for rounding across machines.
GENERAL_FLOOR = 0.92


def test_shipped_generalist_replays_its_val_grade_and_holds_on_held_out_scenarios():
    """models/ppo-general: the ensemble of the best/ of five seeds of `python train.py --randomize
    --env.enforce-budgets --env.gd-order x --env.residual-to tour-climb --env.distance-penalty 100 --ppo.anneal-lr
    --total-timesteps 4000000`, each a correction to the climbing tour heuristic.

    Its member seed0 plays in the configuration it was trained in (settings.env_config) and its grade on the 16 val
    scenarios replays the evaluation that chose it as best/ to REPLAY_REL; on the first 16 held-out test scenarios
    every plan of the ensemble is feasible and 15 of seed0's (its plan for test_011 passes J 12.2 m away, D_min
    15 m), and each one's mean ratio to BCD is at least GENERAL_FLOOR and above the climbing heuristic's.
    """
    from pathlib import Path

    from agents.evaluation import grade_on_suite
    from solvers import solve
    from uav_secure_env import score_plan
    from uav_secure_env.policies import tour_plan
    from uav_secure_env.suites import load_suite

    from agents import load_agent

    agent = TrainedAgent.load(Path(__file__).parents[1] / "models" / "ppo-general" / "seed0")
    config = agent.env_config
    assert (config.enforce_budgets, config.gd_order, config.residual_to) == (True, "x", "tour-climb")
    val = load_suite("val")
    grade = grade_on_suite(agent, val.scenarios, {k: solve(s).asse for k, s in val.scenarios.items()})
    best = agent.settings["best_eval"]
    assert grade.n_feasible == best["suite_feasible"] == len(val.scenarios)
    assert grade.score == pytest.approx(best["score"], rel=REPLAY_REL)
    test = dict(list(load_suite("test").scenarios.items())[:16])
    bcd = {k: solve(s).asse for k, s in test.items()}
    climb = np.mean([score_plan(s, tour_plan(s, climb=True)).asse / bcd[k] for k, s in test.items()])
    for policy, feasible in ((agent, 15), (load_agent(Path(__file__).parents[1] / "models" / "ppo-general"), 16)):
        held_out = grade_on_suite(policy, test, bcd)
        assert held_out.n_feasible >= feasible, held_out.feasible
        assert held_out.mean_graded >= GENERAL_FLOOR
        assert held_out.mean_graded > climb
