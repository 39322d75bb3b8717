"""A natively vectorised DualUAVSecure-v0: B environments stepped at once with batched numpy."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import core, physics, transition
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

    A shell around the pure transition of :mod:`uav_secure_env.transition`: the parameters and state
    of all B environments live in ``[B, ...]`` arrays (:class:`~uav_secure_env.transition.EnvParams`,
    :class:`~uav_secure_env.transition.EnvState`) and one :meth:`step` runs the slot dynamics on them
    together, with no per-environment Python loop; this class adds the spaces, seeding, scenario draws,
    autoreset and ``info``. Environment ``i`` behaves exactly like a
    single ``DualUAVSecure-v0`` seeded with ``seed + i``: the same observations, rewards, flags and
    info values (to floating-point rounding), which ``tests/test_vector_env.py`` checks against
    ``SyncVectorEnv``.

    ## Spaces
    ``single_observation_space`` and ``single_action_space`` are the single environment's (see its
    docstring for the tables); ``observation_space`` and ``action_space`` are their batches. The
    observations are a ``[B, D]`` float32 array in C (row-major) order, built from a few wide
    blocks (``transition.observe``).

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
    Every episode ends ``terminated`` after the scenario's N slots; the registry sets no
    ``max_episode_steps``, and one given (``make_vec(..., max_episode_steps=M)``) truncates like the
    single environment's ``TimeLimit``. A ``randomizer`` draws each environment's scenario at its reset from that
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
        if randomizer is not None and randomizer.is_wide:
            raise ValueError("randomizer: draws more than the GDs, E's track and P (its wide ranges), but this "
                             "vector environment shares every other scenario number across its environments; use "
                             "the JAX environment's bank (uav_secure_env.jax_env) for it")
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
        self._k = base.n_gds
        self._layout = observation_layout(self._k, self.config.residual_to != "none", self.config.observe_scenario)
        self._scenarios = [base] * self.num_envs
        self._params = transition.EnvParams.of(base, self.config, self.num_envs)  # rows overwritten by resets
        self._c = self._params.c
        self._state = transition.initial_state(self._params)
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._base_of: list[Scenario | None] = [None] * self.num_envs
        self._needs_reset = True

    # ------------------------------------------------------------------ state
    def _reset_envs(self, mask: np.ndarray) -> None:
        """Put the environments in ``mask`` at slot 1, drawing new scenarios if there is a randomizer (their rows of
        the transition's parameters, which this shell owns, are written in place)."""
        p = self._params
        if self.randomizer is not None:
            for i in np.flatnonzero(mask):
                s = self.randomizer.sample(self._scenarios[i], self._rngs[i])
                if core.StepConstants.of(s) != self._c:
                    raise ValueError("randomizer: changed more than the GDs, E's track and P; the vector "
                                     "environment shares every other scenario number across environments")
                self._scenarios[i] = s
                p.e_track[i], p.gd_xy[i] = s.e_track, s.gd_xy
                p.gain[i], p.pu[i] = s.gd_pu_mean_gain, s.pu_xy
                p.e_channel[:, i] = physics.eavesdropper_channel_table(self._c.channel, s.e_track, s.gd_xy)
        if self.config.gd_order != "scenario":
            for i in np.flatnonzero(mask):
                p.order[i] = gd_order(p.gd_xy[i], self.config.gd_order)
        if self.config.residual_to != "none":
            for i in np.flatnonzero(mask):
                if self._base_of[i] is not self._scenarios[i]:
                    base = core.residual_base(self._scenarios[i], self.config)
                    p.base_u[i], p.base_j[i], p.base_fixed[i] = base.u, base.j, base.fixed
                    self._base_of[i] = self._scenarios[i]
        self._state = transition.reset_rows(p, self._state, mask)
        self._elapsed[mask] = 0
        self._autoreset[mask] = False

    def _observations(self) -> np.ndarray:
        return transition.observe(self._params, self._state, self._layout)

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
        n_slots = self._c.n_slots
        if self.autoreset_mode is AutoresetMode.DISABLED and (self._state.slot >= n_slots).any():
            raise RuntimeError(f"step(): environments {np.flatnonzero(self._state.slot >= n_slots).tolist()} have "
                               f"ended; reset them with options={{'reset_mask': ...}}")
        resetting = self._autoreset.copy()
        if resetting.any():
            self._reset_envs(resetting)
        stepping = ~resetting
        all_stepping = bool(stepping.all())
        n = self._state.slot
        self._state, reward, terminated, values = transition.step(self._params, self._state, a,
                                                                  None if all_stepping else stepping)
        self._elapsed += stepping
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = stepping & (self._elapsed >= self.max_episode_steps)
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._autoreset = terminated | truncated
        info_values = {key: getattr(values, key) for key in _INFO_FLOAT_KEYS}
        infos: dict[str, Any] = {"slot": np.where(stepping, n + 1, 1), "_slot": np.ones(self.num_envs, dtype=bool)}
        info_values["scheduled"] = values.scheduled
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
        return observations, reward, terminated, truncated, infos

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
