"""What each float fast path of the single environment saves (issue #22's rule: keep one only where it saves at least
a fifth of the episode's time), measured by swapping it for the array formula it stands in for, in one run.

Run: ``python benchmarks/float_fast_paths.py [--n 16] [--repeats 5]``.

The single environment (:class:`~uav_secure_env.env.DualUAVSecureEnv`) steps with :mod:`uav_secure_env.float_step`.
Each row replaces one piece of it by the general formula on floats (:data:`uav_secure_env.xp.scalar`, or numpy
where the formula needs arrays) and times ``--n`` episodes (reset and 40 steps of fixed actions, uniform in
[-0.5, 0.5], on ``ScenarioRandomizer()`` draws), ``--repeats`` times interleaved with the unchanged environment;
the first row replaces the whole step by the transition on one-row numpy arrays (``DualUAVSecureVectorEnv(1)``).
It prints the median episode time of each and the share of the slower episode that the fast path saves,
``1 - fast / swapped``, in the default configuration and in the generalist's (the budget projections, the climbing
tour's residual), where the projections run. CPU time of this process, one thread.
"""

from __future__ import annotations

import argparse
import statistics
import time
from contextlib import contextmanager

import numpy as np

from machine import describe
from uav_secure_env import budgets, core, float_step, physics
from uav_secure_env.config import EnvConfig
from uav_secure_env.env import DualUAVSecureEnv
from uav_secure_env.randomizer import ScenarioRandomizer
from uav_secure_env.scenario import Scenario
from uav_secure_env.vector_env import DualUAVSecureVectorEnv
from uav_secure_env.xp import scalar


def _general_move(c, target, rotor, weight, v_star, pos, vx, vy, vz, left, energy_left=None):
    """core.move_towards on floats, with the float budget projection inside (its own row measures that)."""
    general = budgets.project_horizontal_energy
    budgets.project_horizontal_energy = float_step.project_horizontal_energy
    try:
        return list(core.move_towards(c, target, rotor, weight, *pos, vx, vy, vz, left, energy_left, v_star))
    finally:
        budgets.project_horizontal_energy = general


def _general_residual(c, action, fixed, u, j, u_target, j_target):
    return core.residual_action(c, np.asarray(action), np.asarray(fixed), u, j, u_target, j_target).tolist()


def _general_power(rotor):
    return lambda v: physics._propulsion_horizontal(scalar, v, *rotor)


SWAPS = {"move (core.move_towards, on floats)": ("move", _general_move),
         "residual_action (core's, on numpy)": ("residual_action", _general_residual),
         "project_horizontal_energy (budgets', on floats)": ("project_horizontal_energy",
                                                             budgets.project_horizontal_energy),
         "  its horizontal_power (physics', on floats)": ("horizontal_power", _general_power),
         "all four": None}


@contextmanager
def swapped(*swaps):
    """float_step's functions replaced by the general formulas (``(name, function)`` pairs)."""
    fast = {name: getattr(float_step, name) for name, _ in swaps}
    for name, general in swaps:
        setattr(float_step, name, general)
    try:
        yield
    finally:
        for name, function in fast.items():
            setattr(float_step, name, function)


def episodes_seconds(envs, scenarios, actions) -> float:
    """Per episode: ``envs`` a single environment (each scenario passed at its reset) or one vector environment of
    one per scenario (made beforehand)."""
    start = time.process_time()
    if isinstance(envs, DualUAVSecureEnv):
        for s in scenarios:
            envs.reset(options={"scenario": s})
            for a in actions:
                envs.step(a)
    else:
        batch = actions[:, None]
        for env in envs:
            env.reset()
            for a in batch:
                env.step(a)
    return (time.process_time() - start) / len(scenarios)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=16, help="episodes (scenarios) per measurement (default: 16)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(describe(np) + "\n")
    rng = np.random.default_rng(0)
    paper = Scenario.paper_default()
    scenarios = [ScenarioRandomizer().sample(paper, rng) for _ in range(args.n)]
    actions = rng.uniform(-0.5, 0.5, (paper.n_slots, 9 + paper.n_gds)).astype(np.float32)
    for label, config in (("default configuration", EnvConfig()),
                          ("the generalist's configuration", EnvConfig(enforce_budgets=True, gd_order="x",
                                                                        residual_to="tour-climb",
                                                                        distance_penalty=100.0))):
        single = DualUAVSecureEnv(config=config, randomizer=ScenarioRandomizer())  # (its bounds: the draws)
        vectors = [DualUAVSecureVectorEnv(1, scenario=s, config=config) for s in scenarios]
        print(f"{label}: median ms per episode over {args.n} scenarios, {args.repeats} interleaved repeats")
        print(f"{'swapped for the general formula':<48} {'fast':>7} {'swapped':>8} {'saves':>6}  >= 20 %")
        rows = {"the whole float step (transition, B = 1)": None,
                **{k: [v] if v else [s for s in SWAPS.values() if s] for k, v in SWAPS.items()}}
        for row, swap in rows.items():
            fast_t, slow_t = [], []
            for _ in range(args.repeats):
                fast_t.append(episodes_seconds(single, scenarios, actions))
                if swap is None:
                    slow_t.append(episodes_seconds(vectors, scenarios, actions))
                else:
                    with swapped(*swap):
                        slow_t.append(episodes_seconds(single, scenarios, actions))
            fast, slow = statistics.median(fast_t), statistics.median(slow_t)
            saves = 1.0 - fast / slow
            print(f"{row:<48} {1e3 * fast:>7.2f} {1e3 * slow:>8.2f} {100 * saves:>5.0f}%  "
                  f"{'yes' if saves >= 0.2 else 'no'}", flush=True)
        print()


if __name__ == "__main__":
    main()
