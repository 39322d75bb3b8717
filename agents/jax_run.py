"""``train.py --backend jax``: the compiled PPO (:mod:`agents.jax_ppo`) driven in chunks, with the SB3 path's outputs.

One process trains one seed or several at once (``--seeds``: one ``vmap``, its seeds spread over the devices). Every
``eval_freq`` steps (whole PPO updates) the training stops for a moment: each seed's networks and normalisation are
copied into an SB3 ``PPO`` and a ``VecNormalize`` (:class:`~agents.jax_to_sb3.SB3Mirror`) and graded by the SB3
path's own callbacks (:class:`~agents.callbacks.BCDEvalCallback`, :class:`~agents.callbacks.SuiteEvalCallback`),
which write the learning curve, TensorBoard's ``eval/*`` and ``best/``; checkpoints every ``checkpoint_freq`` steps
and ``final/`` are SB3 agent folders as well, so ``evaluate.py``, the reports, ensembles and ``--resume`` read a JAX
run as an SB3 one. A checkpoint also holds the whole training state (:data:`STATE_FILE`: networks, Adam,
normalisation, environments, key; plain arrays, no pickle), from which ``--resume`` continues exactly where it
stopped. A signal (Ctrl-C, SIGTERM) ends the training after the chunk running, which is then saved like any other.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from uav_secure_env import Scenario
from uav_secure_env.provenance import usable_cores

from .jax_to_sb3 import SB3Mirror

__all__ = ["STATE_FILE", "JaxRun", "save_state", "load_state", "spread_over_cores", "train"]

#: the training state in a checkpoint folder (``np.savez`` of its leaves, in the state's tree order)
STATE_FILE = "jax_state.npz"


@dataclass
class JaxRun:
    """One seed of a JAX training: its folder, grading callback and settings (what train.py sets up per seed)."""

    seed: int
    run_dir: Path
    evaluator: object
    settings: dict


def _devices_for(n_seeds: int, devices: list) -> list:
    """The most of ``devices`` that share ``n_seeds`` evenly (each device trains as many seeds)."""
    return devices[:max(d for d in range(1, min(n_seeds, len(devices)) + 1) if n_seeds % d == 0)]


def spread_over_cores(n_seeds: int) -> None:
    """Before JAX's first computation: as many CPU devices as cores that share ``n_seeds`` evenly, so that
    :func:`train` runs a ``vmap`` of seeds on every core (XLA runs one CPU device's program on one thread; measured
    with 8 seeds on 2 cores, ``benchmarks/train_speed_jax_sb3.py``: 1.7x one device's speed). Too late (JAX
    already computed something in this process), it leaves one device; an accelerator's devices are not affected."""
    import jax

    devices = len(_devices_for(n_seeds, list(range(usable_cores()))))
    if devices > 1:
        with contextlib.suppress(RuntimeError):  # the backend has started: one CPU device
            jax.config.update("jax_num_cpu_devices", devices)


def _host(states):
    """The training state (one seed's or a batch's) copied to numpy in one transfer, the key as its raw data."""
    import jax

    if jax.dtypes.issubdtype(states.key.dtype, jax.dtypes.prng_key):
        states = replace(states, key=jax.random.key_data(states.key))
    return jax.device_get(states)


def _host_leaves(state) -> list[np.ndarray]:
    import jax

    return [np.asarray(x) for x in jax.tree.leaves(_host(state))]


def save_state(state) -> dict[str, bytes]:
    """One seed's training state as the bytes of :data:`STATE_FILE` (for :func:`agents.agent.save_agent`'s
    ``extra``)."""
    import io

    buf = io.BytesIO()
    np.savez(buf, *_host_leaves(state))
    return {STATE_FILE: buf.getvalue()}


def load_state(path: Path, template):
    """The training state saved in ``path`` (:data:`STATE_FILE`), in the shape of ``template`` (a fresh
    ``init``'s); one that does not fit (another configuration, a damaged file) is a ValueError naming it."""
    import jax
    import jax.numpy as jnp

    keyed = replace(template, key=jax.random.key_data(template.key))
    want, treedef = jax.tree.flatten(keyed)
    try:
        with np.load(path, allow_pickle=False) as data:
            leaves = [data[f"arr_{i}"] for i in range(len(data.files))]
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"--resume {path}: cannot read the training state ({type(exc).__name__}: {exc})") from None
    if len(leaves) != len(want) or any(a.shape != np.shape(b) or a.dtype != np.asarray(b).dtype
                                       for a, b in zip(leaves, want)):
        raise ValueError(f"--resume {path}: the training state does not fit this run's settings (another number of "
                         f"environments, network or scenario bank)")
    state = jax.tree.unflatten(treedef, [jnp.asarray(x) for x in leaves])
    return replace(state, key=jax.random.wrap_key_data(state.key))


def train(config, env, env_params, scenario: Scenario, runs: Mapping[int, JaxRun], *, total_timesteps: int,
          n_envs: int, eval_freq: int, checkpoint_freq: int, env_config, stop: Callable[[], bool],
          resume_from: Path | None = None, save_guard=contextlib.nullcontext,
          log: Callable[[str], None] = print) -> tuple[int, float, bool, int]:
    """Train every seed of ``runs`` at once to ``total_timesteps`` (see the module docstring); ``(steps learnt,
    training seconds, interrupted, the step it started from)``. ``stop()`` is asked after every chunk; ``resume_from``
    (one seed) a checkpoint folder holding :data:`STATE_FILE`; the final saves run inside ``save_guard()`` (train.py
    defers signals there)."""
    import jax

    from .agent import save_agent
    from .jax_ppo import make_trainer

    trainer = make_trainer(config, env, env_params, n_envs, total_timesteps)
    rollout = trainer.rollout_steps
    per_chunk = max(eval_freq // rollout, 1)
    total_updates = max(-(-total_timesteps // rollout), 1)  # whole updates, up to the total (as SB3 counts)
    seeds = list(runs)
    init = jax.jit(jax.vmap(trainer.init))
    states = init(jax.vmap(jax.random.key)(np.asarray(seeds)))
    if resume_from is not None:
        one = load_state(resume_from / STATE_FILE, jax.tree.map(lambda x: x[0], states))
        states = jax.tree.map(lambda x: x[None], one)
    devices = _devices_for(len(seeds), jax.devices())
    sharding = None  # the seeds spread over the devices (spread_over_cores), as many on each
    if len(devices) > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        sharding = NamedSharding(Mesh(np.asarray(devices), ("seed",)), PartitionSpec("seed"))
        states = jax.device_put(states, sharding)
    done = int(np.asarray(states.update)[0])
    mirrors = {s: SB3Mirror(config, scenario, env_config, tensorboard=runs[s].run_dir / "tb", k_max=env.k_max)
               for s in seeds}
    host = _host(states)
    for i, s in enumerate(seeds):
        mirrors[s].load(_seed(host, i), done * rollout)
        runs[s].evaluator.init_callback(mirrors[s].model)
    chunks = {}  # compiled train functions by chunk length (the last chunk may be shorter)

    def chunk(n):
        if n not in chunks:
            spread = {} if sharding is None else {"out_shardings": sharding}
            chunks[n] = jax.jit(jax.vmap(lambda st: trainer.train(st, n)), **spread).lower(states).compile()
        return chunks[n]

    def checkpoint(i, s, steps):
        m = mirrors[s]
        save_agent(runs[s].run_dir / "checkpoints" / "latest", m.model, m.venv, scenario,
                   {**runs[s].settings, "num_timesteps": steps}, extra=save_state(_seed(host, i)))

    compile_start = time.perf_counter()
    chunk(min(per_chunk, max(total_updates - done, 1)))
    log(f"  compiled the training in {time.perf_counter() - compile_start:.0f} s"
        + (f"; {len(seeds)} seeds over {len(devices)} devices ({len(seeds) // len(devices)} on each)"
           if sharding is not None else ""))
    start, first, interrupted = time.perf_counter(), done * rollout, False
    last_checkpoint = first
    next_report = done + max(total_updates // 10, 1)
    while done < total_updates:
        n = min(per_chunk, total_updates - done)
        states, metrics = chunk(n)(states)
        done += n
        steps = done * rollout
        host = _host(states)
        for i, s in enumerate(seeds):
            m, ev = mirrors[s], runs[s].evaluator
            m.load(_seed(host, i), steps)
            for key, value in metrics.items():
                m.model.logger.record(f"train/{key}", float(np.asarray(value)[i, -1]))
            ev.num_timesteps = steps
            ev.evaluate()
            m.model.logger.dump(steps)
        if steps - last_checkpoint >= checkpoint_freq:
            last_checkpoint = steps
            for i, s in enumerate(seeds):
                checkpoint(i, s, steps)
        if done >= next_report or done == total_updates:
            next_report = done + max(total_updates // 10, 1)
            rate = (steps - first) / max(time.perf_counter() - start, 1e-9)
            log(f"  {steps:,} / {total_updates * rollout:,} steps, {len(seeds) * rate:,.0f} steps/s over "
                f"{len(seeds)} seed(s)")
        if stop():
            interrupted = True
            break
    train_s = time.perf_counter() - start
    with save_guard():
        for i, s in enumerate(seeds):
            checkpoint(i, s, done * rollout)
            m = mirrors[s]
            save_agent(runs[s].run_dir / "final", m.model, m.venv, scenario,
                       {**runs[s].settings, "num_timesteps": done * rollout})
    for m in mirrors.values():
        m.close()
    return done * rollout, train_s, interrupted, first


def _seed(host, i):
    """Seed ``i``'s state out of a batch copied by :func:`_host` (numpy indexing: no device call per leaf)."""
    import jax

    return jax.tree.map(lambda x: x[i], host)
