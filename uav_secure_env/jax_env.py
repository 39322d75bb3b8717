"""DualUAVSecure-v0 in JAX, with gymnax's ``Environment`` interface (issue #22).

The same transition as the numpy environments (:mod:`uav_secure_env.transition`, written once against the array
namespace), run on :mod:`jax.numpy`: ``jax.jit`` compiles it, ``jax.vmap`` batches it, ``jax.lax.scan`` rolls it out,
on a CPU or an accelerator. gymnax's wrappers (``LogWrapper``, ``FlattenObservationWrapper``, ...) and PureJaxRL-style
training code run on it unchanged::

    import jax
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    env = DualUAVSecureJaxEnv()                       # the paper's scenario, EnvConfig()
    params = env.default_params
    obs, state = env.reset(jax.random.key(0), params)
    action = env.action_space(params).sample(jax.random.key(1))
    obs, state, reward, terminated, truncated, info = env.step(jax.random.key(2), state, action, params)

**Parameters are scenarios.** :class:`Params` holds a *bank* of M scenarios (their :class:`transition.EnvParams`,
stacked: every scenario number is an array, the budgets and rotor constants included); a reset draws one of them
uniformly with its key and the episode plays it. ``M = 1`` is a fixed scenario (:meth:`~DualUAVSecureJaxEnv.params_of`);
:meth:`~DualUAVSecureJaxEnv.bank` pre-draws M scenarios from a :class:`~uav_secure_env.randomizer.ScenarioRandomizer`
with a seed, with their heuristic plans where ``EnvConfig.residual_to`` needs one, so a reset inside ``jit`` samples
the randomizer's distribution (the draws are rejection sampling over a Python model of the scenario, and the
climbing tour solves its altitudes numerically: both stay in numpy, once per bank, not per reset). Stacking
``params_of`` of B scenarios (:meth:`~DualUAVSecureJaxEnv.batch`) and ``jax.vmap`` over it steps B different scenarios
at once; with ``k_max`` they may have different K (each padded with a GD mask, stepping exactly as its own K does).

**What is static.** The number of slots N, the padded K and the :class:`~uav_secure_env.config.EnvConfig` (its
options change the computation's shape, not only its numbers) are part of the environment; everything else is data.

**Floats.** JAX computes in float32 unless ``jax.config.update("jax_enable_x64", True)`` is set before the first
array is made; then the episodes equal the numpy environment's to about 1e-12 (``benchmarks/jax_env.py`` measures
it; ``tests/test_jax_env.py`` checks 1e-9). Observations are float32 either way, as the observation space says;
``DualUAVSecureJaxEnv(observation_dtype=None)`` keeps the computation's type. Grade a float32 episode's plan in the
numpy environment or in x64 (:meth:`Trajectory.plan` says why).

``info`` holds the numpy environment's keys (``slot``, ``scheduled``, the reward's parts and the physics values), and
gymnax's ``step`` adds ``terminated``, ``truncated`` and ``final_observation``. An episode ends ``terminated`` (never
``truncated``) after its N slots, as the numpy environment's; ``Params.max_steps_in_episode`` is N, the horizon.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

try:
    import jax
    import jax.numpy as jnp
    from flax import struct
    from gymnax.environments import environment, spaces
except ImportError as missing:  # the core install has no JAX
    raise ImportError(f"uav_secure_env.jax_env needs the jax extra ({missing.name} is not installed): "
                      f"pip install -e '.[jax]'") from missing

from . import core, physics, transition
from .config import EnvConfig
from .env import DualUAVSecureEnv, observation_bounds, observation_layout
from .randomizer import ScenarioRandomizer
from .scenario import Scenario

__all__ = ["DualUAVSecureJaxEnv", "Params", "State", "Trajectory", "INFO_KEYS", "rollout"]

#: The step's values that ``info`` carries, as the numpy environments' ``info`` (plus ``slot`` and ``scheduled``).
INFO_KEYS = tuple(f.name for f in dataclasses.fields(transition.StepValues))


def _register(cls, meta: tuple[str, ...] = ()) -> None:
    names = [f.name for f in dataclasses.fields(cls)]
    jax.tree_util.register_dataclass(cls, data_fields=[n for n in names if n not in meta], meta_fields=list(meta))


# the transition's dataclasses as pytrees: every number a leaf, but the slot count (a shape) and the configuration
_register(physics.ChannelConstants)
_register(core.StepConstants, meta=("n_slots",))
_register(transition.EnvParams, meta=("config",))
_register(transition.EnvState)


#: The transition's per-slot tables: a bank keeps them as ``[M, ...]`` rows (``e_channel``: ``[3, M, N, K]``), read
#: through ``EnvParams.table_rows``; every other field is stacked per scenario (``[M, 1, ...]``) and gathered.
TABLES = ("e_track", "e_channel", "base_u", "base_j", "base_fixed")


@struct.dataclass
class Params(environment.EnvParams):
    """A bank of M scenarios and gymnax's time limit (N slots by default: an episode ends by itself).

    ``bank`` is :class:`~uav_secure_env.transition.EnvParams` of the M scenarios: each per-environment field stacked
    on a leading axis of M (one environment's ``[1, ...]`` each; of 1 where all M share it), the per-slot
    :data:`TABLES` as M rows in the transition's layout. A step gathers its scenario's fields and reads only the
    table rows of its slot."""

    bank: transition.EnvParams | None = None

    @property
    def size(self) -> int:
        """M, the scenarios in the bank (the rows of its tables: a field all M share is kept once)."""
        return self.bank.e_track.shape[0]


@struct.dataclass
class State(environment.EnvState):
    """gymnax's state: ``time`` (steps taken), ``env`` (the transition's :class:`~uav_secure_env.transition.EnvState`
    of one environment, without a batch axis) and ``scenario`` (the bank row the episode plays)."""

    env: transition.EnvState
    scenario: jax.Array


class DualUAVSecureJaxEnv(environment.Environment[State, Params]):
    """The dual-UAV secure data collection environment as a gymnax ``Environment`` (see the module docstring).

    Args:
        scenario: the default scenario (the paper's); ``default_params`` holds it alone.
        config: the :class:`~uav_secure_env.config.EnvConfig` (static: one per environment object).
        k_max: pad every scenario to this many GDs (default: the scenario's K); the action then has
            ``9 + k_max`` entries (:func:`~uav_secure_env.transition.pad_action` places an action of K GDs in it).
        randomizer: only for the observation bounds (the farthest a draw can reach), as the single environment.
        observation_dtype: the observation's float type, float32 (the space's) or None (the computation's).
    """

    def __init__(self, scenario: Scenario | None = None, config: EnvConfig | dict | None = None,
                 k_max: int | None = None, randomizer: ScenarioRandomizer | None = None,
                 observation_dtype: Any = jnp.float32):
        # the numpy environment checks the scenario and the configuration and bounds the positions (the randomizer's
        # draws of K are this environment's to pad: k_max)
        proto = DualUAVSecureEnv(scenario=scenario, config=config, randomizer=None if randomizer is None else
                                 dataclasses.replace(randomizer, n_gds_range=None))
        self.scenario, self.config = proto.scenario, proto.config
        k = self.scenario.n_gds
        if k_max is not None and (isinstance(k_max, bool) or not isinstance(k_max, (int, np.integer)) or k_max < k):
            raise ValueError(f"k_max: must be an integer >= the scenario's K = {k}, got {k_max!r}")
        self.k_max = int(k_max if k_max is not None else k)
        largest = max(randomizer.n_gds_of(self.scenario)) if randomizer is not None else k
        if largest > self.k_max:
            raise ValueError(f"k_max: must be at least the randomizer's largest K, {largest} (n_gds_range "
                             f"{randomizer.n_gds_range}); got {self.k_max}")
        self.n_slots = self.scenario.n_slots
        self._residual = self.config.residual_to != "none"
        self.layout = observation_layout(self.k_max, self._residual, self.config.observe_scenario)
        self._position_bound = proto._position_bound
        self.observation_dtype = observation_dtype
        proto.close()

    # ------------------------------------------------------------------ parameters
    def params_of(self, scenario: Scenario) -> Params:
        """The parameters of one scenario (a bank of one): its numbers, GD order and heuristic plan as arrays."""
        return self._params([scenario])

    def bank(self, randomizer: ScenarioRandomizer, size: int, seed: int, base: Scenario | None = None,
             jobs: int = 1) -> Params:
        """A bank of ``size`` scenarios drawn from ``randomizer`` around ``base`` (default: this environment's
        scenario) with ``numpy.random.default_rng(seed)``: a reset samples one of them (inside ``jit``). Their rows
        (under ``residual_to`` each with its base's plan, about 80 ms for the searched tour) are built by ``jobs``
        processes (spawned, not forked: the same rows as one). Each process costs a few seconds to start (it imports
        the main module and this package), so more than one pays only for a bank of hundreds of scenarios
        (``benchmarks/session17/bank_jobs.py``)."""
        for name, value in (("size", size), ("jobs", jobs)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
        rng = np.random.default_rng(seed)
        base = self.scenario if base is None else base
        return self._params([randomizer.sample(base, rng) for _ in range(int(size))], int(jobs))

    def batch(self, scenarios: list[Scenario]) -> Params:
        """B scenarios' parameters stacked on a leading axis, for ``jax.vmap(env.reset)(keys, params)`` and
        ``jax.vmap(env.step)(keys, states, actions, params)``: environment i plays scenario i."""
        return jax.tree.map(lambda *leaves: jnp.stack(leaves), *[self.params_of(s) for s in scenarios])

    def _params(self, scenarios: list[Scenario], jobs: int = 1) -> Params:
        for s in scenarios:
            if s.n_slots != self.n_slots:
                raise ValueError(f"scenario: has N = {s.n_slots} slots; this environment is built for "
                                 f"N = {self.n_slots} (a shape): make another environment for it")
            if s.n_gds > self.k_max:
                raise ValueError(f"scenario: has K = {s.n_gds} GDs, more than this environment's k_max = "
                                 f"{self.k_max}; make it with a larger k_max")
        # one tree structure: every row padded (with its GD mask) where any scenario has fewer than k_max GDs
        padded = any(s.n_gds < self.k_max for s in scenarios) or self.k_max != self.scenario.n_gds
        rows = _scenario_rows(scenarios, self.config, self.k_max if padded else None, jobs)
        tables = {name: np.concatenate([getattr(r, name) for r in rows], axis=1 if name == "e_channel" else 0)
                  for name in TABLES if getattr(rows[0], name) is not None}
        stacked = [dataclasses.replace(r, **{name: None for name in tables}) for r in rows]
        bank = jax.tree.map(_stack_rows, *stacked)
        bank = dataclasses.replace(bank, **{name: jnp.asarray(t) for name, t in tables.items()})
        return Params(max_steps_in_episode=self.n_slots, bank=bank)

    @property
    def default_params(self) -> Params:
        return self.params_of(self.scenario)

    # ------------------------------------------------------------------ gymnax API
    def step_env(self, key: jax.Array, state: State, action: jax.Array, params: Params):
        p = _row(params.bank, state.scenario)
        s = jax.tree.map(lambda x: x[None], state.env)
        a = jnp.asarray(action, dtype=p.e_track.dtype)[None]
        new, reward, terminated, values = transition.step(p, s, a)
        obs = transition.observe(p, new, self.layout, self.observation_dtype)[0]
        info = {name: getattr(values, name)[0] for name in INFO_KEYS}
        info["slot"] = state.env.slot + 1
        new_state = State(time=state.time + 1, env=jax.tree.map(lambda x: x[0], new), scenario=state.scenario)
        obs, new_state = self._apply_transition_gradient_policy(obs, new_state)
        return obs, new_state, reward[0], terminated[0], info

    def reset_env(self, key: jax.Array, params: Params):
        index = jax.random.randint(key, (), 0, params.size) if params.size > 1 else jnp.zeros((), jnp.int32)
        p = _row(params.bank, index)
        s = transition.initial_state(p)
        obs = transition.observe(p, s, self.layout, self.observation_dtype)[0]
        return obs, State(time=jnp.zeros((), jnp.int32), env=jax.tree.map(lambda x: x[0], s), scenario=index)

    def get_obs(self, state: State, params: Params | None = None, key: jax.Array | None = None) -> jax.Array:
        params = self.default_params if params is None else params
        p = _row(params.bank, state.scenario)
        return transition.observe(p, jax.tree.map(lambda x: x[None], state.env), self.layout,
                                  self.observation_dtype)[0]

    def is_terminated(self, state: State, params: Params) -> jax.Array:
        return state.env.slot >= self.n_slots

    def is_truncated(self, state: State, params: Params) -> jax.Array:
        """gymnax's time limit, ``params.max_steps_in_episode`` (N by default: the horizon), except on the last slot:
        the mission's end is a true terminal state, ``terminated`` and never ``truncated`` (gymnax's own test would
        flag both there, and a learner that bootstraps on ``truncated`` alone would bootstrap from it), as the
        numpy environments end it. A shorter limit truncates the episodes it cuts."""
        return jnp.logical_and(state.time >= params.max_steps_in_episode,
                               jnp.logical_not(self.is_terminated(state, params)))

    @property
    def name(self) -> str:
        return "DualUAVSecure-v0"

    @property
    def num_actions(self) -> int:
        return 9 + self.k_max

    def action_space(self, params: Params | None = None) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.num_actions,), jnp.float32)

    def observation_space(self, params: Params | None = None) -> spaces.Box:
        low, high = observation_bounds(self.layout, self._position_bound)
        return spaces.Box(jnp.asarray(low), jnp.asarray(high), low.shape, jnp.float32)


def _scenario_rows(scenarios: list[Scenario], config: EnvConfig, k_max: int | None, jobs: int) -> list:
    """:func:`~uav_secure_env.transition.scenario_params` of each scenario, in order, by ``jobs`` spawned processes
    (one: here). Spawned, since this process may already run JAX's threads, which a fork would copy mid-flight."""
    if jobs == 1 or len(scenarios) < 2 * jobs:
        return [transition.scenario_params(s, config, k_max) for s in scenarios]
    import itertools
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(transition.scenario_params, scenarios, itertools.repeat(config),
                             itertools.repeat(k_max), chunksize=max(1, len(scenarios) // (8 * jobs))))


def _stack_rows(*values) -> jax.Array:
    """One field of M scenarios stacked on a leading axis; a field all M share is kept once (a leading axis of 1),
    so that a step takes it without a gather (a randomizer changes the geometry only: the budgets, rotor and channel
    constants are then one row)."""
    rows = np.stack([np.asarray(v) for v in values])
    return jnp.asarray(rows[:1] if (rows == rows[:1]).all() else rows)


def _row(bank: transition.EnvParams, index) -> transition.EnvParams:
    """Scenario ``index`` of a bank as one environment's parameters (B = 1): its per-environment fields gathered (a
    field the bank shares taken as it is), the per-slot tables left whole and pointed at its row (``table_rows``)."""
    tables = {name: getattr(bank, name) for name in TABLES}
    own = jax.tree.map(lambda x: x[0] if x.shape[0] == 1 else x[index],
                       dataclasses.replace(bank, **{name: None for name in TABLES}))
    return dataclasses.replace(own, **tables, table_rows=jnp.reshape(index, (1,)))


@struct.dataclass
class Trajectory:
    """What :func:`rollout` records per step (leading axes ``[T, B]``): the observation after the step (in the
    computation's float type), reward, termination, ``info`` and U's and J's positions during the slot."""

    obs: jax.Array
    reward: jax.Array
    terminated: jax.Array
    info: dict
    u: jax.Array
    j: jax.Array

    def plan(self, i: int):
        """Environment i's played episode as a :class:`~uav_secure_env.plan.Plan` (the first N steps), for
        :func:`~uav_secure_env.plan.score_plan`.

        Grade an x64 episode (``jax.enable_x64``), or play the policy in the numpy environment: in float32 a plan
        that meets a limit exactly (an average power budget spent in full, as the tour heuristics spend it, or
        V_z) breaks it by rounding when :func:`~uav_secure_env.plan.score_plan` checks it in float64 (measured on
        the 35 ``val-wide`` scenarios with the fair tour's own actions: 6 feasible in float32 against 30 in x64 and
        in the numpy environment), although the environment's own penalties are the same in both."""
        from .plan import Plan

        n = self.u.shape[0]
        value = lambda x: np.asarray(x[:n, i], dtype=float)  # noqa: E731
        return Plan(u=value(self.u), j=value(self.j), p_gd=value(self.info["p_gd_w"]), p_j=value(self.info["p_j_w"]),
                    schedule=np.asarray(self.info["scheduled"][:n, i], dtype=int))


def rollout(env: DualUAVSecureJaxEnv, params: Params, actions: jax.Array, key: jax.Array | None = None) -> Trajectory:
    """Play a batch of B environments (``params`` with a leading B axis, :meth:`DualUAVSecureJaxEnv.batch`) from
    their resets through ``actions`` ``[T, B, A]`` (T <= N: no autoreset), compiled as one ``lax.scan`` of a
    ``vmap``-ed step."""
    key = jax.random.key(0) if key is None else key
    return _rollout(env, params, jnp.asarray(actions), key)


def _rollout_fn(env, params, actions, key):
    b = actions.shape[1]
    keys = jax.random.split(key, b)
    _, state = jax.vmap(env.reset_env)(keys, params)

    def one(state, a):
        obs, new, reward, terminated, info = jax.vmap(env.step_env)(keys, state, a, params)
        return new, Trajectory(obs=obs, reward=reward, terminated=terminated, info=info, u=state.env.u,
                               j=state.env.j)

    return jax.lax.scan(one, state, actions)[1]


_rollout = jax.jit(_rollout_fn, static_argnums=0)
