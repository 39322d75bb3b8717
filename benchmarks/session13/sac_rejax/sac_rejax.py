"""Scratch: rejax SAC on DualUAVSecureJaxEnv (paper scenario), vmapped over seeds; graded with uav_secure_env.benchmark."""
import sys, time, json
import jax, jax.numpy as jnp, numpy as np
import argparse
p = argparse.ArgumentParser()
p.add_argument("--steps", type=int, default=200_000)
p.add_argument("--num-envs", type=int, default=16)
p.add_argument("--epochs", type=int, default=4)   # gradient steps per env-step batch
p.add_argument("--seeds", type=int, default=1)
p.add_argument("--hidden", type=int, default=256)
p.add_argument("--lr", type=float, default=3e-4)
p.add_argument("--batch", type=int, default=256)
p.add_argument("--gamma", type=float, default=0.99)
p.add_argument("--devices", type=int, default=1)
p.add_argument("--buffer", type=int, default=100_000)
p.add_argument("--residual", default="none")
args = p.parse_args()
if args.devices > 1:
    jax.config.update("jax_num_cpu_devices", args.devices)
import torch; torch.set_num_threads(1)
from rejax import SAC
from uav_secure_env.jax_env import DualUAVSecureJaxEnv
from uav_secure_env import EnvConfig, Scenario
from uav_secure_env.benchmark import grade

class RejaxEnv(DualUAVSecureJaxEnv):
    """gymnax 1.x's step (obs, state, reward, terminated, truncated, info) as rejax 0.1's 5-tuple (done = either)."""
    def step(self, key, state, action, params=None):
        obs, state, reward, terminated, truncated, info = super().step(key, state, action, params)
        return obs, state, reward, jnp.logical_or(terminated, truncated), info

cfg = EnvConfig() if args.residual == "none" else EnvConfig(residual_to=args.residual, enforce_budgets=True, gd_order="x", distance_penalty=100.0)
env = RejaxEnv(Scenario.paper_default(), cfg)
params = env.default_params
algo = SAC.create(env=env, env_params=params, total_timesteps=args.steps, num_envs=args.num_envs,
                  num_epochs=args.epochs, learning_rate=args.lr, batch_size=args.batch, gamma=args.gamma,
                  buffer_size=min(args.steps, args.buffer), fill_buffer=5_000, eval_freq=args.steps,
                  normalize_observations=True, target_update_freq=1, polyak=0.995,
                  agent_kwargs={"activation": "relu"}, hidden_layer_sizes=(args.hidden, args.hidden),
                  skip_initial_evaluation=True)
train = jax.jit(jax.vmap(algo.train)) if args.seeds > 1 else jax.jit(algo.train)
keys = jax.random.split(jax.random.PRNGKey(0), args.seeds) if args.seeds > 1 else jax.random.PRNGKey(0)
t0 = time.perf_counter()
compiled = train.lower(keys).compile()
t1 = time.perf_counter()
ts, evals = compiled(keys)
jax.block_until_ready(ts)
t2 = time.perf_counter()
print(f"compile {t1 - t0:.1f} s, train {t2 - t1:.1f} s for {args.seeds} x {args.steps} steps "
      f"({args.seeds * args.steps / (t2 - t1):,.0f} steps/s)", flush=True)

def det_actor(i):
    tsi = jax.tree_util.tree_map(lambda x: x[i], ts) if args.seeds > 1 else ts
    def f(obs):
        o = algo.normalize_obs(tsi.obs_rms_state, jnp.asarray(obs)[None])
        mean = algo.actor.apply(tsi.actor_ts.params, o, method=lambda m, x: m._action_dist(x).loc)
        return np.asarray(jnp.tanh(mean)[0])
    return jax.jit(f) if False else f

out = []
for i in range(args.seeds):
    g = grade(det_actor(i), Scenario.paper_default(), name=f"rejax-sac-seed{i}", config=cfg)
    print(g, flush=True)
    out.append({"seed": i, "feasible": g.feasible, "ratio": g.mean})
print(json.dumps({"args": vars(args), "train_s": t2 - t1, "compile_s": t1 - t0, "seeds": out}))
