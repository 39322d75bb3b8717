"""PettingZoo parallel environment: the receiver UAV U and the jammer UAV J as two cooperating agents.

Built on :class:`~uav_secure_env.env.DualUAVSecureEnv` (the same physics, projections, penalties and
episode), through its public API only::

    from uav_secure_env.multiagent import parallel_env
    env = parallel_env(scenario=my_scenario)
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .actions import IDX_J_VEL, IDX_P_GD, IDX_P_J, IDX_SCHEDULE, IDX_U_VEL
from .config import EnvConfig
from .env import DualUAVSecureEnv, observation_layout, validated_action
from .plan import Plan
from .randomizer import ScenarioRandomizer
from .scenario import Scenario

__all__ = ["AGENTS", "DualUAVSecureParallelEnv", "agent_observation_layout", "parallel_env"]

AGENTS = ("U", "J")

# Each agent's observation: (name in the agent's vector, slice of the single env's layout, part of it).
# ``None`` takes the whole slice; energy_left is (U hor, U ver, J hor, J ver), power_left is (GDs, J).
_OBSERVED = {
    "U": (("time_left", "time_left", None), ("u", "u", None), ("j", "j", None), ("e_now", "e_now", None),
          ("e_next", "e_next", None), ("u_to_gd", "u_to_gd", None), ("j_to_pu", "j_to_pu", None),
          ("energy_left", "energy_left", slice(0, 2)), ("power_left", "power_left", slice(0, 1)),
          ("rmin_progress", "rmin_progress", None)),
    "J": (("time_left", "time_left", None), ("u", "u", None), ("j", "j", None), ("e_now", "e_now", None),
          ("e_next", "e_next", None), ("u_to_gd", "u_to_gd", None), ("j_to_pu", "j_to_pu", None),
          ("energy_left", "energy_left", slice(2, 4)), ("power_left", "power_left", slice(1, 2))),
}


def _observation_indices(n_gds: int) -> tuple[dict[str, dict[str, slice]], dict[str, np.ndarray]]:
    full = observation_layout(n_gds)
    layouts, indices = {}, {}
    for agent, entries in _OBSERVED.items():
        layout, parts, start = {}, [], 0
        for name, key, part in entries:
            idx = np.arange(full[key].start, full[key].stop)
            if part is not None:
                idx = idx[part]
            layout[name] = slice(start, start + idx.size)
            parts.append(idx)
            start += idx.size
        layouts[agent], indices[agent] = layout, np.concatenate(parts)
    return layouts, indices


def agent_observation_layout(n_gds: int) -> dict[str, dict[str, slice]]:
    """Agent -> (name -> slice of that agent's observation) for K GDs (see the class docstring)."""
    return _observation_indices(n_gds)[0]


class DualUAVSecureParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """Dual-UAV secure data collection with U and J as two agents of a cooperative parallel game.

    ## Description
    The mission of :class:`~uav_secure_env.env.DualUAVSecureEnv` (see its docstring for the physics,
    the projections and the penalties), split between two agents that act at the same time in every
    slot: the receiver UAV ``"U"`` flies and decides whom to collect from and at what power; the
    jammer UAV ``"J"`` flies and sets its jamming power. Their actions are assembled into the single
    environment's action vector and one slot is played, so a joint policy sees exactly the dynamics,
    rewards and episode end of the single-agent environment. The wrapped environment is ``env``.

    ## Agents
    ``possible_agents == ["U", "J"]``; both are live for the whole mission, and ``agents`` becomes
    ``[]`` once it ends (and is ``[]`` before the first ``reset``).

    ## Action spaces
    Both ``Box(-1, 1, float32)``, mapped as the single environment maps its action
    (:mod:`uav_secure_env.actions`; the index there is in brackets):

    | agent | index      | action                                                      | single env |
    |-------|------------|-------------------------------------------------------------|------------|
    | U     | 0, 1, 2    | U's horizontal (disc of V_xy) and vertical velocity          | 0, 1, 2    |
    | U     | 3          | transmit power of the scheduled GD                           | 6          |
    | U     | 4..4+K     | scheduling scores of D_1..D_K and "no GD" (argmax)           | 8..8+K     |
    | J     | 0, 1, 2    | J's horizontal and vertical velocity                         | 3, 4, 5    |
    | J     | 3          | J's jamming power                                            | 7          |

    U's action has K + 5 entries, J's has 4. :meth:`assemble_action` and :meth:`split_action` convert
    between the two forms (exactly, values are copied).

    ## Observation spaces
    Each agent sees a ``Box(float32)`` subset of the single environment's observation (the same
    scaling; bounds copied from its ``observation_space``, so they hold for every scenario and
    randomizer the single environment accepts). :func:`agent_observation_layout` names the slices:

    | slice          | observation                                                | U       | J       |
    |----------------|------------------------------------------------------------|---------|---------|
    | time_left      | fraction of the mission left                               | 1       | 1       |
    | u, j           | U's and J's (x, y, z)                                      | 3 + 3   | 3 + 3   |
    | e_now, e_next  | E's estimated (x, y, z) in this slot and the next          | 3 + 3   | 3 + 3   |
    | u_to_gd        | U's horizontal offset to each GD                           | 2K      | 2K      |
    | j_to_pu        | J's horizontal offset to P                                 | 2       | 2       |
    | energy_left    | own horizontal and vertical energy left (fractions)        | U's 2   | J's 2   |
    | power_left     | own average-power budget left: the GDs' for U, J's for J   | 1       | 1       |
    | rmin_progress  | each GD's secrecy SE so far / (N R_min), capped at 1       | K       | -       |

    U has 18 + 3K entries and J 18 + 2K (the single environment has 21 + 3K). The positions of
    both UAVs, E's estimate and the fixed geometry (GDs, P) are common knowledge: J needs the GDs
    because E's rate depends on the scheduled GD's distance to E, and U needs P because the GD's
    power counts towards the interference at P that both share. Each agent's budgets are private,
    and so is the R_min progress, which only U's scheduling acts on. :meth:`state` is the single
    environment's full observation (``state_space`` is its ``observation_space``), for centralised
    critics. With ``config.residual_to`` both agents' actions correct the heuristic's (as in the single
    environment), and its entries (``base_u``, ``base_j``, ``base_powers``) are in the state only.

    ## Rewards
    Cooperative: both agents receive the team reward, the single environment's reward for the slot
    (``SSE_k[n] / N`` of the scheduled GD minus the penalties). The team return of an episode is the
    single environment's return, which equals ``score_plan(scenario, env.episode_plan()).asse`` when
    no penalty is paid. Each agent's ``info`` is a copy of the single environment's info dict.

    ## Starting state
    As the single environment: slot 1, both UAVs at their initial positions, budgets unspent; with a
    ``randomizer`` every reset draws a new scenario from the wrapped environment's ``np_random``.

    ## Episode end
    Both agents are ``terminated`` after the N-th slot (truncation is passed on, but the single
    environment never truncates); ``agents`` is then ``[]`` and ``step`` raises until ``reset``.

    ## Arguments
    ``parallel_env(scenario=None, config=None, randomizer=None, render_mode=None)``, the arguments of
    :class:`~uav_secure_env.env.DualUAVSecureEnv`. ``reset(seed, options)`` seeds the wrapped
    environment (its ``np_random`` is the only source of randomness, so a seed makes the episode
    reproducible) and passes on the options ``"scenario"`` and ``"config"``; other option keys are
    ignored, as PettingZoo's API test expects. A missing or unknown agent in the actions dict, an
    action of the wrong shape, or a non-finite action raises ``ValueError`` naming the agent.

    ## Version history
    * v0: initial version.
    """

    metadata = {"render_modes": list(DualUAVSecureEnv.metadata["render_modes"]), "name": "dual_uav_secure_v0",
                "is_parallelizable": True, "render_fps": DualUAVSecureEnv.metadata["render_fps"]}

    def __init__(self, scenario: Scenario | dict | None = None, config: EnvConfig | dict | None = None,
                 randomizer: ScenarioRandomizer | None = None, render_mode: str | None = None):
        self.env = DualUAVSecureEnv(scenario=scenario, config=config, randomizer=randomizer, render_mode=render_mode)
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        k = self.env.scenario.n_gds
        self._n_gds = k
        self._action_size = self.env.action_space.shape[0]
        self._layouts, self._obs_index = _observation_indices(k)
        full = self.env.observation_space
        self.state_space = full
        self.observation_spaces = {a: spaces.Box(full.low[self._obs_index[a]], full.high[self._obs_index[a]],
                                                 dtype=np.float32) for a in self.possible_agents}
        self.action_spaces = {"U": spaces.Box(-1.0, 1.0, (k + 5,), dtype=np.float32),
                              "J": spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)}
        self._state: np.ndarray | None = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent) -> str:
        if agent not in self.possible_agents:
            raise ValueError(f"agent {agent!r}: unknown; the agents are {self.possible_agents}")
        return agent

    # ------------------------------------------------------------------ actions
    def assemble_action(self, actions: Mapping[str, Any]) -> np.ndarray:
        """The single environment's action (float64) for U's and J's actions, after validating them."""
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions: expected a dict keyed by agent ({self.possible_agents}), "
                             f"got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise ValueError(f"actions: unknown agent(s) {unknown}; the agents are {self.possible_agents}")
        missing = [a for a in self.possible_agents if a not in actions]
        if missing:
            raise ValueError(f"actions: missing an action for agent(s) {missing}")
        a = {agent: self._check_action(agent, actions[agent]) for agent in self.possible_agents}
        full = np.empty(self._action_size)
        full[IDX_U_VEL] = a["U"][0:3]
        full[IDX_P_GD] = a["U"][3]
        full[IDX_SCHEDULE:] = a["U"][4:]
        full[IDX_J_VEL] = a["J"][0:3]
        full[IDX_P_J] = a["J"][3]
        return full

    def split_action(self, action) -> dict[str, np.ndarray]:
        """U's and J's actions (float64) for a single-environment action (e.g. from ``PlanPolicy``)."""
        a = np.asarray(action, dtype=float)
        if a.shape != (self._action_size,):
            raise ValueError(f"action: expected shape ({self._action_size},), got {a.shape}")
        u = np.concatenate([a[IDX_U_VEL], a[IDX_P_GD:IDX_P_GD + 1], a[IDX_SCHEDULE:]])
        j = np.concatenate([a[IDX_J_VEL], a[IDX_P_J:IDX_P_J + 1]])
        return {"U": u, "J": j}

    def _check_action(self, agent: str, value) -> np.ndarray:
        """The single environment's action check (shape, finiteness), naming the agent; it clips later."""
        try:
            validated_action(value, self.action_spaces[agent].shape)
        except ValueError as exc:
            raise ValueError(f"actions[{agent!r}]: {str(exc).removeprefix('action: ')}") from None
        return np.asarray(value, dtype=float)

    # ------------------------------------------------------------------ PettingZoo API
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options: expected a dict or None, got {type(options).__name__}")
        # keys other than 'scenario' and 'config' are ignored, not refused as by the single env: PettingZoo's own
        # api tests reset with options={"options": 1} and expect no error
        passed = {key: value for key, value in (options or {}).items() if key in ("scenario", "config")}
        obs, info = self.env.reset(seed=seed, options=passed or None)
        self.agents = list(self.possible_agents)
        self._state = obs
        return self._observations(obs), {agent: dict(info) for agent in self.agents}

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called before reset() or after the episode ended; call reset()")
        full = self.assemble_action(actions)
        obs, reward, terminated, truncated, info = self.env.step(full)
        self._state = obs
        agents = self.agents
        observations = self._observations(obs)
        rewards = {agent: float(reward) for agent in agents}
        terminations = {agent: bool(terminated) for agent in agents}
        truncations = {agent: bool(truncated) for agent in agents}
        infos = {agent: dict(info) for agent in agents}
        if terminated or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        return {agent: obs[self._obs_index[agent]] for agent in self.possible_agents}

    def state(self) -> np.ndarray:
        """The single environment's latest full observation (in ``state_space``)."""
        if self._state is None:
            raise RuntimeError("state() called before reset()")
        return self._state.copy()

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()

    # ------------------------------------------------------------------ results
    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode."""
        return self.env.scenario

    def episode_plan(self) -> Plan:
        """The finished episode as a :class:`~uav_secure_env.plan.Plan` (raises if it has not ended)."""
        return self.env.episode_plan()


def parallel_env(**kwargs) -> DualUAVSecureParallelEnv:
    """Make the parallel environment (PettingZoo convention); the keyword arguments of the class."""
    return DualUAVSecureParallelEnv(**kwargs)
