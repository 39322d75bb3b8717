"""Gymnasium environment: both UAVs, slot by slot, on the paper's physics."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import actions, physics
from .config import EnvConfig
from .plan import Plan, tolerance
from .randomizer import ScenarioRandomizer
from .scenario import Scenario

__all__ = ["DualUAVSecureEnv", "observation_layout"]

_PAIRS = (("u", "j"), ("u", "e"), ("j", "e"))
_BUDGETS = ("u_hor", "u_ver", "j_hor", "j_ver")


def observation_layout(n_gds: int) -> dict[str, slice]:
    """Name -> slice of the observation vector for K GDs (see the class docstring)."""
    sizes = [("time_left", 1), ("u", 3), ("j", 3), ("e_now", 3), ("e_next", 3), ("u_to_gd", 2 * n_gds),
             ("j_to_pu", 2), ("energy_left", 4), ("power_left", 2), ("rmin_progress", n_gds)]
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
    capped by what is left of ``N * P_ave``. The velocity of the last step is ignored (there is no
    move after slot N).

    ## Observation space
    ``Box(float32)`` of size 21 + 3K (positions relative to the origin, divided by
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
    ``terminated`` after the N-th slot. There is no truncation inside the environment; the
    registered ``max_episode_steps`` is only a safety net far above any N.

    ## Arguments
    ``gymnasium.make("DualUAVSecure-v0", scenario=None, config=None, randomizer=None, render_mode=None)``

    * ``scenario``: a :class:`~uav_secure_env.scenario.Scenario` (default: the paper's Table III).
    * ``config``: an :class:`~uav_secure_env.config.EnvConfig` or a dict of its fields.
    * ``randomizer``: a :class:`~uav_secure_env.randomizer.ScenarioRandomizer` for generalisation.
    * ``render_mode``: ``"rgb_array"`` (top view and altitude over time as a uint8 image) or ``"human"``.

    ``reset(options={"scenario": ..., "config": {...}})`` swaps the scenario (same K) or updates
    the config. The finished episode is available as a :class:`~uav_secure_env.plan.Plan` through
    :meth:`episode_plan`.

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
        self.randomizer = randomizer
        k = self.scenario.n_gds
        self._layout = observation_layout(k)
        self.action_space = spaces.Box(-1.0, 1.0, (actions.action_size(k),), dtype=np.float32)
        self._position_bound = self._position_extent(self.scenario)
        if randomizer is not None:
            widest = randomizer.max_abs_coordinate_m(self.scenario)
            self._position_bound = max(self._position_bound, self._position_extent(self.scenario, widest))
        low, high = self._observation_bounds()
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._figure = None
        self._set_scenario(self.scenario)
        self._reset_state()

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
        lay = self._layout
        size = lay["rmin_progress"].stop
        low = np.full(size, -self._position_bound)
        high = np.full(size, self._position_bound)
        for name, lo in (("time_left", 0.0), ("energy_left", -1.0), ("power_left", 0.0), ("rmin_progress", 0.0)):
            low[lay[name]], high[lay[name]] = lo, 1.0
        return low.astype(np.float32), high.astype(np.float32)

    def _set_scenario(self, s: Scenario) -> None:
        if s.n_gds != self.scenario.n_gds:
            raise ValueError(f"options['scenario']: has K = {s.n_gds} GDs; this environment's spaces are built "
                             f"for K = {self.scenario.n_gds}; make a new environment instead")
        if self._position_extent(s) > self._position_bound * (1 + 1e-12):
            raise ValueError("options['scenario']: reaches farther than this environment's observation bounds "
                             "allow; make a new environment with it (or raise config.position_scale_m)")
        self.scenario = s
        n = s.n_slots
        self._u_start, self._u_end = s.endpoints("u")
        self._j_start, self._j_end = s.endpoints("j")
        self._e_track = s.e_track
        self._power_totals = np.array([n * s.p_gd_avg_w, n * s.p_j_avg_w])
        self._energy_totals = (n - 1) * np.array([s.u_hor_budget_w, s.u_ver_budget_w, s.j_hor_budget_w,
                                                  s.j_ver_budget_w])
        self._energy_norm = (n - 1) * np.maximum(self._energy_totals / (n - 1), 1.0)
        # allowances shared with score_plan, so that a penalty is paid exactly when a constraint fails
        averages = self._energy_totals / (n - 1)
        self._energy_allowed = (n - 1) * np.array([b + tolerance(b, "propulsion") for b in averages])
        self._tol_it = tolerance(s.gamma_w, "interference")
        self._tol_dist = tolerance(s.d_min_m, "length")
        self._tol_rmin = tolerance(s.r_min_bps_hz, "rate")
        self._rotor_u, self._rotor_j = s.rotor("u"), s.rotor("j")

    def _reset_state(self) -> None:
        n = self.scenario.n_slots
        self._slot = 0  # 0-based index of the current slot
        self._u = self._u_start.copy()
        self._j = self._j_start.copy()
        self._energy = np.zeros(4)  # W x slots spent: U hor, U ver, J hor, J ver
        self._power_spent = np.zeros(2)  # W x slots: GDs, J
        self._gd_sse = np.zeros(self.scenario.n_gds)  # sum over slots of each GD's SSE
        self._hist_u = np.zeros((n, 3))
        self._hist_j = np.zeros((n, 3))
        self._hist_p = np.zeros((n, 2))
        self._hist_k = np.full(n, -1, dtype=np.int64)
        self._hist_sse = np.zeros(n)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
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
            self.config = config
        if "scenario" in options:
            self._set_scenario(_as_scenario(options["scenario"]))
        elif self.randomizer is not None:
            self._set_scenario(self.randomizer.sample(self.scenario, self.np_random))
        self._reset_state()
        if self.render_mode == "human":
            self.render()
        return self._observation(), self._reset_info()

    def step(self, action):
        s, cfg = self.scenario, self.config
        n_slots, n = s.n_slots, self._slot
        if n >= n_slots:
            raise RuntimeError("step() called after the episode ended; call reset()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action: must be finite (got NaN or inf)")
        v_u, v_j, p_gd, p_j, k = actions.decode_action(s, a)
        k = int(k)
        p_gd = float(actions.cap_power(p_gd, self._power_spent[0], self._power_totals[0])) if k >= 0 else 0.0
        p_j = float(actions.cap_power(p_j, self._power_spent[1], self._power_totals[1]))
        e_now = self._e_track[n]
        out = physics.slot_outcome(s, self._u, self._j, e_now, p_gd, p_j, k)
        sse = float(out.sse)
        interference = float(out.interference)
        penalty_it = 0.0
        if interference > s.gamma_w + self._tol_it:
            penalty_it = cfg.it_penalty * (interference / s.gamma_w - 1.0) / n_slots
        penalty_dist = 0.0
        if s.d_min_m > 0.0:
            pos = {"u": self._u, "j": self._j, "e": e_now}
            dist = [float(np.linalg.norm(pos[a_] - pos[b_])) for a_, b_ in _PAIRS]
            breach = sum(1.0 - d / s.d_min_m for d in dist if d < s.d_min_m - self._tol_dist)
            penalty_dist = cfg.distance_penalty * breach / n_slots
        # record slot n, then move to slot n + 1
        self._hist_u[n], self._hist_j[n] = self._u, self._j
        self._hist_p[n] = p_gd, p_j
        self._hist_k[n] = k
        self._hist_sse[n] = sse
        self._power_spent += (p_gd, p_j)
        if k >= 0:
            self._gd_sse[k] += sse
        powers = np.zeros(4)
        if n < n_slots - 1:
            left = n_slots - 2 - n
            self._u, powers[0], powers[1] = self._move(self._u, v_u, self._u_end, left, "u")
            self._j, powers[2], powers[3] = self._move(self._j, v_j, self._j_end, left, "j")
        over_before = self._energy > self._energy_allowed
        overrun_before = np.where(over_before, self._energy - self._energy_totals, 0.0)
        self._energy += powers
        over_now = self._energy > self._energy_allowed
        overrun_growth = np.where(over_now, self._energy - self._energy_totals, 0.0) - overrun_before
        penalty_energy = cfg.energy_penalty * float(np.sum(overrun_growth / self._energy_norm))
        self._slot = n + 1
        terminated = self._slot >= n_slots
        penalty_rmin = 0.0
        if terminated and s.r_min_bps_hz > 0.0:
            average = self._gd_sse / n_slots
            short = average < s.r_min_bps_hz - self._tol_rmin
            penalty_rmin = cfg.rmin_penalty * float(np.sum(np.where(short, 1.0 - average / s.r_min_bps_hz, 0.0)))
        reward_sse = sse / n_slots
        reward = reward_sse - penalty_it - penalty_dist - penalty_energy - penalty_rmin
        info = {"slot": n + 1, "sse": sse, "sse_exact": float(out.sse_exact), "rate_u": float(out.rate_u),
                "rate_u_expected": float(out.rate_u_expected), "rate_e": float(out.rate_e),
                "interference_w": interference, "p_hor_u_w": float(powers[0]), "p_ver_u_w": float(powers[1]),
                "p_hor_j_w": float(powers[2]), "p_ver_j_w": float(powers[3]), "p_gd_w": p_gd, "p_j_w": p_j,
                "scheduled": k, "reward_sse": reward_sse, "penalty_it": penalty_it, "penalty_distance": penalty_dist,
                "penalty_energy": penalty_energy, "penalty_rmin": penalty_rmin}
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), bool(terminated), False, info

    def _move(self, pos, velocity, target, intervals_left, uav):
        s = self.scenario
        dt = s.slot_s
        xy = actions.project_horizontal(pos[:2], pos[:2] + velocity[:2] * dt, target[:2], s.v_xy_max_mps * dt,
                                        intervals_left)
        z = actions.project_vertical(pos[2], pos[2] + velocity[2] * dt, target[2], s.v_z_max_mps * dt,
                                     intervals_left, s.h_min_m, s.h_max_m)
        new = np.array([xy[0], xy[1], float(z)])
        speed = float(np.hypot(new[0] - pos[0], new[1] - pos[1])) / dt
        rotor = self._rotor_u if uav == "u" else self._rotor_j
        p_hor = float(physics.propulsion_power_horizontal(speed, **rotor))
        p_ver = float(physics.propulsion_power_vertical((new[2] - pos[2]) / dt, weight=s.weight(uav)))
        return new, p_hor, p_ver

    def _reset_info(self) -> dict[str, Any]:
        return {"slot": 1}

    def _observation(self) -> np.ndarray:
        s, lay = self.scenario, self._layout
        n_slots = s.n_slots
        n = min(self._slot, n_slots - 1)
        scale = self.config.position_scale_m
        z_mid, z_half = (s.h_max_m + s.h_min_m) / 2.0, (s.h_max_m - s.h_min_m) / 2.0

        def pos(p):
            return np.array([p[0] / scale, p[1] / scale, (p[2] - z_mid) / z_half])

        obs = np.empty(lay["rmin_progress"].stop)
        obs[lay["time_left"]] = (n_slots - 1 - min(self._slot, n_slots - 1)) / (n_slots - 1)
        obs[lay["u"]] = pos(self._u)
        obs[lay["j"]] = pos(self._j)
        obs[lay["e_now"]] = pos(self._e_track[n])
        obs[lay["e_next"]] = pos(self._e_track[min(n + 1, n_slots - 1)])
        obs[lay["u_to_gd"]] = ((self._u[:2] - s.gd_xy) / scale).ravel()
        obs[lay["j_to_pu"]] = (self._j[:2] - s.pu_xy) / scale
        obs[lay["energy_left"]] = np.clip(1.0 - self._energy / self._energy_norm, -1.0, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.where(self._power_totals > 0, 1.0 - self._power_spent / self._power_totals, 0.0)
        obs[lay["power_left"]] = np.clip(left, 0.0, 1.0)
        target = n_slots * s.r_min_bps_hz
        obs[lay["rmin_progress"]] = np.minimum(self._gd_sse / target, 1.0) if target > 0 else 1.0
        return obs.astype(np.float32)

    # ------------------------------------------------------------------ results and rendering
    @property
    def slot(self) -> int:
        """Number of slots already played (0 after reset, N when the episode has ended)."""
        return self._slot

    def episode_plan(self) -> Plan:
        """The finished episode as a :class:`Plan` (raises if the episode has not ended)."""
        if self._slot < self.scenario.n_slots:
            raise RuntimeError(f"episode_plan: the episode has played {self._slot} of {self.scenario.n_slots} slots")
        return Plan(u=self._hist_u.copy(), j=self._hist_j.copy(), p_gd=self._hist_p[:, 0].copy(),
                    p_j=self._hist_p[:, 1].copy(), schedule=self._hist_k.copy())

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .rendering import draw_episode  # matplotlib is imported only when rendering

        played = self._slot
        u = np.vstack([self._hist_u[:played], self._u[None]]) if played < self.scenario.n_slots else self._hist_u
        j = np.vstack([self._hist_j[:played], self._j[None]]) if played < self.scenario.n_slots else self._hist_j
        image, self._figure = draw_episode(self.scenario, u, j, self._hist_k[:played], self._figure,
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
