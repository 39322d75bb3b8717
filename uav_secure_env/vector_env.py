"""A natively vectorised DualUAVSecure-v0: B environments stepped at once with batched numpy."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import actions, core, physics
from .config import EnvConfig, gd_order
from .env import DualUAVSecureEnv, observation_layout
from .randomizer import ScenarioRandomizer
from .scenario import Scenario, is_seed, real_numbers

__all__ = ["DualUAVSecureVectorEnv", "MAX_SLOT_ROWS"]

#: Most rows (environments times slots) of the batch's per-slot tables (E's track and channels, the residual base
#: plan): about 320 bytes per row at K = 4 (measured with tracemalloc, 4,096 environments), so about 1.3 GiB at the
#: bound; 104,857 environments of the paper's N = 40.
MAX_SLOT_ROWS = 2**22

_INFO_FLOAT_KEYS = ("sse", "sse_exact", "rate_u", "rate_u_expected", "rate_e", "interference_w", "p_hor_u_w",
                    "p_ver_u_w", "p_hor_j_w", "p_ver_j_w", "p_gd_w", "p_j_w", "reward_sse", "penalty_it",
                    "penalty_distance", "penalty_energy", "penalty_rmin")


class DualUAVSecureVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~uav_secure_env.env.DualUAVSecureEnv` in one batched step.

    The state of all B environments lives in ``[B, ...]`` arrays and one :meth:`step` runs the
    shared slot dynamics (:mod:`uav_secure_env.core`, :mod:`uav_secure_env.physics`) on them
    together, with no per-environment Python loop. Environment ``i`` behaves exactly like a
    single ``DualUAVSecure-v0`` seeded with ``seed + i``: the same observations, rewards, flags and
    info values (to floating-point rounding), which ``tests/test_vector_env.py`` checks against
    ``SyncVectorEnv``.

    ## Spaces
    ``single_observation_space`` and ``single_action_space`` are the single environment's (see its
    docstring for the tables); ``observation_space`` and ``action_space`` are their batches. The
    observations are a ``[B, D]`` float32 array in Fortran (feature-major) memory order, which is
    how they are computed; ``np.ascontiguousarray`` turns them into C order where that matters.

    ## Autoreset
    ``metadata["autoreset_mode"]`` is ``AutoresetMode.NEXT_STEP`` by default (Gymnasium's): the
    step after an episode ends resets that environment, ignores its action and returns its first
    observation with reward 0. ``AutoresetMode.SAME_STEP`` resets an environment in the step that
    ends its episode: the step returns the new first observation, the last one under
    ``info["final_obs"]`` (an object array, None for the others) and the last step's info under
    ``info["final_info"]``, each with its mask, as ``SyncVectorEnv`` does. ``AutoresetMode.DISABLED``
    leaves resets to the caller, through ``reset(options={"reset_mask": mask})``.

    ## Info
    A dict of ``[B]`` arrays, each with its ``_key`` mask (Gymnasium's vector convention), with
    the single environment's keys: ``slot``, ``scheduled``, every reward component and the
    physics quantities. Environments that were reset in this step carry only ``slot``.

    ## Arguments
    ``gymnasium.make_vec("DualUAVSecure-v0", num_envs=B, vectorization_mode="vector_entry_point",
    scenario=None, config=None, randomizer=None, autoreset_mode=AutoresetMode.NEXT_STEP)``.
    ``max_episode_steps`` (set by the registry) truncates like the single environment's
    ``TimeLimit``. A ``randomizer`` draws each environment's scenario at its reset from that
    environment's generator; it may change the GDs, E's track and P, which are per-environment
    arrays here, and nothing else. Episode plans and rendering are the single environment's job.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, scenario: Scenario | None = None, config: EnvConfig | dict | None = None,
                 randomizer: ScenarioRandomizer | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, max_episode_steps: int | None = None,
                 render_mode: str | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode: the vector environment does not render (got {render_mode!r}); render "
                             f"a single DualUAVSecure-v0 instead")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode: must be one of {[m.value for m in AutoresetMode]}, got "
                             f"{autoreset_mode!r}") from None
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps: must be >= 1 or None, got {max_episode_steps}")
        self._proto = DualUAVSecureEnv(scenario=scenario, config=config, randomizer=randomizer)
        n = self._proto.scenario.n_slots
        if num_envs * n > MAX_SLOT_ROWS:
            raise ValueError(f"num_envs: at most {MAX_SLOT_ROWS // n:,} environments of this scenario's N = {n} "
                             f"slots (the batch keeps per-slot tables of num_envs * N rows, at most "
                             f"{MAX_SLOT_ROWS:,}); got {num_envs:,}")
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.autoreset_mode = mode
        self.max_episode_steps = max_episode_steps
        self.randomizer = randomizer
        self.config = self._proto.config
        self.single_observation_space = self._proto.observation_space
        self.single_action_space = self._proto.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        base = self._proto.scenario
        self._c = core.StepConstants.of(base)
        self._k = base.n_gds
        self._layout = observation_layout(self._k, self.config.residual_to != "none")
        self._scenarios = [base] * self.num_envs
        b, n = self.num_envs, base.n_slots
        self._e_track = np.broadcast_to(base.e_track, (b, n, 3)).copy()
        self._gd_xy = np.broadcast_to(base.gd_xy, (b, self._k, 2)).copy()
        self._gain = np.broadcast_to(base.gd_pu_mean_gain, (b, self._k)).copy()
        self._pu = np.broadcast_to(base.pu_xy, (b, 2)).copy()
        table = physics.eavesdropper_channel_table(physics.ChannelConstants.of(base), base.e_track, base.gd_xy)
        self._e_channel = np.broadcast_to(table[:, None], (3, b, *table.shape[1:])).copy()  # [3, B, N, K]
        self._rngs = [seeding.np_random()[0] for _ in range(b)]
        self._slot = np.zeros(b, dtype=np.int64)
        self._elapsed = np.zeros(b, dtype=np.int64)
        self._u = np.zeros((b, 3))
        self._j = np.zeros((b, 3))
        self._energy = np.zeros((b, 4))
        self._spent = np.zeros((b, 2))
        self._gd_sse = np.zeros((b, self._k))
        self._autoreset = np.zeros(b, dtype=bool)
        self._rows = np.arange(b)
        self._sorted = self.config.gd_order != "scenario"  # else the order is the identity: no gathers
        self._order = np.broadcast_to(np.arange(self._k), (b, self._k)).copy()  # [B, K] as the single env's
        self._residual = self.config.residual_to != "none"  # residual_to: each environment's heuristic plan
        self._base_u, self._base_j = np.zeros((b, n, 3)), np.zeros((b, n, 3))
        self._base_fixed = np.zeros((b, n, actions.action_size(self._k)))
        self._base_of: list[Scenario | None] = [None] * b
        # U and J of all environments move as one batch of 2B UAVs (rows 0..B-1: U, B..2B-1: J)
        c = self._c
        uj = lambda u_value, j_value: np.repeat(np.array([u_value, j_value], dtype=float), b)  # noqa: E731
        self._uj_target = tuple(uj(tu, tj) for tu, tj in zip(c.u_end, c.j_end))
        self._uj_rotor = tuple(uj(ru, rj) for ru, rj in zip(c.rotor_u, c.rotor_j))
        self._uj_weight = uj(c.weight_u, c.weight_j)
        self._uj_v_star = uj(c.v_star_u, c.v_star_j)
        self._allowed, self._totals, self._norms = (np.array(v) for v in (self._c.energy_allowed,
                                                                          self._c.energy_totals, self._c.energy_norm))
        self._needs_reset = True

    # ------------------------------------------------------------------ state
    def _reset_envs(self, mask: np.ndarray) -> None:
        """Put the environments in ``mask`` at slot 1, drawing new scenarios if there is a randomizer."""
        if self.randomizer is not None:
            for i in np.flatnonzero(mask):
                s = self.randomizer.sample(self._scenarios[i], self._rngs[i])
                if core.StepConstants.of(s) != self._c:
                    raise ValueError("randomizer: changed more than the GDs, E's track and P; the vector "
                                     "environment shares every other scenario number across environments")
                self._scenarios[i] = s
                self._e_track[i], self._gd_xy[i] = s.e_track, s.gd_xy
                self._gain[i], self._pu[i] = s.gd_pu_mean_gain, s.pu_xy
                self._e_channel[:, i] = physics.eavesdropper_channel_table(self._c.channel, s.e_track, s.gd_xy)
        if self._sorted:
            for i in np.flatnonzero(mask):
                self._order[i] = gd_order(self._gd_xy[i], self.config.gd_order)
        if self._residual:
            for i in np.flatnonzero(mask):
                if self._base_of[i] is not self._scenarios[i]:
                    base = core.residual_base(self._scenarios[i], self.config)
                    self._base_u[i], self._base_j[i], self._base_fixed[i] = base.u, base.j, base.fixed
                    self._base_of[i] = self._scenarios[i]
        c = self._c
        self._slot[mask] = 0
        self._elapsed[mask] = 0
        self._u[mask] = c.u_start
        self._j[mask] = c.j_start
        self._energy[mask] = 0.0
        self._spent[mask] = 0.0
        self._gd_sse[mask] = 0.0
        self._autoreset[mask] = False

    def _observations(self) -> np.ndarray:
        """The single environment's observation formulas, on all rows at once.

        Built feature-major (``[D, B]``, so every write is contiguous); returned as its transpose.
        """
        c, lay = self._c, self._layout
        n_slots = c.n_slots
        n = np.minimum(self._slot, n_slots - 1)
        scale = self.config.position_scale_m
        z_mid, z_half = c.z_mid, c.z_half
        e_now = self._per_slot(self._e_track, n)
        e_next = self._per_slot(self._e_track, np.minimum(n + 1, n_slots - 1))
        obs = np.empty((self.single_observation_space.shape[0], self.num_envs))
        obs[0] = (n_slots - 1 - n) / (n_slots - 1)
        for name, p in (("u", self._u), ("j", self._j), ("e_now", e_now), ("e_next", e_next)):
            start = lay[name].start
            np.divide(p[:, 0], scale, out=obs[start])
            np.divide(p[:, 1], scale, out=obs[start + 1])
            np.divide(p[:, 2] - z_mid, z_half, out=obs[start + 2])
        gd_xy, gd_sse = self._gd_xy, self._gd_sse
        if self._sorted:
            gd_xy, gd_sse = gd_xy[self._rows[:, None], self._order], gd_sse[self._rows[:, None], self._order]
        obs[lay["u_to_gd"]] = ((self._u[:, None, :2] - gd_xy) / scale).reshape(self.num_envs, -1).T
        pu = lay["j_to_pu"].start
        np.divide(self._j[:, 0] - self._pu[:, 0], scale, out=obs[pu])
        np.divide(self._j[:, 1] - self._pu[:, 1], scale, out=obs[pu + 1])
        obs[lay["energy_left"]] = np.minimum(np.maximum(1.0 - self._energy / self._norms, -1.0), 1.0).T
        totals = np.array(c.power_totals)
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.where(totals > 0, 1.0 - self._spent / totals, 0.0)
        obs[lay["power_left"]] = np.minimum(np.maximum(left, 0.0), 1.0).T
        target = n_slots * c.r_min
        obs[lay["rmin_progress"]] = np.minimum(gd_sse / target, 1.0).T if target > 0 else 1.0
        if self._residual:  # the heuristic's next move and its powers, as the single environment's
            following = np.minimum(n + 1, n_slots - 1)
            for name, pos, base in (("base_u", self._u, self._base_u), ("base_j", self._j, self._base_j)):
                wp, start = base[self._rows, following], lay[name].start
                obs[start] = (wp[:, 0] - pos[:, 0]) / scale
                obs[start + 1] = (wp[:, 1] - pos[:, 1]) / scale
                obs[start + 2] = (wp[:, 2] - pos[:, 2]) / z_half
            fixed = self._base_fixed[self._rows, n]
            obs[lay["base_powers"]] = fixed[:, actions.IDX_P_GD:actions.IDX_P_J + 1].T
        # [B, D] in Fortran order: a transposed view of the float32 cast (a C-order copy would cost a
        # fifth of the step); np.ascontiguousarray gives C order where a consumer needs it
        return obs.astype(np.float32).T

    def _per_slot(self, table: np.ndarray, slot: np.ndarray) -> np.ndarray:
        """``table[i, slot[i]]`` for every environment i; a plain slice when all are in the same slot."""
        first = slot[0]
        if (slot == first).all():
            return table[:, first]
        return table[self._rows, slot]

    # ------------------------------------------------------------------ VectorEnv API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every environment (or those in ``options["reset_mask"]``); ``seed`` seeds env i with seed + i."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options: expected a dict (the key 'reset_mask') or None, got {type(options).__name__}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"options: unknown keys {sorted(options)}; the vector environment accepts 'reset_mask'")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask']: must be a bool array of shape ({self.num_envs},), got "
                                 f"dtype {mask.dtype} and shape {mask.shape}")
        if seed is not None:
            if isinstance(seed, (list, tuple)):
                seeds = list(seed)
            elif is_seed(seed):
                seeds = [seed + i for i in range(self.num_envs)]
            else:
                raise ValueError(f"seed: expected an integer >= 0, a list of {self.num_envs} of them (or None), or "
                                 f"None; got {seed!r}")
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: expected an int or {self.num_envs} seeds, got {len(seeds)}")
            bad = [s for s in seeds if s is not None and not is_seed(s)]
            if bad:
                raise ValueError(f"seed: every seed must be an integer >= 0 or None, got {bad[0]!r}")
            for i in np.flatnonzero(mask):
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(int(seeds[i]))[0]
        elif self._needs_reset and not mask.all():
            raise ValueError("options['reset_mask']: the first reset must reset every environment")
        self._needs_reset = False
        self._reset_envs(mask)
        count = int(mask.sum())
        return self._observations(), {"slot": np.where(mask, 1, 0), "_slot": mask.copy()} if count else {}

    def step(self, actions_batch):
        if self._needs_reset:
            raise RuntimeError("step() called before reset()")
        a = real_numbers(actions_batch, "actions")
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions: expected shape {self.action_space.shape}, got {a.shape}")
        bad = ~np.isfinite(a.sum(axis=1))  # finite entries sum to a finite number (rare overflows: checked below)
        if bad.any():
            bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise ValueError(f"actions: must be finite, got NaN or inf in environments {np.flatnonzero(bad).tolist()}")
        c, cfg = self._c, self.config
        n_slots = c.n_slots
        if self.autoreset_mode is AutoresetMode.DISABLED and (self._slot >= n_slots).any():
            raise RuntimeError(f"step(): environments {np.flatnonzero(self._slot >= n_slots).tolist()} have ended; "
                               f"reset them with options={{'reset_mask': ...}}")
        resetting = self._autoreset.copy()
        if resetting.any():
            self._reset_envs(resetting)
        stepping = ~resetting
        n = self._slot
        slot = np.minimum(n, n_slots - 1)
        if self._residual:  # a correction to each environment's heuristic action
            following = np.minimum(n + 1, n_slots - 1)
            a = core.residual_action(c, np.minimum(np.maximum(a, -1.0), 1.0), self._base_fixed[self._rows, slot],
                                     self._u, self._j, self._base_u[self._rows, following],
                                     self._base_j[self._rows, following])
        v_u, v_j, p_gd, p_j, k = actions.decode_action(self._proto.scenario, a)
        if self._sorted:  # the scores follow config.gd_order
            k = np.where(k >= 0, self._order[self._rows, np.maximum(k, 0)], -1)
        active = k >= 0
        k0 = np.maximum(k, 0)
        p_gd = np.where(active, actions.cap_power(p_gd, self._spent[:, 0], c.power_totals[0]), 0.0)
        p_j = actions.cap_power(p_j, self._spent[:, 1], c.power_totals[1])
        u, j = self._u, self._j
        e_now = self._per_slot(self._e_track, slot)
        w = self._gd_xy[self._rows, k0]
        enforce = cfg.enforce_budgets
        if enforce:
            p_gd, p_j = core.enforce_interference(c, p_gd, p_j, j[:, 0], j[:, 1], j[:, 2], self._pu[:, 0],
                                                  self._pu[:, 1], self._gain[self._rows, k0])
        rate_u, rate_u_exp, rate_e, sse, sse_exact, interference = physics.slot_kernel(
            c.channel, u[:, 0], u[:, 1], u[:, 2], j[:, 0], j[:, 1], j[:, 2], e_now[:, 0], e_now[:, 1], e_now[:, 2],
            w[:, 0], w[:, 1], self._gain[self._rows, k0], self._pu[:, 0], self._pu[:, 1], p_gd, p_j, active,
            self._e_channel[:, self._rows, slot, k0])
        penalty_it = core.penalty_it(c, cfg, interference)
        penalty_dist = np.broadcast_to(core.penalty_distance(c, cfg, u.T, j.T, e_now.T), (self.num_envs,))
        # slot n's outcome; then the move to slot n + 1 (none after the last slot)
        all_stepping = bool(stepping.all())
        if all_stepping:
            self._spent[:, 0] += p_gd
            self._spent[:, 1] += p_j
        else:
            self._spent[:, 0] += np.where(stepping, p_gd, 0.0)
            self._spent[:, 1] += np.where(stepping, p_j, 0.0)
        self._gd_sse[self._rows, k0] += np.where(stepping & active, sse, 0.0)  # one GD per row: no repeats
        left = n_slots - 2 - n
        moving = stepping & (left >= 0)
        b = self.num_envs
        pos, vel = np.concatenate((u, j)), np.concatenate((v_u, v_j))  # [2B, 3]: U rows, then J rows
        energy_left = None
        if enforce:  # [2B] rows, U's then J's, as pos
            left_u, left_j = core.energy_left(c, self._energy.T, "u"), core.energy_left(c, self._energy.T, "j")
            energy_left = tuple(np.concatenate((a, b_)) for a, b_ in zip(left_u, left_j))
        *moved, p_hor, p_ver = core.move_towards(c, self._uj_target, self._uj_rotor, self._uj_weight, pos[:, 0],
                                                 pos[:, 1], pos[:, 2], vel[:, 0], vel[:, 1], vel[:, 2],
                                                 np.concatenate((left, left)), energy_left, self._uj_v_star)
        moved = np.stack(moved, axis=1)
        if enforce and c.d_min > 0.0:
            e_next = self._per_slot(self._e_track, np.minimum(n + 1, n_slots - 1))
            moved[:b, 2], moved[b:, 2] = core.keep_apart(c, u.T, j.T, moved[:b].T, moved[b:].T, e_next.T, left,
                                                         self._energy.T)
            p_ver = self._uj_weight * np.maximum((moved[:, 2] - pos[:, 2]) / c.slot_s, 0.0)
        powers = np.stack((p_hor[:b], p_ver[:b], p_hor[b:], p_ver[b:]), axis=1)  # U hor, U ver, J hor, J ver
        if not moving.all():  # some environments are resetting or in their last slot: they stay put
            moved = np.where(np.concatenate((moving, moving))[:, None], moved, pos)
            powers = np.where(moving[:, None], powers, 0.0)
        u[:], j[:] = moved[:b], moved[b:]
        before = self._energy.copy()
        self._energy += powers
        growth = core.energy_overrun_growth(before, self._energy, self._allowed, self._totals, self._norms)
        penalty_energy = cfg.energy_penalty * growth.sum(axis=1)
        self._slot = np.where(stepping, n + 1, n)
        self._elapsed += stepping
        terminated = stepping & (self._slot >= n_slots)
        penalty_rmin = np.zeros(self.num_envs)
        if c.r_min > 0.0 and terminated.any():
            shortfall = core.rmin_shortfall(c, self._gd_sse[terminated] / n_slots).sum(axis=1)
            penalty_rmin[terminated] = cfg.rmin_penalty * shortfall
        reward_sse = sse / n_slots
        reward = reward_sse - penalty_it - penalty_dist - penalty_energy - penalty_rmin
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = stepping & (self._elapsed >= self.max_episode_steps)
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._autoreset = terminated | truncated
        info_values = dict(zip(_INFO_FLOAT_KEYS, (sse, sse_exact, rate_u, rate_u_exp, rate_e, interference,
                                                  powers[:, 0], powers[:, 1], powers[:, 2], powers[:, 3], p_gd, p_j,
                                                  reward_sse, penalty_it, penalty_dist, penalty_energy,
                                                  penalty_rmin)))
        infos: dict[str, Any] = {"slot": np.where(stepping, n + 1, 1), "_slot": np.ones(self.num_envs, dtype=bool)}
        info_values["scheduled"] = k
        ended = terminated | truncated
        same_step = self.autoreset_mode is AutoresetMode.SAME_STEP and bool(ended.any())
        reported = stepping & ~ended if same_step else stepping  # SAME_STEP: an ended row reports its reset info
        if reported.any():  # as Gymnasium's vector infos: a key is present when some environment has it
            for key, value in info_values.items():
                infos[key] = value if reported.all() else np.where(reported, value, 0 * value)  # fresh arrays
                infos[f"_{key}"] = reported
        observations = self._observations()
        if same_step:
            infos.update(self._final_infos(ended, observations, infos["slot"], info_values))
            infos["slot"] = np.where(ended, 1, infos["slot"])  # its reset info
            self._reset_envs(ended)
            observations = self._observations()
        return (observations, reward if all_stepping else np.where(stepping, reward, 0.0), terminated, truncated,
                infos)

    def _final_infos(self, ended: np.ndarray, observations: np.ndarray, slot: np.ndarray,
                     info_values: dict[str, np.ndarray]) -> dict[str, Any]:
        """SAME_STEP's ``final_obs`` (an object array) and ``final_info`` (the ended rows' step info) and masks."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = observations[i].copy()
        final_info: dict[str, Any] = {}
        for key, value in {"slot": slot, **info_values}.items():
            final_info[key] = np.where(ended, value, 0 * value)
            final_info[f"_{key}"] = ended.copy()
        return {"final_obs": final_obs, "_final_obs": ended.copy(), "final_info": final_info,
                "_final_info": ended.copy()}

    @property
    def scenarios(self) -> list[Scenario]:
        """The scenario each environment is playing (differs per environment only with a randomizer)."""
        return list(self._scenarios)

    def close_extras(self, **kwargs: Any) -> None:
        proto = getattr(self, "_proto", None)  # None where __init__ refused its arguments (Gymnasium < 1.3's
        if proto is not None:                  # VectorEnv.__del__ still closes such a half-made environment)
            proto.close()
