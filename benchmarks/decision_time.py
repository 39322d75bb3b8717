"""Decision time of a trained agent per episode next to BCD's solve time on the same scenarios (issue #13).

Run: ``python benchmarks/decision_time.py [--agent models/ppo] [--suite test] [--n 16] [--repeats 3] [--bcd N]``.

Issue #13 asks a generalist agent to decide an episode at least 1,000 times faster than BCD solves the
scenario. For the first ``--n`` scenarios of ``--suite`` (K = 4 for ``test``, the observation size the agent was
trained for), each episode of the agent is timed (``time.perf_counter``, after a warm-up episode; ``--repeats``
times per scenario, the paths interleaved so they see the same machine load):

* (a) SB3's predict calls only: ``model.predict(agent.normalize(obs), deterministic=True)`` for the 40
  observations of the episode, each call timed as ``agents.evaluation.play`` times ``predict``
  (``TrainedAgent.predict`` until the fast path);
* (b) the fast path's calls only: ``TrainedAgent.predict`` (``agents.fast_policy.FastPolicy``, torch backend,
  TrainedAgent's default; bit for bit SB3's actions), and (b') the same with the numpy backend;
* (c) the whole episode with the fast path: ``env.reset`` + 40 ``env.step`` + the 40 ``predict`` calls (the
  environment made beforehand), and (c') the same with SB3's predict;
* (h) for an agent trained with ``residual_to`` (a correction to a heuristic), building the heuristic's plan
  (``uav_secure_env.core.residual_base``), which the environment does once per scenario at its first reset
  (so (c) after the warm-up leaves it out), and (c+h), the whole decision for a scenario never seen;
* (n) a scenario the environment has not seen, end to end: ``env.reset(options={"scenario": s})`` with a fresh copy
  of the scenario (its constants, E's channel table and, with ``residual_to``, the heuristic's plan are built at
  that reset), the 40 steps and the decisions; (n') the same with the numpy backend;
* for an ensemble (``models/ppo-general``, :mod:`agents.ensemble`), (a) averages the members' SB3 actions, (b) is
  the ensemble's batched forward pass (torch) and (b') the same through numpy (``EnsembleAgent(backend="numpy")``);
* ``play()``: ``agents.evaluation.play``'s ``decision_s`` (its time inside ``predict``) and its own wall time
  (making the environment and scoring the plan included), with the fast path.

BCD (``solvers.solve`` with the default settings and ``use_cache=False``: no cache, no shipped result) solves the
first ``--bcd`` (default: all) of those scenarios in this run, each right after its episodes (the same machine
load); each path's median per-episode time is set against BCD's median solve time. The printed machine line names
the CPU and the load average: the machine may be shared, and every figure of one run is measured under the same
load.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread, before numpy loads
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import stable_baselines3  # noqa: E402
import torch  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import uav_secure_env  # noqa: E402,F401
from agents import TrainedAgent, play  # noqa: E402
from agents.ensemble import EnsembleAgent, load_agent  # noqa: E402
from machine import describe  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env import Scenario, core  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def timed_calls(predict, observations) -> float:
    """Seconds inside ``predict`` over ``observations``, each call timed as ``play`` times it."""
    total = 0.0
    for obs in observations:
        start = time.perf_counter()
        predict(obs)
        total += time.perf_counter() - start
    return total


def rollout(env, predict, options=None) -> tuple[float, list]:
    """Wall seconds of reset (with ``options``) + one episode (predict and step), and the observations it was played
    on."""
    observations = []
    start = time.perf_counter()
    obs, _ = env.reset(seed=0, options=options)
    done = False
    while not done:
        observations.append(obs)
        action = predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    return time.perf_counter() - start, observations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", default=str(ROOT / "models" / "ppo"), help="agent folder (default: models/ppo)")
    parser.add_argument("--suite", default="test", help="suite of scenarios (default: test)")
    parser.add_argument("--n", type=int, default=16, help="first N scenarios of the suite (default: 16)")
    parser.add_argument("--repeats", type=int, default=3, help="timed episodes per scenario and path (default: 3)")
    parser.add_argument("--bcd", type=int, default=None,
                        help="BCD solves, on the first scenarios (default: all --n, each scenario's episodes' own)")
    args = parser.parse_args()
    args.bcd = args.n if args.bcd is None else args.bcd
    if min(args.n, args.repeats, args.bcd) < 1:
        parser.error("--n, --repeats and --bcd must be at least 1")
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    print(describe(np, torch, stable_baselines3, gym) + f", torch threads {torch.get_num_threads()}")

    agent = load_agent(args.agent)
    if isinstance(agent, EnsembleAgent):  # (a): the members' SB3 actions, averaged; (b') the numpy backend
        members = agent.members
        numpy_agent = EnsembleAgent(members, agent.folder, backend="numpy")
        paths = {
            "sb3": lambda obs: np.mean([m.model.predict(m.normalize(obs), deterministic=True)[0] for m in members],
                                       axis=0),
            "fast": lambda obs: agent.predict(obs)[0],
            "numpy": lambda obs: numpy_agent.predict(obs)[0],
        }
        fast_path = f"an ensemble of {len(members)}, batched torch"
    else:
        numpy_agent = TrainedAgent.load(args.agent)
        numpy_agent.fast_backend = "numpy"
        model, normalize = agent.model, agent.normalize
        paths = {
            "sb3": lambda obs: model.predict(normalize(obs), deterministic=True)[0],
            "fast": lambda obs: agent.predict(obs)[0],
            "numpy": lambda obs: numpy_agent.predict(obs)[0],
        }
        fast_path = str(agent._fast_policy())
    suite = load_suite(args.suite)
    entries = suite.entries[:args.n]
    print(f"agent {args.agent} ({agent.settings['algo']}, {fast_path}); suite {suite.name}: first "
          f"{len(entries)} scenarios (K = {sorted({e.scenario.n_gds for e in entries})}), {args.repeats} timed "
          "episode(s) each per path, after a warm-up episode")

    from solvers import SolverSettings, solve

    times: dict[str, list[float]] = {k: [] for k in ("a", "b", "b'", "c", "c'", "h", "c+h", "n", "n'",
                                                     "play_decision", "play_wall")}
    config = agent.env_config
    residual = config is not None and config.residual_to != "none"
    steps, bcd = [], []
    for i, entry in enumerate(entries):
        env = gym.make("DualUAVSecure-v0", scenario=entry.scenario, config=agent.env_config)
        if i == 0:  # warm-up: every path once
            for predict in paths.values():
                rollout(env, predict)
            play(agent, entry.scenario)
        for _ in range(args.repeats):
            wall, observations = rollout(env, paths["fast"])
            times["c"].append(wall)
            times["c'"].append(rollout(env, paths["sb3"])[0])
            times["a"].append(timed_calls(paths["sb3"], observations))
            times["b"].append(timed_calls(paths["fast"], observations))
            times["b'"].append(timed_calls(paths["numpy"], observations))
            if residual:
                start = time.perf_counter()
                core.residual_base(entry.scenario, config)
                times["h"].append(time.perf_counter() - start)
                times["c+h"].append(times["c"][-1] + times["h"][-1])
            for key, path in (("n", "fast"), ("n'", "numpy")):  # a scenario the environment has not seen: a copy
                unseen = Scenario.from_dict(entry.scenario.to_dict())
                times[key].append(rollout(env, paths[path], {"scenario": unseen})[0])
            start = time.perf_counter()
            episode = play(agent, entry.scenario)
            times["play_wall"].append(time.perf_counter() - start)
            times["play_decision"].append(episode.decision_s)
            steps.append(len(observations))
        env.close()
        if i < args.bcd:  # right after the scenario's episodes, under the same machine load
            start = time.perf_counter()
            result = solve(entry.scenario, SolverSettings(), use_cache=False)
            bcd.append(time.perf_counter() - start)
            print(f"BCD {entry.id}: {bcd[-1]:.2f} s, {result.iterations} iterations, ASSE {result.asse:.4f}, "
                  f"feasible {result.feasible}", flush=True)
    bcd_median = statistics.median(bcd)

    print(f"\nper episode ({statistics.median(steps):.0f} decisions), median over {len(steps)} episodes "
          f"(min-max); BCD's median solve {bcd_median:.2f} s over {len(bcd)} of these scenarios")
    print(f"   {'path':<58} {'ms/episode':>10} {'(min-max)':>15} {'µs/call':>8} {'BCD / it':>9}")
    rows = (("a", "(a) SB3 predict calls only"), ("b", "(b) fast path calls only (torch backend, default)"),
            ("b'", "(b') fast path calls only (numpy backend)"),
            ("c", "(c) whole episode, fast path: reset + 40 steps + predict"),
            ("c'", "(c') whole episode, SB3 predict: reset + 40 steps + predict"),
            *((("h", "(h) the residual_to heuristic's plan (once per scenario)"),
               ("c+h", "(c+h) whole episode on a new scenario: (c) + (h)")) if residual else ()),
            ("n", "(n) new scenario end to end: reset(options) + 40 steps"),
            ("n'", "(n') the same with the numpy backend"),
            ("play_decision", "play(): decision_s (time inside predict), fast path"),
            ("play_wall", "play(): wall (gym.make, episode, score_plan), fast path"))
    n_calls = statistics.median(steps)
    for key, label in rows:
        med = statistics.median(times[key])
        per_call = f"{med / n_calls * 1e6:8.1f}" if key in ("a", "b", "b'", "play_decision") else " " * 8
        print(f"   {label:<58} {med * 1e3:>10.3f} {f'({min(times[key]) * 1e3:.2f}-{max(times[key]) * 1e3:.2f})':>15} "
              f"{per_call} {bcd_median / med:>8.0f}x")
    a, b = statistics.median(times["a"]), statistics.median(times["b"])
    new, new_numpy = statistics.median(times["n"]), statistics.median(times["n'"])
    print(f"\nfast path (b) vs SB3 (a): {a / b:.1f}x faster; issue #13's target, decision time per episode at "
          f"least 1,000x below BCD's median solve: (b) {bcd_median / b:.0f}x, play's decision_s "
          f"{bcd_median / statistics.median(times['play_decision']):.0f}x, whole episode (c) "
          f"{bcd_median / statistics.median(times['c']):.0f}x"
          + (f", with the heuristic's plan (c+h) {bcd_median / statistics.median(times['c+h']):.0f}x" if residual
             else "") + f", a new scenario end to end (n) {bcd_median / new:.0f}x, (n') {bcd_median / new_numpy:.0f}x")


if __name__ == "__main__":
    main()
