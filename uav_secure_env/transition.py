"""The environment's transition, written once: pure functions of explicit parameters and state (issue #22).

gymnax's design (``EnvParams``, ``EnvState``, pure ``step`` and ``reset``): :class:`EnvParams` holds what a step needs
from the scenarios of a batch of B environments, :class:`EnvState` where each one is, and :func:`step` maps a state
and a ``[B, 9 + K]`` batch of actions to the next state, the observations, the rewards and the step's values, without
writing into its arguments. :class:`~uav_secure_env.vector_env.DualUAVSecureVectorEnv` is a shell around it (spaces,
seeding, scenario draws, autoreset, ``info``).

Every number is the one the single environment's step computes, in the same operations (the vector environment's
tests compare the two to the last bit): the physics of :mod:`~uav_secure_env.physics`, the projections and penalties
of :mod:`~uav_secure_env.core`, slot n's outcome, then the move to slot n + 1 (none after the last slot).

Rows that do not step (``stepping`` False: an environment being reset this call) keep their state; their outcome is
computed and discarded. A few numpy shortcuts take one branch of a ``where`` when every row takes it (all rows in the
same slot, all rows moving); they give the same floats.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import actions, core, physics
from .config import EnvConfig, gd_order
from .env import observation_layout
from .scenario import Scenario
from .xp import any_true, namespace, row_sum, traced

__all__ = ["EnvParams", "EnvState", "StepValues", "initial_state", "observe", "pad_action", "pad_index", "pad_placed",
           "pad_observation", "reset_rows", "scenario_params", "step", "unpad_action", "unpad_observation"]


@dataclass(frozen=True)
class EnvParams:
    """A batch of B environments' scenario data: the numbers all share (``c``, the configuration) and each one's
    geometry (the arrays, leading axis B, but ``e_channel``'s second).

    Attributes:
        c: the scenario numbers every environment shares (:class:`~uav_secure_env.core.StepConstants`).
        config: the environment's configuration.
        e_track: ``[B, N, 3]`` E's estimated track.
        gd_xy: ``[B, K, 2]`` the GDs' positions.
        gain: ``[B, K]`` each GD's mean channel gain to P.
        pu: ``[B, 2]`` P's position.
        e_channel: ``[3, B, N, K]`` E's channel table per slot and GD
            (:func:`~uav_secure_env.physics.eavesdropper_channel_table`).
        order: ``[B, K]`` the GDs in the observation's order (``config.gd_order``).
        base_u, base_j: ``[B, N, 3]`` the heuristic plan a residual action corrects (``config.residual_to``; zeros
            otherwise), and ``base_fixed`` ``[B, N, 9 + K]`` the action entries it fixes per slot.
        uj_target, uj_rotor, uj_weight, uj_v_star: U's and J's final position, rotor constants, weight and speed of
            least power as ``[2B]`` rows (U's, then J's): the move treats the UAVs of all environments as one batch.
        energy_allowed, energy_totals, energy_norm: ``[4]`` the propulsion budgets' allowances, totals and units.
        gd_mask: ``[B, K]`` which GDs are real where scenarios of fewer GDs are padded to K (:func:`scenario_params`
            with ``k_max``); None where every GD is (no padding). A padded GD is never scheduled, counts in no
            R_min shortfall and shows as zeros in the observation, so a padded environment steps as its own K does.
        features: ``[B, F]`` each scenario's numbers for the observation under ``config.observe_scenario``
            (:func:`~uav_secure_env.core.scenario_features`).
        table_rows: ``[B]`` the row of the per-slot tables (``e_track``, ``e_channel``, ``base_u``, ``base_j``,
            ``base_fixed``) each environment reads; None: row i for environment i. The JAX environment keeps the
            tables of a bank of M scenarios once and points each environment at its scenario's row, so a step reads
            the rows it needs instead of copying its scenario's tables.
    """

    c: core.StepConstants
    config: EnvConfig
    e_track: np.ndarray
    gd_xy: np.ndarray
    gain: np.ndarray
    pu: np.ndarray
    e_channel: np.ndarray
    order: np.ndarray
    base_u: np.ndarray
    base_j: np.ndarray
    base_fixed: np.ndarray
    uj_target: tuple[np.ndarray, np.ndarray, np.ndarray]
    uj_rotor: tuple[np.ndarray, ...]
    uj_weight: np.ndarray
    uj_v_star: np.ndarray
    energy_allowed: np.ndarray
    energy_totals: np.ndarray
    energy_norm: np.ndarray
    features: np.ndarray
    gd_mask: np.ndarray | None = None
    table_rows: np.ndarray | None = None

    @property
    def num_envs(self) -> int:
        return self.gd_xy.shape[0]

    @classmethod
    def of(cls, scenario: Scenario, config: EnvConfig, num_envs: int) -> "EnvParams":
        """``num_envs`` copies of ``scenario``'s data (the shell writes other draws into their rows)."""
        b, n, k = num_envs, scenario.n_slots, scenario.n_gds
        table = physics.eavesdropper_channel_table(physics.ChannelConstants.of(scenario), scenario.e_track,
                                                   scenario.gd_xy)
        c = core.StepConstants.of(scenario)
        uj = lambda u_value, j_value: np.repeat(np.array([u_value, j_value], dtype=float), b)  # noqa: E731
        return cls(c=c, config=config,
                   e_track=np.broadcast_to(scenario.e_track, (b, n, 3)).copy(),
                   gd_xy=np.broadcast_to(scenario.gd_xy, (b, k, 2)).copy(),
                   gain=np.broadcast_to(scenario.gd_pu_mean_gain, (b, k)).copy(),
                   pu=np.broadcast_to(scenario.pu_xy, (b, 2)).copy(),
                   e_channel=np.broadcast_to(table[:, None], (3, b, *table.shape[1:])).copy(),
                   order=np.broadcast_to(np.arange(k), (b, k)).copy(),
                   base_u=np.zeros((b, n, 3)), base_j=np.zeros((b, n, 3)),
                   base_fixed=np.zeros((b, n, actions.action_size(k))),
                   uj_target=tuple(uj(tu, tj) for tu, tj in zip(c.u_end, c.j_end)),
                   uj_rotor=tuple(uj(ru, rj) for ru, rj in zip(c.rotor_u, c.rotor_j)),
                   uj_weight=uj(c.weight_u, c.weight_j), uj_v_star=uj(c.v_star_u, c.v_star_j),
                   energy_allowed=np.array(c.energy_allowed), energy_totals=np.array(c.energy_totals),
                   energy_norm=np.array(c.energy_norm),
                   features=np.broadcast_to(core.scenario_features(scenario), (b, len(core.SCENARIO_FEATURES))).copy())


def scenario_params(scenario: Scenario, config: EnvConfig, k_max: int | None = None) -> EnvParams:
    """One environment's complete parameters (B = 1): ``scenario``'s data, its GD order and, under
    ``config.residual_to``, its heuristic plan (``base_u``, ``base_j``, ``base_fixed`` None without one); with
    ``k_max`` (>= K) padded to ``k_max`` GDs with a ``gd_mask`` (the padded GDs at the origin with zero gains and
    channels; their actions' scores between the real GDs' and "no GD"'s, as :func:`pad_action` places them)."""
    k = scenario.n_gds
    params = EnvParams.of(scenario, config, 1)
    base = core.residual_base(scenario, config)
    fields = dict(order=np.asarray(gd_order(scenario.gd_xy, config.gd_order))[None],
                  base_u=None if base is None else base.u[None], base_j=None if base is None else base.j[None],
                  base_fixed=None if base is None else base.fixed[None])
    if k_max is not None:
        if k_max < k:
            raise ValueError(f"k_max: must be at least the scenario's K = {k}, got {k_max}")
        extra = k_max - k
        pad = lambda x, axis: np.concatenate(  # noqa: E731
            (x, np.zeros((*x.shape[:axis], extra, *x.shape[axis + 1:]), dtype=x.dtype)), axis=axis)
        fields.update(gd_xy=pad(params.gd_xy, 1), gain=pad(params.gain, 1), e_channel=pad(params.e_channel, 3),
                      order=np.concatenate((fields["order"], np.arange(k, k_max)[None]), axis=1),
                      gd_mask=(np.arange(k_max) < k)[None])
        if base is not None:
            fields["base_fixed"] = pad_action(fields["base_fixed"], k, k_max)
    return replace(params, **fields)


def pad_action(action, k: int, k_max: int):
    """An action of K GDs (``[..., 9 + K]``) as the padded environment's (``[..., 9 + k_max]``): the padded GDs'
    scores (-1, masked anyway) go between the real GDs' and "no GD"'s."""
    a = np.asarray(action)
    filler = np.full((*a.shape[:-1], k_max - k), -1.0, dtype=a.dtype)
    return np.concatenate((a[..., :-1], filler, a[..., -1:]), axis=-1)


def pad_index(k: int, k_max: int, residual: bool = False, scenario: bool = False) -> np.ndarray:
    """``[D(K)]`` where each entry of an environment of K GDs' observation sits in the observation of the environment
    padded to ``k_max`` (:func:`pad_observation` and :func:`unpad_observation` move entries by it)."""
    padded, own = observation_layout(k_max, residual, scenario), observation_layout(k, residual, scenario)
    return np.concatenate([np.arange(padded[name].start, padded[name].start + (where.stop - where.start))
                           for name, where in own.items()])


def pad_placed(observation, index: np.ndarray, size: int) -> np.ndarray:
    """``observation``'s entries (``[..., D(K)]``) at ``index`` (:func:`pad_index`) of zeros ``[..., size]``, in its
    dtype: :func:`pad_observation` with the index made beforehand (a wrapper or an agent pads at every step)."""
    obs = np.asarray(observation)
    out = np.zeros((*obs.shape[:-1], size), dtype=obs.dtype)
    out[..., index] = obs
    return out


def pad_observation(observation, k: int, k_max: int, residual: bool = False, scenario: bool = False):
    """An environment of K GDs' observation (``[..., D(K)]``) as the padded environment's (``[..., D(k_max)]``) shows
    the same state: the padded GDs' entries zeros (:func:`observe`), the inverse of :func:`unpad_observation`."""
    size = max(s.stop for s in observation_layout(k_max, residual, scenario).values())
    return pad_placed(observation, pad_index(k, k_max, residual, scenario), size)


def unpad_action(action, k: int, k_max: int):
    """The padded environment's action (``[..., 9 + k_max]``) as the environment of K GDs takes it (``[..., 9 + K]``):
    the padded GDs' scores dropped, the inverse of :func:`pad_action`."""
    a = np.asarray(action)
    return np.concatenate((a[..., :actions.IDX_SCHEDULE + k], a[..., -1:]), axis=-1)


def unpad_observation(observation, k: int, k_max: int, residual: bool = False, scenario: bool = False):
    """The entries of a padded environment's observation (``[..., D(k_max)]``) that an environment of K GDs has."""
    return np.asarray(observation)[..., pad_index(k, k_max, residual, scenario)]


@dataclass(frozen=True)
class EnvState:
    """Where each of B environments is: ``slot`` ``[B]`` (slots played), U's and J's positions ``u``, ``j`` ``[B, 3]``,
    the propulsion energy spent ``energy`` ``[B, 4]`` (U hor, U ver, J hor, J ver, W x intervals), the transmit
    energy ``spent`` ``[B, 2]`` (GDs, J) and each GD's summed secrecy SE ``gd_sse`` ``[B, K]``."""

    slot: np.ndarray
    u: np.ndarray
    j: np.ndarray
    energy: np.ndarray
    spent: np.ndarray
    gd_sse: np.ndarray


@dataclass(frozen=True)
class StepValues:
    """What a step computed for each environment, ``[B]`` arrays, ``info``'s keys and the reward's parts."""

    sse: np.ndarray
    sse_exact: np.ndarray
    rate_u: np.ndarray
    rate_u_expected: np.ndarray
    rate_e: np.ndarray
    interference_w: np.ndarray
    p_hor_u_w: np.ndarray
    p_ver_u_w: np.ndarray
    p_hor_j_w: np.ndarray
    p_ver_j_w: np.ndarray
    p_gd_w: np.ndarray
    p_j_w: np.ndarray
    reward_sse: np.ndarray
    penalty_it: np.ndarray
    penalty_distance: np.ndarray
    penalty_energy: np.ndarray
    penalty_rmin: np.ndarray
    scheduled: np.ndarray


def initial_state(params: EnvParams) -> EnvState:
    """Every environment at its first slot: U and J at q^I, nothing spent (in the parameters' float type)."""
    xp = namespace(params.e_track)
    b, c, dtype = params.num_envs, params.c, params.e_track.dtype
    rows = lambda values: xp.broadcast_to(xp.asarray(values, dtype=dtype), (b, len(values)))  # noqa: E731
    return EnvState(slot=xp.zeros(b, dtype=int), u=rows(c.u_start), j=rows(c.j_start), energy=xp.zeros((b, 4), dtype),
                    spent=xp.zeros((b, 2), dtype), gd_sse=xp.zeros_like(params.gain))


def reset_rows(params: EnvParams, state: EnvState, mask) -> EnvState:
    """``state`` with the rows in ``mask`` at their first slot."""
    xp = namespace(state.u)
    fresh = initial_state(params)
    return EnvState(**{name: xp.where(mask.reshape(-1, *([1] * (getattr(state, name).ndim - 1))),
                                      getattr(fresh, name), getattr(state, name))
                       for name in ("slot", "u", "j", "energy", "spent", "gd_sse")})


def _per_slot(xp, table, slot, rows, own_rows: bool):
    """``table[rows[i], slot[i]]`` for every environment i; for numpy on the environments' own rows (``own_rows``),
    a plain slice when all are in the same slot."""
    if own_rows and not traced(xp):
        first = slot[0]
        if (slot == first).all():
            return table[:, first]
    return table[rows, slot]


def step(params: EnvParams, state: EnvState, action, stepping=None) -> tuple[EnvState, object, object, StepValues]:
    """One slot of every environment: ``(next state, rewards [B], terminated [B], the step's values)``.

    ``action`` is the ``[B, 9 + K]`` batch (finite; clipped here); ``stepping`` (default all) the rows that step.
    The arrays may be numpy's or JAX's (:func:`~uav_secure_env.xp.namespace` of the state).
    """
    xp = namespace(state.u)
    c, cfg = params.c, params.config
    n_slots, b = c.n_slots, params.num_envs
    rows = xp.arange(b)
    trows = rows if params.table_rows is None else params.table_rows  # (the per-slot tables' rows)
    all_stepping = stepping is None or (not traced(xp) and bool(stepping.all()))
    stepping = xp.ones(b, dtype=bool) if stepping is None else stepping
    n = state.slot
    slot = xp.minimum(n, n_slots - 1)
    a = action
    if cfg.residual_to != "none":  # a correction to each environment's heuristic action
        following = xp.minimum(n + 1, n_slots - 1)
        a = core.residual_action(c, xp.minimum(xp.maximum(a, -1.0), 1.0), params.base_fixed[trows, slot],
                                 state.u, state.j, params.base_u[trows, following], params.base_j[trows, following])
    v_u, v_j, p_gd, p_j, k = actions.decode_action_values(a, c.v_xy_max, c.v_z_max, c.p_gd_max, c.p_j_max,
                                                          params.gd_mask)
    if cfg.gd_order != "scenario":  # the scores follow config.gd_order
        k = xp.where(k >= 0, params.order[rows, xp.maximum(k, 0)], -1)
    active = k >= 0
    k0 = xp.maximum(k, 0)
    p_gd = xp.where(active, actions.cap_power(p_gd, state.spent[:, 0], c.power_totals[0]), 0.0)
    p_j = actions.cap_power(p_j, state.spent[:, 1], c.power_totals[1])
    u, j = state.u, state.j
    e_now = _per_slot(xp, params.e_track, slot, trows, params.table_rows is None)
    w = params.gd_xy[rows, k0]
    gain = params.gain[rows, k0]
    enforce = cfg.enforce_budgets
    if enforce:
        p_gd, p_j = core.enforce_interference(c, p_gd, p_j, j[:, 0], j[:, 1], j[:, 2], params.pu[:, 0],
                                              params.pu[:, 1], gain)
    rate_u, rate_u_exp, rate_e, sse, sse_exact, interference = physics.slot_kernel(
        c.channel, u[:, 0], u[:, 1], u[:, 2], j[:, 0], j[:, 1], j[:, 2], e_now[:, 0], e_now[:, 1], e_now[:, 2],
        w[:, 0], w[:, 1], gain, params.pu[:, 0], params.pu[:, 1], p_gd, p_j, active,
        params.e_channel[:, trows, slot, k0])
    penalty_it = core.penalty_it(c, cfg, interference)
    penalty_dist = xp.broadcast_to(core.penalty_distance(c, cfg, u.T, j.T, e_now.T), (b,))
    # slot n's outcome; then the move to slot n + 1 (none after the last slot)
    if all_stepping:
        spent = state.spent + xp.stack((p_gd, p_j), axis=1)
    else:
        spent = state.spent + xp.stack((xp.where(stepping, p_gd, 0.0), xp.where(stepping, p_j, 0.0)), axis=1)
    scheduled = (k0[:, None] == xp.arange(state.gd_sse.shape[1])) & (stepping & active)[:, None]  # one GD per row
    gd_sse = xp.where(scheduled, state.gd_sse + sse[:, None], state.gd_sse)
    left = n_slots - 2 - n
    moving = stepping & (left >= 0)
    pos, vel = xp.concatenate((u, j)), xp.concatenate((v_u, v_j))  # [2B, 3]: U rows, then J rows
    energy_left = None
    if enforce:  # [2B] rows, U's then J's, as pos
        left_u, left_j = core.energy_left(c, state.energy.T, "u"), core.energy_left(c, state.energy.T, "j")
        energy_left = tuple(xp.concatenate((x, y)) for x, y in zip(left_u, left_j))
    p = params
    mx, my, mz, p_hor, p_ver = core.move_towards(c, p.uj_target, p.uj_rotor, p.uj_weight, pos[:, 0], pos[:, 1],
                                                 pos[:, 2], vel[:, 0], vel[:, 1], vel[:, 2],
                                                 xp.concatenate((left, left)), energy_left, p.uj_v_star)
    if enforce and (traced(xp) or c.d_min > 0.0):  # (with D_min = 0 it moves nothing)
        e_next = _per_slot(xp, params.e_track, xp.minimum(n + 1, n_slots - 1), trows, params.table_rows is None)
        moved = xp.stack((mx, my, mz), axis=1)
        mz = xp.concatenate(core.keep_apart(c, u.T, j.T, moved[:b].T, moved[b:].T, e_next.T, left, state.energy.T))
        p_ver = p.uj_weight * xp.maximum((mz - pos[:, 2]) / c.slot_s, 0.0)
    moved = xp.stack((mx, my, mz), axis=1)
    powers = xp.stack((p_hor[:b], p_ver[:b], p_hor[b:], p_ver[b:]), axis=1)  # U hor, U ver, J hor, J ver
    if traced(xp) or not moving.all():  # some environments are resetting or in their last slot: they stay put
        moved = xp.where(xp.concatenate((moving, moving))[:, None], moved, pos)
        powers = xp.where(moving[:, None], powers, 0.0)
    energy = state.energy + powers
    growth = core.energy_overrun_growth(state.energy, energy, p.energy_allowed, p.energy_totals, p.energy_norm)
    penalty_energy = cfg.energy_penalty * row_sum(xp, growth)
    next_slot = xp.where(stepping, n + 1, n)
    terminated = stepping & (next_slot >= n_slots)
    penalty_rmin = xp.zeros_like(sse)
    if traced(xp) or (c.r_min > 0.0 and any_true(xp, terminated)):  # (with R_min = 0 no GD falls short)
        shortfall = core.rmin_shortfall(c, gd_sse / n_slots)
        if params.gd_mask is not None:
            shortfall = xp.where(params.gd_mask, shortfall, 0.0)
        shortfall = row_sum(xp, shortfall)
        penalty_rmin = xp.where(terminated, cfg.rmin_penalty * shortfall, 0.0)
    reward_sse = sse / n_slots
    reward = reward_sse - penalty_it - penalty_dist - penalty_energy - penalty_rmin
    values = StepValues(sse, sse_exact, rate_u, rate_u_exp, rate_e, interference, powers[:, 0], powers[:, 1],
                        powers[:, 2], powers[:, 3], p_gd, p_j, reward_sse, penalty_it, penalty_dist, penalty_energy,
                        penalty_rmin, k)
    new = EnvState(slot=next_slot, u=moved[:b], j=moved[b:], energy=energy, spent=spent, gd_sse=gd_sse)
    return new, (reward if all_stepping else xp.where(stepping, reward, 0.0)), terminated, values


def observe(params: EnvParams, state: EnvState, layout: dict, dtype=np.float32):
    """The observations ``[B, D]`` of every environment: the single environment's formulas on all rows, cast to
    ``dtype`` (float32, the observation space's; None keeps the computation's float type, for parity checks).

    Built as a few ``[B, d]`` blocks (a position's three entries at once, the offsets to the GDs, ...) joined once, in
    C order: XLA's CPU backend joins a few wide blocks several times faster than one column per entry. ``layout`` is
    :func:`~uav_secure_env.env.observation_layout`'s. Padded GDs (``params.gd_mask``) show as zeros.
    """
    xp = namespace(state.u)
    c, cfg = params.c, params.config
    b = params.num_envs
    rows = xp.arange(b)
    trows = rows if params.table_rows is None else params.table_rows
    n_slots = c.n_slots
    n = xp.minimum(state.slot, n_slots - 1)
    scale = cfg.position_scale_m
    # a position's entries: (x / scale, y / scale, (z - z_mid) / z_half), and a move's (no centre)
    centre, unit = xp.asarray((0.0, 0.0, c.z_mid)), xp.asarray((scale, scale, c.z_half))
    e_now = _per_slot(xp, params.e_track, n, trows, params.table_rows is None)
    e_next = _per_slot(xp, params.e_track, xp.minimum(n + 1, n_slots - 1), trows, params.table_rows is None)
    blocks = [((n_slots - 1 - n) / (n_slots - 1))[:, None]]
    blocks += [(p - centre) / unit for p in (state.u, state.j, e_now, e_next)]
    gd_xy, gd_sse = params.gd_xy, state.gd_sse
    if cfg.gd_order != "scenario":
        gd_xy, gd_sse = gd_xy[rows[:, None], params.order], gd_sse[rows[:, None], params.order]
    offsets = (state.u[:, None, :2] - gd_xy) / scale
    if params.gd_mask is not None:  # the padded GDs sit after the real ones in every order
        offsets = xp.where(params.gd_mask[:, :, None], offsets, 0.0)
    blocks.append(offsets.reshape(b, -1))
    blocks.append((state.j[:, :2] - params.pu) / scale)
    blocks.append(xp.minimum(xp.maximum(1.0 - state.energy / params.energy_norm, -1.0), 1.0))
    totals = xp.asarray(c.power_totals)
    with np.errstate(divide="ignore", invalid="ignore"):
        left = xp.where(totals > 0, 1.0 - state.spent / totals, 0.0)
    blocks.append(xp.minimum(xp.maximum(left, 0.0), 1.0))
    target = n_slots * c.r_min
    if traced(xp):  # R_min may be a traced number: no branch on it
        progress = xp.where(target > 0, xp.minimum(gd_sse / xp.where(target > 0, target, 1.0), 1.0), 1.0)
    else:
        progress = xp.minimum(gd_sse / target, 1.0) if target > 0 else xp.ones_like(gd_sse)
    if params.gd_mask is not None:
        progress = xp.where(params.gd_mask, progress, 0.0)
    blocks.append(progress)
    if cfg.residual_to != "none":  # the heuristic's next move and its powers, as the single environment's
        following = xp.minimum(n + 1, n_slots - 1)
        blocks += [(base[trows, following] - pos) / unit
                   for pos, base in ((state.u, params.base_u), (state.j, params.base_j))]
        blocks.append(params.base_fixed[trows, n][:, actions.IDX_P_GD:actions.IDX_P_J + 1])
    if cfg.observe_scenario:  # the GDs present (the padded ones sit after the real ones in every order), the numbers
        k = gd_xy.shape[1]
        blocks.append(xp.ones((b, k)) if params.gd_mask is None else xp.where(params.gd_mask, 1.0, 0.0))
        blocks.append(xp.broadcast_to(params.features, (b, params.features.shape[-1])))
    obs = xp.concatenate(blocks, axis=1)
    return obs if dtype is None else obs.astype(dtype)
