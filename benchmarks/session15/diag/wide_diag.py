"""Diagnostic of the wide generalist's training (issue #24): one configuration, in process, graded in JAX.

``python benchmarks/session15/diag/wide_diag.py --net set|mlp --base tour-fair --steps 2000000 --seed 0
[--bank 1024] [--evals 10] [--ent-coef 0] [--lr 3e-4] [--log-std -1.0] [--n-envs 64]``: the compiled PPO over a bank
of ScenarioRandomizer.wide() draws padded to 8 GDs (budgets projected, GD order x, the residual base, distance
penalty 100, observe_scenario), the deterministic policy graded ``--evals`` times on the val-wide suite against its
shipped BCD results with score_plan (the numpy environments, padded; no SB3 mirror), printed as feasible / 35, score
(0 for an infeasible plan) and mean % of BCD on the feasible plans, beside the base plan's own grade.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from agents.config import PPOConfig  # noqa: E402
from agents.jax_ppo import deterministic_action, make_trainer  # noqa: E402
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer, baselines, score_plan  # noqa: E402
from uav_secure_env.env import DualUAVSecureEnv  # noqa: E402
from uav_secure_env.jax_env import DualUAVSecureJaxEnv  # noqa: E402
from uav_secure_env.padded_env import PadGDs  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def grade(env, params, trainer, state, scenarios, bcd):
    """The deterministic policy on each scenario's own numpy environment (float64, padded: PadGDs), all in lockstep
    with one JAX call per slot; a float32 JAX episode's plan can break a limit it meets exactly (a budget spent in
    full, V_z) by rounding when score_plan checks it in float64, so the JAX environment is not used for grading."""
    envs = [PadGDs(DualUAVSecureEnv(s, config=env.config), env.k_max) for s in scenarios.values()]
    obs = np.stack([e.reset(seed=0)[0] for e in envs])
    act = jax.jit(lambda o: deterministic_action(trainer, state, o))
    for _ in range(env.n_slots):
        a = np.asarray(act(jnp.asarray(obs)))
        obs = np.stack([e.step(a[i])[0] for i, e in enumerate(envs)])
    feasible, ratios = 0, []
    for e, (sid, s) in zip(envs, scenarios.items()):
        sc = score_plan(s, e.unwrapped.episode_plan())
        feasible += sc.feasible
        ratios.append(sc.asse / bcd[sid] if sc.feasible else 0.0)
    fr = [r for r in ratios if r > 0]
    return feasible, float(np.mean(ratios)), float(np.mean(fr)) if fr else float("nan")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--net", choices=["set", "mlp"], default="set")
    p.add_argument("--base", default="tour-fair")
    p.add_argument("--steps", type=int, default=2_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--bank", type=int, default=1024)
    p.add_argument("--evals", type=int, default=10)
    p.add_argument("--ent-coef", type=float, default=0.0)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--log-std", type=float, default=-1.0)
    p.add_argument("--n-envs", type=int, default=64)
    p.add_argument("--rollout", type=int, default=2560)
    p.add_argument("--batch", type=int, default=640)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--rmin-penalty", type=float, default=10.0)
    p.add_argument("--anneal", action="store_true")
    p.add_argument("--narrow", action="store_true", help="ScenarioRandomizer() (K = 4) graded on val, as a control")
    p.add_argument("--k-max", type=int, default=8)
    p.add_argument("--grade-bank", action="store_true", help="grade on the bank's first 35 draws (training "
                   "scenarios) against the base plan, to tell learning from overfitting the bank")
    p.add_argument("--ranges", choices=["all", "k", "params"], default="all",
                   help="the wide ranges drawn: all, K only, or all but K; other than all, graded on 35 draws of that "
                        "randomizer against the base plan's ASSE (no BCD results for them)")
    a = p.parse_args()
    cfg = EnvConfig(enforce_budgets=True, gd_order="x", residual_to=a.base, distance_penalty=100.0,
                    observe_scenario=True, rmin_penalty=a.rmin_penalty)
    wide = (ScenarioRandomizer() if a.narrow else ScenarioRandomizer.wide() if a.ranges == "all" else
            ScenarioRandomizer(n_gds_range=(2, 8)) if a.ranges == "k" else ScenarioRandomizer.wide(n_gds_range=None))
    base = Scenario.paper_default()
    env = DualUAVSecureJaxEnv(base, config=cfg, k_max=a.k_max, randomizer=wide)
    t0 = time.perf_counter()
    bank = env.bank(wide, a.bank, seed=a.seed)
    if a.grade_bank:
        rng = np.random.default_rng(a.seed)  # the bank's own draws (DualUAVSecureJaxEnv.bank)
        scen = {f"b{i}": wide.sample(base, rng) for i in range(35)}
        bcd = {sid: score_plan(s, baselines.get(a.base).plan(s)).asse for sid, s in scen.items()}
    elif a.ranges == "all":
        val = load_suite("val" if a.narrow else "val-wide")
        bcd = {e.id: json.loads(val.bcd_result_path(e.id).read_text())["asse"] for e in val.entries}
        scen = val.scenarios
    else:  # against the base plan's own ASSE
        scen = {f"d{i}": wide.sample(base, np.random.default_rng(10_000 + i)) for i in range(35)}
        bcd = {sid: score_plan(s, baselines.get(a.base).plan(s)).asse for sid, s in scen.items()}
    vparams = None
    base_plans = [score_plan(s, baselines.get(a.base).plan(s)) for s in scen.values()]
    bf = sum(x.feasible for x in base_plans)
    br = [x.asse / bcd[sid] if x.feasible else 0.0 for x, sid in zip(base_plans, scen)]
    print(f"{a} bank {time.perf_counter() - t0:.0f} s; base {a.base}: feasible {bf}/{len(scen)}, score "
          f"{100 * np.mean(br):.1f}, mean {100 * np.mean([r for r in br if r > 0]):.1f}", flush=True)
    ppo = PPOConfig(gd_set=a.net == "set", ent_coef=a.ent_coef, learning_rate=a.lr, log_std_init=a.log_std,
                    anneal_lr=a.anneal, rollout_size=a.rollout, batch_size=a.batch, n_epochs=a.epochs)
    trainer = make_trainer(ppo, env, bank, a.n_envs, a.steps)
    state = trainer.init(jax.random.key(a.seed))
    per = max(a.steps // trainer.rollout_steps // a.evals, 1)
    chunk = jax.jit(lambda s: trainer.train(s, per))
    f, sc, mr = grade(env, vparams, trainer, state, scen, bcd)
    print(f"step 0: feasible {f}/{len(scen)}, score {100 * sc:.1f}, mean {100 * mr:.1f}", flush=True)
    t0 = time.perf_counter()
    for i in range(a.evals):
        state, m = chunk(state)
        jax.block_until_ready(state.update)
        steps = int(state.update) * trainer.rollout_steps
        f, sc, mr = grade(env, vparams, trainer, state, scen, bcd)
        print(f"step {steps:,} ({time.perf_counter() - t0:.0f} s): feasible {f}/35, score {100 * sc:.1f}, mean "
              f"{100 * mr:.1f}; return {float(m['episode_return'][-1]):.3f}, entropy {float(m['entropy'][-1]):.2f}, "
              f"kl {float(m['approx_kl'][-1]):.4f}", flush=True)


if __name__ == "__main__":
    main()
