"""Gymnasium environment: both UAVs, slot by slot, on the paper's physics."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import actions, budgets, core, float_step
from .core import SCENARIO_FEATURE_BOUND, SCENARIO_FEATURES
from .config import EnvConfig
from .plan import Plan
from .randomizer import ScenarioRandomizer
from .scenario import Scenario, is_seed, real_numbers

__all__ = ["DualUAVSecureEnv", "observation_bounds", "observation_layout", "validated_action"]


def observation_bounds(layout: dict[str, slice], position_bound: float) -> tuple[np.ndarray, np.ndarray]:
    """The observation space's ``(low, high)`` (float32) for ``layout``: fractions in their ranges, positions and
    offsets within ``position_bound`` (the single environment's ``_position_extent``)."""
    size = max(s.stop for s in layout.values())
    low = np.full(size, -position_bound)
    high = np.full(size, position_bound)
    for name, lo in (("time_left", 0.0), ("energy_left", -1.0), ("power_left", 0.0), ("rmin_progress", 0.0),
                     ("base_powers", -1.0), ("gd_present", 0.0)):
        if name in layout:
            low[layout[name]], high[layout[name]] = lo, 1.0
    if "scenario" in layout:
        low[layout["scenario"]], high[layout["scenario"]] = -SCENARIO_FEATURE_BOUND, SCENARIO_FEATURE_BOUND
    return low.astype(np.float32), high.astype(np.float32)


def observation_layout(n_gds: int, residual: bool = False, scenario: bool = False) -> dict[str, slice]:
    """Name -> slice of the observation vector for K GDs (see the class docstring); ``residual``: with the
    heuristic's entries of ``EnvConfig.residual_to``; ``scenario``: with those of ``EnvConfig.observe_scenario``."""
    sizes = [("time_left", 1), ("u", 3), ("j", 3), ("e_now", 3), ("e_next", 3), ("u_to_gd", 2 * n_gds),
             ("j_to_pu", 2), ("energy_left", 4), ("power_left", 2), ("rmin_progress", n_gds)]
    if residual:
        sizes += [("base_u", 3), ("base_j", 3), ("base_powers", 2)]
    if scenario:
        sizes += [("gd_present", n_gds), ("scenario", len(SCENARIO_FEATURES))]
    layout, start = {}, 0
    for name, size in sizes:
        layout[name] = slice(start, start + size)
        start += size
    return layout


class DualUAVSecureEnv(gym.Env):
    """Secure data collection by a receiver UAV U and a jammer UAV J in an underlay cognitive radio.

    ## Description
    U collects confidential data from K ground devices (GDs) while J jams a flying eavesdropper E
    whose position is known only within a radius r_E of a straight estimated track. Interference at
    the primary user P must stay below Gamma; both rotary-wing UAVs have propulsion-power budgets.
    One step is one slot of ``delta_t`` seconds; an episode is the N = T / delta_t slots of the
    mission. The objective is the average secrecy spectral efficiency (ASSE, p01a) of the paper
    ``shared/paper/dual_uav_secure_underlay.tex``, computed by :mod:`uav_secure_env.physics`.

    ## Action space
    ``Box(-1, 1, (9 + K,), float32)``, mapped inside the environment (:mod:`uav_secure_env.actions`):

    | index    | action                                                               | range          |
    |----------|----------------------------------------------------------------------|----------------|
    | 0, 1     | U's horizontal velocity for the move to slot n+1 (radially clipped)  | disc of V_xy   |
    | 2        | U's vertical velocity                                                | [-V_z, V_z]    |
    | 3, 4, 5  | the same for J                                                       |                |
    | 6        | transmit power of the scheduled GD in slot n                         | [0, P_K^max]   |
    | 7        | J's jamming power in slot n                                          | [0, P_J^max]   |
    | 8..8+K   | scheduling scores of D_1..D_K and "no GD"; the argmax is scheduled   | argmax         |

    Out-of-range values are clipped to [-1, 1]. Kinematics are hard by construction: after the
    speed limits, the next position is projected so that the final position stays reachable in the
    remaining intervals and the altitude stays in [H_min, H_max]; the last move lands exactly on
    q^F. The average power budgets (p01b, p01f) are enforced by projection too: a slot's power is
    capped by what is left of ``N * P_ave``. With ``config.enforce_budgets`` the four propulsion
    budgets (p01d, p01e) and the interference limit (IT) are projected onto as well
    (:mod:`uav_secure_env.budgets`): a move is shortened where it would leave too little energy to
    reach q^F, and both transmit powers are scaled down where they would put more than Gamma at P.
    The velocity of the last step is ignored (there is no move after slot N). With
    ``config.residual_to="tour"`` the action is a correction to the loitering-tour heuristic's action
    (:func:`~uav_secure_env.core.residual_action`): zeros replay :func:`~uav_secure_env.policies.tour_plan`
    (with ``"tour-climb"``, ``tour_plan(climb=True)``).

    ## Observation space
    ``Box(float32)`` of size 21 + 3K, 29 + 3K with ``residual_to``, 11 + K more with ``observe_scenario``
    (positions relative to the origin, divided by
    ``config.position_scale_m``; altitudes mapped so that [H_min, H_max] is [-1, 1]):

    | slice          | observation                                                        | range        |
    |----------------|--------------------------------------------------------------------|--------------|
    | time_left      | (N - n) / (N - 1), one at slot 1 and zero at slot N                 | [0, 1]       |
    | u, j           | U's and J's (x, y, z)                                              | scaled       |
    | e_now, e_next  | E's estimated (x, y, z) in this slot and the next                  | scaled       |
    | u_to_gd        | U's horizontal offset to each GD, (x_U - x_k, y_U - y_k)           | scaled       |
    | j_to_pu        | J's horizontal offset to P                                         | scaled       |
    | energy_left    | fraction of U's and J's horizontal and vertical energy left        | [-1, 1]      |
    | power_left     | fraction of the GDs' and J's average-power budget left             | [0, 1]       |
    | rmin_progress  | each GD's secrecy SE so far divided by N R_min, capped at 1        | [0, 1]       |
    | base_u, base_j | with ``residual_to``: the heuristic's next position minus the UAV's | scaled       |
    | base_powers    | with ``residual_to``: the heuristic's GD and J power action entries  | [-1, 1]      |
    | gd_present     | with ``observe_scenario``: 1 per GD (0 for a compiled env's padded GD) | [0, 1]      |
    | scenario       | with ``observe_scenario``: Gamma, budgets, T, powers, R_min, r_E     | [-10, 10]    |

    ``scenario``'s ten numbers are :data:`uav_secure_env.core.SCENARIO_FEATURES` (each relative to Table III's).
    The GDs of ``u_to_gd`` and ``rmin_progress`` (and the scheduling scores of the action) come in
    ``config.gd_order``: the scenario's numbering by default, or by ascending x.
    The ``scaled`` entries are bounded by the farthest reachable position, so the Box is finite.
    ``observation_layout(K)`` gives the slices by name.

    ## Rewards
    Per slot: ``SSE_k[n] / N`` of the scheduled GD (the secrecy-SE lower bound of the paper's
    objective) minus penalties for an interference excess at P, a propulsion-budget overrun, a
    minimum-distance breach and, in the last step, R_min shortfalls (weights in
    :class:`~uav_secure_env.config.EnvConfig`). A penalty-free episode's undiscounted return equals
    ``score_plan(scenario, env.episode_plan()).asse`` exactly (to floating-point rounding). ``info``
    carries ``sse``, ``sse_exact``, ``rate_u``, ``rate_u_expected``, ``rate_e``, ``interference_w``,
    the propulsion powers ``p_hor_u_w``, ``p_ver_u_w``, ``p_hor_j_w``, ``p_ver_j_w``, the applied
    ``p_gd_w``, ``p_j_w`` and ``scheduled`` GD, ``reward_sse`` and each ``penalty_*`` term.

    ## Starting state
    Slot 1 with U and J at their initial positions (Table III) and all budgets unspent. With a
    ``randomizer``, every reset draws a new scenario (GD layout, E's track, P) from ``np_random``.

    ## Episode end
    ``terminated`` (and ``truncated=False``) after the N-th slot: the end of the mission is a true
    terminal state, with nothing to bootstrap from. The horizon is the scenario's N
    (``env.unwrapped.scenario.n_slots``, 40 for Table III), which varies with the scenario, so the
    registered spec has no ``max_episode_steps`` (``gym.make`` adds no ``TimeLimit``) and nothing in
    the environment truncates. A time limit shorter than N (``gym.make(..., max_episode_steps=M)``)
    truncates as usual.

    ## Arguments
    ``gymnasium.make("DualUAVSecure-v0", scenario=None, config=None, randomizer=None, render_mode=None)``

    * ``scenario``: a :class:`~uav_secure_env.scenario.Scenario` (default: the paper's Table III).
    * ``config``: an :class:`~uav_secure_env.config.EnvConfig` or a dict of its fields.
    * ``randomizer``: a :class:`~uav_secure_env.randomizer.ScenarioRandomizer` for generalisation.
    * ``render_mode``: ``"rgb_array"`` (top view and altitude over time as a uint8 image) or ``"human"``.

    ``reset(options={"scenario": ..., "config": {...}})`` swaps the scenario (same K) or updates
    the config. The finished episode is available as a :class:`~uav_secure_env.plan.Plan` through
    :meth:`episode_plan`. Making the environment only builds its spaces; the episode, and the residual
    base it corrects (``EnvConfig.residual_to``), start at the first ``reset()``, and a ``step()``
    before it raises.

    ## Version history
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: Scenario | None = None, config: EnvConfig | dict | None = None,
                 randomizer: ScenarioRandomizer | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.scenario = Scenario.paper_default() if scenario is None else _as_scenario(scenario)
        self.config = _as_config(config, EnvConfig())
        if randomizer is not None and not isinstance(randomizer, ScenarioRandomizer):
            raise ValueError(f"randomizer: expected a ScenarioRandomizer or None, got {type(randomizer).__name__}")
        self.randomizer = randomizer
        k = self.scenario.n_gds
        if randomizer is not None and randomizer.n_gds_of(self.scenario) != (k,):
            raise ValueError(f"randomizer.n_gds_range: draws K in {randomizer.n_gds_range}, but this environment's "
                             f"spaces are fixed by K = {k}; play each K in its own environment, or use the JAX "
                             f"environment with k_max (uav_secure_env.jax_env)")
        self._layout = observation_layout(k, self.config.residual_to != "none", self.config.observe_scenario)
        self.action_space = spaces.Box(-1.0, 1.0, (actions.action_size(k),), dtype=np.float32)
        self._position_bound = self._position_extent(self.scenario)
        if randomizer is not None:
            widest = randomizer.max_abs_coordinate_m(self.scenario)
            self._position_bound = max(self._position_bound, self._position_extent(self.scenario, widest))
        low, high = self._observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._figure = None
        self._geometry, self._geometry_of = None, None  # built at a reset (float_step.geometry), kept per scenario
        self._set_scenario(self.scenario)
        self._check_budget_projection()
        self._state = None  # the episode (its state and history) starts at reset(), with the geometry and base it needs

    def _check_budget_projection(self) -> None:
        """``enforce_budgets`` holds the horizontal budget only for rotors whose power is convex above its minimum."""
        if not self.config.enforce_budgets:
            return
        c = self._c
        for uav, rotor in (("u", c.rotor_u), ("j", c.rotor_j)):
            if not budgets.horizontal_power_is_convex_above_minimum(rotor, c.v_xy_max):
                raise ValueError(f"config.enforce_budgets: {uav.upper()}'s horizontal propulsion power is not convex "
                                 f"between its least-power speed and V_xy, so the budget projection cannot hold "
                                 f"p01d; turn it off for this scenario's rotor constants")

    # ------------------------------------------------------------------ scenario handling
    def _position_extent(self, s: Scenario, max_abs_coordinate: float | None = None) -> float:
        """Largest |value| that any scaled position entry of the observation can take in ``s``.

        Every position is within reach ``(N - 1) delta_t V_xy`` of a scenario point, and offsets
        (U to a GD, J to P) add two such coordinates, hence the factor 2.
        """
        if max_abs_coordinate is None:
            points = [np.abs(s.gd_xy_m).max(), np.abs(s.pu_xy_m).max()]
            points += [np.abs(getattr(s, f"{a}_{b}_m")[:2]).max() for a in "uje" for b in ("start", "end")]
            max_abs_coordinate = max(points)
        reach = (s.n_slots - 1) * s.slot_s * s.v_xy_max_mps
        z_mid, z_half = (s.h_max_m + s.h_min_m) / 2.0, (s.h_max_m - s.h_min_m) / 2.0
        z_extent = max(abs(s.e_start_m[2] - z_mid), abs(s.e_end_m[2] - z_mid)) / z_half
        return max(2.0 * (max_abs_coordinate + reach) / self.config.position_scale_m, z_extent, 1.0)

    def _observation_bounds(self):
        return observation_bounds(self._layout, self._position_bound)

    def _set_scenario(self, s: Scenario) -> None:
        if s.n_gds != self.scenario.n_gds:
            raise ValueError(f"options['scenario']: has K = {s.n_gds} GDs; this environment's spaces are built "
                             f"for K = {self.scenario.n_gds}; make a new environment instead")
        if self._position_extent(s) > self._position_bound * (1 + 1e-12):
            raise ValueError("options['scenario']: reaches farther than this environment's observation bounds "
                             "allow; make a new environment with it (or raise config.position_scale_m)")
        self.scenario = s
        self._c = core.StepConstants.of(s)

    def _reset_state(self) -> None:
        g, s, cfg = self._geometry, self.scenario, self.config
        if g is None or self._geometry_of[0] is not s or self._geometry_of[1] != cfg.gd_order:
            # one geometry (and heuristic plan) per scenario and GD order, built at its first reset
            g = float_step.geometry(s, self._c, cfg, core.residual_base(s, cfg))
            self._geometry, self._geometry_of = g, (s, cfg.gd_order)
        self._state = float_step.initial_state(g)
        self._hist_u, self._hist_j, self._hist_p, self._hist_k = [], [], [], []

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options: expected a dict with the keys 'scenario' and/or 'config', or None; got "
                             f"{type(options).__name__}")
        if seed is not None and not is_seed(seed):
            raise ValueError(f"seed: expected an integer >= 0 or None, got {seed!r}")
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario", "config"})
        if unknown:
            raise ValueError(f"options: unknown keys {unknown}; allowed are 'scenario' and 'config'")
        if "config" in options:
            config = _as_config(options["config"], self.config)
            if config.position_scale_m != self.config.position_scale_m:
                raise ValueError("options['config'].position_scale_m: fixed when the environment is made (it sets "
                                 "the observation bounds); make a new environment to change it")
            if config.residual_to != self.config.residual_to:
                raise ValueError("options['config'].residual_to: fixed when the environment is made (it changes "
                                 "what an action means); make a new environment to change it")
            if config.observe_scenario != self.config.observe_scenario:
                raise ValueError("options['config'].observe_scenario: fixed when the environment is made (it changes "
                                 "the observation's size); make a new environment to change it")
            self.config = config
        if "scenario" in options:
            self._set_scenario(_as_scenario(options["scenario"]))
        elif self.randomizer is not None:
            self._set_scenario(self.randomizer.sample(self.scenario, self.np_random))
        if "scenario" in options or "config" in options:
            self._check_budget_projection()
        self._reset_state()
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._reset_info()

    def step(self, action):
        if self._state is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        if self._state.slot >= self._c.n_slots:
            raise RuntimeError("step() called after the episode ended; call reset()")
        a = validated_action(action, self.action_space.shape)
        before = self._state
        self._state, reward, terminated, info, (p_gd, p_j, k) = float_step.step(self._geometry, self.config, before, a)
        self._hist_u.append(before.u)
        self._hist_j.append(before.j)
        self._hist_p.append((p_gd, p_j))
        self._hist_k.append(k)
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(terminated), False, info

    def _reset_info(self) -> dict[str, Any]:
        return {"slot": 1}

    def _observation(self) -> np.ndarray:
        return float_step.observe(self._geometry, self.config, self._state)

    # ------------------------------------------------------------------ results and rendering
    @property
    def slot(self) -> int:
        """Number of slots already played (0 before and after reset, N when the episode has ended)."""
        return 0 if self._state is None else self._state.slot

    def episode_plan(self) -> Plan:
        """The finished episode as a :class:`Plan` (raises if the episode has not ended)."""
        if self.slot < self.scenario.n_slots:
            raise RuntimeError(f"episode_plan: the episode has played {self.slot} of {self.scenario.n_slots} "
                               f"slots")
        p = np.array(self._hist_p)
        return Plan(u=np.array(self._hist_u), j=np.array(self._hist_j), p_gd=p[:, 0], p_j=p[:, 1],
                    schedule=np.array(self._hist_k, dtype=np.int64))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .rendering import draw_episode  # matplotlib is imported only when rendering

        state = self._state
        if state is None:
            raise RuntimeError("render() called before reset(); call reset() first")
        ended = state.slot >= self.scenario.n_slots
        u = np.array(self._hist_u + ([] if ended else [state.u])).reshape(-1, 3)
        j = np.array(self._hist_j + ([] if ended else [state.j])).reshape(-1, 3)
        image, self._figure = draw_episode(self.scenario, u, j, np.array(self._hist_k, dtype=np.int64), self._figure,
                                           human=self.render_mode == "human", fps=self.metadata["render_fps"])
        return image if self.render_mode == "rgb_array" else None

    def close(self):
        if self._figure is not None:
            from .rendering import close_figure

            close_figure(self._figure)
            self._figure = None


def _as_scenario(value) -> Scenario:
    if isinstance(value, Scenario):
        return value
    if isinstance(value, dict):
        return Scenario.from_dict(value)
    raise ValueError(f"scenario: expected a Scenario or a dict of its fields, got {type(value).__name__}")


def _as_config(value, base: EnvConfig) -> EnvConfig:
    if value is None:
        return base
    if isinstance(value, EnvConfig):
        return value
    if isinstance(value, dict):
        return base.replace(**value)
    raise ValueError(f"config: expected an EnvConfig or a dict of its fields, got {type(value).__name__}")


def validated_action(action, shape: tuple[int, ...]) -> list[float]:
    """The action as a list of floats clipped to [-1, 1]; a wrong shape, a non-number (:func:`real_numbers`) or a
    non-finite entry is a ValueError."""
    a = real_numbers(action, "action")
    if a.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {a.shape}")
    values = a.tolist()
    total = sum(values)
    if total - total != 0.0 and not all(map(math.isfinite, values)):  # the sum is finite when every entry is
        bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
        raise ValueError(f"action: must be finite, got NaN or inf at index {bad}")
    return [v if -1.0 <= v <= 1.0 else (1.0 if v > 1.0 else -1.0) for v in values]
