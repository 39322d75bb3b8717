"""The JAX environment against the numpy one: parity of the episodes and speed, side by side in one run.

Run: ``python benchmarks/jax_env.py [--parity-scenarios 100] [--batches 64 4096] [--episodes 4] [--repeats 3]``
(``--skip-parity`` or ``--skip-speed`` for one half; ``--gpu-batch 65536`` on an accelerator).

**Parity.** For every configuration (the default, ``enforce_budgets``, ``gd_order="x"``, the tour's residual and the
generalist's ``tour-climb`` with budgets enforced) ``--parity-scenarios`` scenarios of ``ScenarioRandomizer()`` play
one episode of uniform random actions in the numpy vector environment and in the JAX one (``rollout``: a ``lax.scan``
of a ``vmap``-ed step); the table gives the largest relative deviation of the observations, rewards, ``info`` values
and the episode plans' ASSE (``score_plan``), in float64 (``jax_enable_x64``, a process of its own) and in float32
(JAX's default, another). The padded row: scenarios of K = 2..8 (in turn) in one batch padded to 8, each against an
unpadded numpy environment of its own K.

**Speed.** Steps per second (environment steps, B per batch step) of: the numpy native vector environment (its
``step`` in a Python loop, autoreset on, resets drawing from ``ScenarioRandomizer()``); the JAX environment's whole
episodes as one jitted ``lax.scan`` of ``vmap(env.step)`` (gymnax's autoreset included; the observations, rewards
and terminations added into running sums carried by the scan, so that XLA computes them all: a [T, B, D] record
would add a 90 MB buffer's zero-fill per call, a sum over the batch a library reduction), ``--episodes`` episodes per
call, with resets drawing from a bank of 256
scenarios and, beside it, on one scenario; the jitted single step (``vmap(env.step)`` called from Python once per
batch step); and the limit: a bare scan of the step's transcendental calls (counted in its jaxpr: exp, log, sqrt,
..., a loop's body once per trip) on [B] arrays. Every side steps through the same 8 batches of uniform random
actions in turn (drawn once: a fixed action would let XLA fold its decoding into constants). Compile times apart.
CPU seconds of this process (``time.process_time``), XLA on one thread (``--xla_cpu_multi_thread_eigen=false``,
set before JAX loads) as numpy is, medians of ``--repeats``; both sides in the same run. Also for the generalist's
configuration, where the budget projection's line search makes a step about 5x the arithmetic.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

CONFIGS = {"default": {}, "enforce_budgets": {"enforce_budgets": True}, "gd_order=x": {"gd_order": "x"},
           "residual tour": {"residual_to": "tour", "gd_order": "x"},
           "tour-climb + enforce": {"residual_to": "tour-climb", "gd_order": "x", "enforce_budgets": True}}
GENERALIST = CONFIGS["tour-climb + enforce"]
TRANSCENDENTAL = {"exp", "exp2", "log", "log1p", "sqrt", "rsqrt", "pow", "atan2", "sin", "cos", "tanh", "logistic",
                  "cbrt", "integer_pow", "expm1"}


def _relative(got, want) -> float:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1.0))) if want.size else 0.0


def _numpy_episodes(venv, actions):
    """obs (float64), rewards, info values and the plan's rows of each step (the positions before it)."""
    from uav_secure_env import transition
    from uav_secure_env.jax_env import INFO_KEYS

    out = {"obs": [], "reward": [], "u": [], "j": [], **{k: [] for k in INFO_KEYS}}
    for a in actions:
        out["u"].append(venv._state.u.copy())
        out["j"].append(venv._state.j.copy())
        _, reward, _, _, info = venv.step(a)
        out["obs"].append(transition.observe(venv._params, venv._state, venv._layout, None))
        out["reward"].append(reward)
        for key in INFO_KEYS:
            out[key].append(info[key])
    return {k: np.asarray(v) for k, v in out.items()}


def _plan(u, j, p_gd, p_j, schedule):
    from uav_secure_env.plan import Plan

    return Plan(u=np.asarray(u, float), j=np.asarray(j, float), p_gd=np.asarray(p_gd, float),
                p_j=np.asarray(p_j, float), schedule=np.asarray(schedule, int))


def parity(n_scenarios: int) -> dict:
    """One process's parity rows (x64 or not, as set before the call)."""
    from gymnasium.vector import AutoresetMode

    from uav_secure_env import transition
    from uav_secure_env.config import EnvConfig
    from uav_secure_env.jax_env import INFO_KEYS, DualUAVSecureJaxEnv, rollout
    from uav_secure_env.plan import score_plan
    from uav_secure_env.randomizer import ScenarioRandomizer
    from uav_secure_env.scenario import Scenario
    from uav_secure_env.vector_env import DualUAVSecureVectorEnv

    paper = Scenario.paper_default()
    randomizer = ScenarioRandomizer()
    rows = {}

    def compare(scenarios, wants, got, k_of, k_max):
        dev = {"obs": 0.0, "reward": 0.0, "info": 0.0, "ASSE": 0.0}
        for i, (s, want) in enumerate(zip(scenarios, wants)):
            k = s.n_gds
            obs = np.asarray(got.obs[:, i], dtype=float)
            if k != k_max:
                obs = transition.unpad_observation(obs, k, k_max, residual=True)
            dev["obs"] = max(dev["obs"], _relative(obs, want["obs"]))
            dev["reward"] = max(dev["reward"], _relative(got.reward[:, i], want["reward"]))
            for key in INFO_KEYS:
                dev["info"] = max(dev["info"], _relative(got.info[key][:, i], want[key]))
            a = score_plan(s, got.plan(i)).asse
            b = score_plan(s, _plan(want["u"], want["j"], want["p_gd_w"], want["p_j_w"], want["scheduled"])).asse
            dev["ASSE"] = max(dev["ASSE"], abs(a - b) / max(abs(b), 1e-12))
        return dev

    for name, changes in CONFIGS.items():
        config = EnvConfig(**changes)
        venv = DualUAVSecureVectorEnv(n_scenarios, config=config, randomizer=randomizer,
                                      autoreset_mode=AutoresetMode.DISABLED)
        venv.reset(seed=1)
        actions = np.random.default_rng(2).uniform(-1, 1, (paper.n_slots, n_scenarios, 9 + paper.n_gds))
        full = _numpy_episodes(venv, actions)
        wants = [{k: v[:, i] for k, v in full.items()} for i in range(n_scenarios)]
        env = DualUAVSecureJaxEnv(config=config, randomizer=randomizer, observation_dtype=None)
        got = rollout(env, env.batch(venv.scenarios), actions)
        rows[name] = compare(venv.scenarios, wants, got, None, paper.n_gds)

    config = EnvConfig(residual_to="tour", gd_order="x")
    rng = np.random.default_rng(3)
    scenarios, wants, actions = [], [], []
    for i in range(n_scenarios):
        k = 2 + i % 7
        xs = [-120.0 + 280.0 * m / (k - 1) for m in range(k)]
        base = paper.replace(gd_xy_m=tuple((x, -0.6 * x + 50.0 * (-1) ** m) for m, x in enumerate(xs)))
        venv = DualUAVSecureVectorEnv(1, scenario=base, config=config, randomizer=randomizer,
                                      autoreset_mode=AutoresetMode.DISABLED)
        venv.reset(seed=int(rng.integers(1 << 30)))
        a = rng.uniform(-1, 1, (paper.n_slots, 1, 9 + k))
        scenarios.append(venv.scenarios[0])
        wants.append({key: v[:, 0] for key, v in _numpy_episodes(venv, a).items()})
        actions.append(transition.pad_action(a[:, 0], k, 8))
    env = DualUAVSecureJaxEnv(config=config, k_max=8, randomizer=randomizer, observation_dtype=None)
    got = rollout(env, env.batch(scenarios), np.stack(actions, axis=1))
    rows["padded K = 2..8 (tour, x)"] = compare(scenarios, wants, got, None, 8)
    return rows


def _count_transcendental(env, params, b: int) -> int:
    import jax

    keys = jax.random.split(jax.random.key(0), b)
    _, state = jax.vmap(env.reset)(keys, params)
    actions = np.zeros((b, env.num_actions), np.float32)
    jaxpr = jax.make_jaxpr(jax.vmap(env.step))(keys, state, actions, params)

    def count(jp) -> int:
        total = 0
        for eqn in jp.eqns:
            if eqn.primitive.name in TRANSCENDENTAL:
                total += 1
            times = eqn.params.get("length", 1) if eqn.primitive.name == "scan" else 1  # a fori_loop's trips
            for value in eqn.params.values():
                inner = getattr(value, "jaxpr", None)
                if inner is not None and hasattr(inner, "eqns"):
                    total += times * count(inner)
        return total

    return count(jaxpr.jaxpr)


def speed(batches: list[int], episodes: int, repeats: int, gpu_batch: int | None) -> None:
    import gymnasium as gym
    import jax
    import jax.numpy as jnp

    import uav_secure_env  # noqa: F401
    from machine import describe
    from uav_secure_env.config import EnvConfig
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv
    from uav_secure_env.randomizer import ScenarioRandomizer

    print(describe(np, gym, jax) + f"; JAX devices: {jax.devices()}\n")
    clock = time.process_time if jax.default_backend() == "cpu" else time.perf_counter
    for label, changes in (("default config", {}), ("generalist's config (tour-climb, enforce, x)", GENERALIST)):
        config = EnvConfig(**changes)
        env = DualUAVSecureJaxEnv(config=config, randomizer=ScenarioRandomizer())
        params = env.bank(ScenarioRandomizer(), size=256, seed=0)  # resets draw from it, as numpy's from the randomizer
        fixed = env.default_params  # one scenario
        n = env.n_slots
        calls = _count_transcendental(env, env.batch([env.scenario]), 1)
        print(f"{label}: {calls} transcendental calls per env-step in the JAX step's jaxpr")
        print("       one scenario: numpy vector env, JAX scan, ratio | resets drawing scenarios: numpy (randomizer), "
              "JAX (bank), ratio | JAX step (one scenario), / numpy | limit | JAX scan / limit | compile")
        print(f"{'B':>6} {'numpy/s':>11} {'JAX scan/s':>11} {'x':>6} {'numpy/s':>11} {'JAX scan/s':>11} {'x':>6} "
              f"{'JAX step/s':>11} {'x':>6} {'limit/s':>12} {'share':>6} {'compile':>8}")
        for b in batches + ([gpu_batch] if gpu_batch else []):
            keys = jax.random.split(jax.random.key(0), b)
            pool = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (8, b, env.num_actions)), jnp.float32)
            steps = episodes * n

            def rollout_of(params):
                @jax.jit
                def episodes_of(state, key):
                    def one(carry, xs):  # every output consumed (else XLA drops its work), in [B] sums carried
                        state, seen = carry
                        t, key = xs
                        obs, state, reward, terminated, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                            jax.random.split(key, b), state, pool[t % 8], params)
                        return (state, (seen[0] + obs, seen[1] + reward, seen[2] + terminated)), None
                    seen = (jnp.zeros((b, env.observation_space(params).shape[0])), jnp.zeros(b), jnp.zeros(b))
                    return jax.lax.scan(one, (state, seen), (jnp.arange(steps), jax.random.split(key, steps)))[0]
                return episodes_of

            episodes_of, fixed_episodes_of = rollout_of(params), rollout_of(fixed)

            @jax.jit
            def limit(x):
                def one(x, _):
                    for i in range(calls):
                        x = (jnp.exp, jnp.log1p, jnp.sqrt)[i % 3](x) * 0.5 + 0.25
                    return x, x.sum()
                return jax.lax.scan(one, x, None, length=steps)

            step_once = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
            _, state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, params)
            _, fixed_state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, fixed)
            start = time.perf_counter()
            jax.block_until_ready(episodes_of(state, jax.random.key(1)))
            compile_s = time.perf_counter() - start
            jax.block_until_ready(fixed_episodes_of(fixed_state, jax.random.key(1)))
            jax.block_until_ready(limit(jnp.ones(b)))
            jax.block_until_ready(step_once(keys, fixed_state, pool[0], fixed))
            on_gpu = b == gpu_batch
            kinds = (("numpy", {}), ("drawn", {"randomizer": ScenarioRandomizer()}))  # fixed; resets drawing
            venvs = {} if on_gpu else {name: gym.make_vec("DualUAVSecure-v0", num_envs=b, config=config,
                                                          vectorization_mode="vector_entry_point", **extra)
                                       for name, extra in kinds}
            np_pool = np.asarray(pool)
            t = {"numpy": [], "drawn": [], "scan": [], "fixed": [], "step": [], "limit": []}
            run_keys = [jax.random.key(r) for r in range(repeats + 1)]
            limit_inputs = [jnp.ones(b) * (1 + r) for r in range(repeats + 1)]
            jax.block_until_ready((run_keys, limit_inputs))
            numpy_steps = max(2 * n + 2, 20_000 // b)  # two episodes at least: their resets included
            for r in range(repeats + 1):  # the first round warms up and is not counted
                for name, venv in venvs.items():
                    venv.reset(seed=r)
                    start = clock()
                    for i in range(numpy_steps):
                        venv.step(np_pool[i % 8])
                    t[name].append((clock() - start) / (numpy_steps * b))
                for name, run, s0 in (("scan", episodes_of, state), ("fixed", fixed_episodes_of, fixed_state)):
                    start = clock()
                    jax.block_until_ready(run(s0, run_keys[r]))
                    t[name].append((clock() - start) / (steps * b))
                start = clock()
                jax.block_until_ready(limit(limit_inputs[r]))
                t["limit"].append((clock() - start) / (steps * b))
                s, single_steps = fixed_state, max(n, 2_000 // max(1, b // 64))
                start = clock()
                for i in range(single_steps):
                    _, s, *_ = step_once(keys, s, pool[i % 8], fixed)
                jax.block_until_ready(s)
                t["step"].append((clock() - start) / (single_steps * b))
            med = {k: statistics.median(v[1:]) if v else float("nan") for k, v in t.items()}
            rate = {k: 1.0 / v for k, v in med.items()}
            print(f"{b:>6} {rate['numpy']:>11,.0f} {rate['fixed']:>11,.0f} {rate['fixed'] / rate['numpy']:>6.1f} "
                  f"{rate['drawn']:>11,.0f} {rate['scan']:>11,.0f} {rate['scan'] / rate['drawn']:>6.1f} "
                  f"{rate['step']:>11,.0f} {rate['step'] / rate['numpy']:>6.2f} {rate['limit']:>12,.0f} "
                  f"{rate['fixed'] / rate['limit']:>6.2f} {compile_s:>8.1f}", flush=True)
            for venv in venvs.values():
                venv.close()
        print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parity-scenarios", type=int, default=100)
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 4096])
    parser.add_argument("--episodes", type=int, default=4, help="episodes per jitted scan (default: 4)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gpu-batch", type=int, default=None, help="also this B (on an accelerator: 65536)")
    parser.add_argument("--skip-parity", action="store_true")
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--part", choices=["parity64", "parity32"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.part:  # a child process: its float type is set before JAX makes an array
        import jax

        jax.config.update("jax_enable_x64", args.part == "parity64")
        print(json.dumps(parity(args.parity_scenarios)))
        return
    if not args.skip_parity:
        results = {}
        for part in ("parity64", "parity32"):
            out = subprocess.run([sys.executable, __file__, "--part", part, "--parity-scenarios",
                                  str(args.parity_scenarios)], capture_output=True, text=True, check=True)
            results[part] = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"parity, {args.parity_scenarios} scenarios per row, one episode of random actions each: the largest "
              f"relative deviation from the numpy vector environment")
        print(f"{'configuration':<28} {'obs':>8} {'reward':>8} {'info':>8} {'ASSE':>8}   "
              f"{'f32 obs':>8} {'f32 rew':>8} {'f32 ASSE':>8}")
        for name, row in results["parity64"].items():
            r32 = results["parity32"][name]
            print(f"{name:<28} {row['obs']:>8.1e} {row['reward']:>8.1e} {row['info']:>8.1e} {row['ASSE']:>8.1e}   "
                  f"{r32['obs']:>8.1e} {r32['reward']:>8.1e} {r32['ASSE']:>8.1e}", flush=True)
        print()
    if not args.skip_speed:
        speed(args.batches, args.episodes, args.repeats, args.gpu_batch)


if __name__ == "__main__":
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    main()
