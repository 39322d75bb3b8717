"""The fair tour's own actions (all zeros under residual_to) on the 35 val-wide scenarios: the JAX environment's
float32 plans scored in float64, against x64 and the numpy environment (RESULTS.md, "A float32 pitfall").

``python benchmarks/session15/diag/float32_grading.py``
"""

import collections
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer, score_plan  # noqa: E402
from uav_secure_env.env import DualUAVSecureEnv  # noqa: E402
from uav_secure_env.jax_env import DualUAVSecureJaxEnv, rollout  # noqa: E402
from uav_secure_env.padded_env import PadGDs  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402

cfg = EnvConfig(enforce_budgets=True, gd_order="x", residual_to="tour-fair", distance_penalty=100.0,
                observe_scenario=True)
scen = load_suite("val-wide").scenarios
zeros = np.zeros((40, len(scen), 17), np.float32)
env = DualUAVSecureJaxEnv(Scenario.paper_default(), config=cfg, k_max=8, randomizer=ScenarioRandomizer.wide())
t = rollout(env, env.batch(list(scen.values())), zeros)
scores = [score_plan(s, t.plan(i)) for i, s in enumerate(scen.values())]
print("float32:", sum(x.feasible for x in scores), "feasible;",
      dict(collections.Counter(tuple(sorted(x.violations)) for x in scores)))
with jax.enable_x64(True):
    e64 = DualUAVSecureJaxEnv(Scenario.paper_default(), config=cfg, k_max=8, randomizer=ScenarioRandomizer.wide(),
                              observation_dtype=None)
    t64 = rollout(e64, e64.batch(list(scen.values())), zeros.astype(np.float64))
    print("x64:", sum(score_plan(s, t64.plan(i)).feasible for i, s in enumerate(scen.values())), "feasible")
n = 0
for s in scen.values():
    e = PadGDs(DualUAVSecureEnv(s, config=cfg), 8)
    e.reset(seed=0)
    for _ in range(40):
        e.step(np.zeros(17, np.float32))
    n += score_plan(s, e.unwrapped.episode_plan()).feasible
print("numpy:", n, "feasible")
