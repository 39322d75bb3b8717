"""One slot of the environment's dynamics: the pieces of the transition.

:mod:`~uav_secure_env.transition` calls these functions with ``[B]`` arrays (numpy or JAX) and
:mod:`~uav_secure_env.float_step` with Python floats (one environment); :mod:`uav_secure_env.xp` makes the
same code run on each. The physics
itself (rates, interference, propulsion) comes from :mod:`uav_secure_env.physics`; this module adds
the kinematic projections, the budget caps and the penalties of the reward.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import actions, budgets, physics
from .config import EnvConfig, gd_order
from .plan import tolerance
from .scenario import Scenario
from .xp import any_true, namespace, traced

__all__ = ["SCENARIO_FEATURES", "scenario_features", "StepConstants", "move_towards", "enforce_interference",
           "energy_left", "keep_apart",
           "ResidualBase", "residual_base", "residual_action", "penalty_it",
           "penalty_distance", "energy_overrun_growth", "rmin_shortfall"]


#: The scenario's numbers in the observation under ``EnvConfig.observe_scenario``, in order: name -> (the
#: :class:`Scenario` field, how it is mapped). Each is mapped so that the wide distribution's range
#: (:data:`uav_secure_env.randomizer.WIDE`) is [-1, 1] (Table III's values are 0, R_min's 0.3 is 0.2), clipped to
#: [-10, 10]:
#: Gamma (dB + 105) / 15; a budget (b / b_TableIII - 1) / 0.15; T (T / 40 s - 1) / 0.25; an average power
#: log2(P / P_TableIII); R_min (R_min / 0.25 - 1); r_E (r_E / 10 m - 1) / 0.5.
SCENARIO_FEATURES = {
    "gamma": ("gamma_w", lambda v, d: (10.0 * np.log10(v) - 10.0 * np.log10(d)) / 15.0),
    "u_hor_budget": ("u_hor_budget_w", lambda v, d: (v / d - 1.0) / 0.15),
    "u_ver_budget": ("u_ver_budget_w", lambda v, d: (v / d - 1.0) / 0.15),
    "j_hor_budget": ("j_hor_budget_w", lambda v, d: (v / d - 1.0) / 0.15),
    "j_ver_budget": ("j_ver_budget_w", lambda v, d: (v / d - 1.0) / 0.15),
    "duration": ("duration_s", lambda v, d: (v / d - 1.0) / 0.25),
    "p_gd_avg": ("p_gd_avg_w", lambda v, d: np.log2(v / d) if v > 0 else -10.0),
    "p_j_avg": ("p_j_avg_w", lambda v, d: np.log2(v / d) if v > 0 else -10.0),
    "r_min": ("r_min_bps_hz", lambda v, d: v / 0.25 - 1.0),
    "r_e": ("r_e_m", lambda v, d: (v / d - 1.0) / 0.5),
}
#: The entries' bound in the observation space.
SCENARIO_FEATURE_BOUND = 10.0


@lru_cache(maxsize=1)
def _table_iii() -> Scenario:
    """Table III's scenario (:class:`Scenario`'s defaults), validated once: the features' reference values."""
    return Scenario()


def scenario_features(scenario: Scenario) -> np.ndarray:
    """``[len(SCENARIO_FEATURES)]`` the observation's ``scenario`` entries of ``scenario`` (:data:`SCENARIO_FEATURES`,
    relative to :class:`Scenario`'s defaults, Table III's)."""
    table = _table_iii()
    values = [f(float(getattr(scenario, name)), float(getattr(table, name))) for name, f in SCENARIO_FEATURES.values()]
    return np.clip(np.asarray(values, dtype=float), -SCENARIO_FEATURE_BOUND, SCENARIO_FEATURE_BOUND)


@dataclass(frozen=True)
class StepConstants:
    """The scenario numbers one step needs, as plain floats (everything but the geometry of GDs, E and P).

    The allowances (``tol_*``, ``energy_allowed``) are :func:`~uav_secure_env.plan.tolerance`, shared
    with :func:`~uav_secure_env.plan.score_plan`, so a penalty is paid exactly when a constraint fails.
    """

    n_slots: int
    slot_s: float
    v_xy_max: float
    v_z_max: float
    h_min: float
    h_max: float
    z_mid: float  # the middle and half-width of [H_min, H_max]: the observation maps the band to [-1, 1]
    z_half: float
    p_gd_max: float
    p_j_max: float
    power_totals: tuple[float, float]  # N * P_ave of the GDs and of J (p01b, p01f)
    energy_totals: tuple[float, ...]  # (N - 1) * budget: U hor, U ver, J hor, J ver (p01d, p01e)
    energy_allowed: tuple[float, ...]
    energy_norm: tuple[float, ...]  # (N - 1) * max(budget, 1 W): the unit of an overrun's penalty
    gamma: float
    tol_it: float
    d_min: float
    tol_dist: float
    r_min: float
    tol_rmin: float
    rotor_u: tuple[float, ...]  # the rotor constants of propulsion_power_horizontal, in its keyword order
    rotor_j: tuple[float, ...]
    weight_u: float
    weight_j: float
    v_star_u: float  # the speed of least horizontal power (budgets.minimum_power_speed)
    v_star_j: float
    u_start: tuple[float, float, float]
    u_end: tuple[float, float, float]
    j_start: tuple[float, float, float]
    j_end: tuple[float, float, float]
    channel: physics.ChannelConstants

    @classmethod
    def of(cls, s: Scenario) -> "StepConstants":
        n = s.n_slots
        budget_w = (s.u_hor_budget_w, s.u_ver_budget_w, s.j_hor_budget_w, s.j_ver_budget_w)
        f = lambda v: tuple(float(x) for x in v)  # noqa: E731
        return cls(n_slots=n, slot_s=float(s.slot_s), v_xy_max=float(s.v_xy_max_mps), v_z_max=float(s.v_z_max_mps),
                   h_min=float(s.h_min_m), h_max=float(s.h_max_m), z_mid=(s.h_max_m + s.h_min_m) / 2.0,
                   z_half=(s.h_max_m - s.h_min_m) / 2.0, p_gd_max=float(s.p_gd_max_w),
                   p_j_max=float(s.p_j_max_w), power_totals=(n * s.p_gd_avg_w, n * s.p_j_avg_w),
                   energy_totals=tuple((n - 1) * b for b in budget_w),
                   energy_allowed=tuple((n - 1) * (b + tolerance(b, "propulsion")) for b in budget_w),
                   energy_norm=tuple((n - 1) * max(b, 1.0) for b in budget_w),
                   gamma=float(s.gamma_w), tol_it=tolerance(s.gamma_w, "interference"),
                   d_min=float(s.d_min_m),
                   tol_dist=tolerance(s.d_min_m, "length"), r_min=float(s.r_min_bps_hz),
                   tol_rmin=tolerance(s.r_min_bps_hz, "rate"),
                   rotor_u=_rotor_tuple(s.rotor("u")), rotor_j=_rotor_tuple(s.rotor("j")),
                   weight_u=float(s.weight("u")), weight_j=float(s.weight("j")),
                   v_star_u=budgets.minimum_power_speed(_rotor_tuple(s.rotor("u")), float(s.v_xy_max_mps)),
                   v_star_j=budgets.minimum_power_speed(_rotor_tuple(s.rotor("j")), float(s.v_xy_max_mps)),
                   u_start=f(s.u_start_m), u_end=f(s.u_end_m), j_start=f(s.j_start_m), j_end=f(s.j_end_m),
                   channel=physics.ChannelConstants.of(s))


_ROTOR_ORDER = ("p0", "p1", "tip_speed", "induced_velocity", "fuselage_drag_ratio", "air_density", "rotor_solidity",
                "disc_area")


def _rotor_tuple(rotor: dict) -> tuple[float, ...]:
    return tuple(float(rotor[name]) for name in _ROTOR_ORDER)


def move_towards(c: StepConstants, target, rotor, weight, x, y, z, vx, vy, vz, intervals_left, energy_left=None,
                 v_star=None):
    """The move of a UAV to the next slot at velocity ``(vx, vy, vz)``: ``(x', y', z', P_hor, P_ver)``.

    The speed limits are already in the velocity (:func:`~uav_secure_env.actions.decode_velocity`); the
    projections keep the final position ``target`` (a triple) reachable in ``intervals_left`` further intervals
    and the altitude in band (p01n-p01p). With ``energy_left`` (the horizontal and vertical energy left before the
    budget limit, W x intervals) the move is also projected onto the propulsion budgets
    (:mod:`~uav_secure_env.budgets`), with the UAV's ``rotor`` constants (in ``StepConstants.rotor_u``'s order),
    ``weight`` and speed of least power ``v_star``. P_hor is the horizontal power at the realised speed (speedxy),
    P_ver the vertical power at the realised climb rate (speedz). Floats, or arrays of the state's shape (the
    constants too): the vector environment moves U and J of all its environments as one batch of 2B UAVs.
    """
    xp = namespace(x)
    dt = c.slot_s
    tx, ty, tz = target
    nx, ny = actions.project_horizontal_xy(x, y, x + vx * dt, y + vy * dt, tx, ty, c.v_xy_max * dt, intervals_left)
    nz = z + vz * dt
    if energy_left is not None:
        hor_left, ver_left = energy_left
        nx, ny = budgets.project_horizontal_energy(x, y, nx, ny, tx, ty, hor_left, intervals_left, dt, rotor, v_star)
        low, high = budgets.vertical_energy_interval(z, tz, ver_left, weight, dt)
        nz = xp.minimum(xp.maximum(nz, low), high)  # the altitude band and the endpoint clamp below win
    nz = actions.project_vertical(nz, tz, c.v_z_max * dt, intervals_left, c.h_min, c.h_max)
    # the formulas of propulsion_power_horizontal / _vertical, without their input coercion
    dx, dy = nx - x, ny - y
    p_hor = physics._propulsion_horizontal(xp, xp.sqrt(dx * dx + dy * dy) / dt, *rotor)
    p_ver = weight * xp.maximum((nz - z) / dt, 0.0)
    return nx, ny, nz, p_hor, p_ver


def enforce_interference(c: StepConstants, p_gd, p_j, jx, jy, jz, pux, puy, gain_kp):
    """``(p_gd, p_j)`` both scaled down where they would put more than Gamma at P (``enforce_budgets``, IT).

    ``p_gd`` is the scheduled GD's power (zero where none is) and ``gain_kp`` its mean gain to P; the
    interference is computed as :func:`~uav_secure_env.physics.slot_kernel` computes it, operation for
    operation, so the kernel's value after the scaling is Gamma up to one rounding.
    """
    xp = namespace(jx)
    dx, dy = jx - pux, jy - puy
    interference = physics._jammer_interference(xp, p_j, xp.sqrt(dx * dx + dy * dy), jz, c.channel) + p_gd * gain_kp
    scale = budgets.interference_scale(interference, c.gamma)
    return p_gd * scale, p_j * scale


def energy_left(c: StepConstants, spent, uav: str):
    """``(horizontal, vertical)`` energy (W x intervals) that ``uav`` may still spend under ``enforce_budgets``:
    the budgets themselves (``energy_totals``, not their allowance) minus ``spent`` (U hor, U ver, J hor, J ver;
    floats or ``[..., 4]`` arrays' columns)."""
    i = 0 if uav == "u" else 2
    return c.energy_totals[i] - spent[i], c.energy_totals[i + 1] - spent[i + 1]


def keep_apart(c: StepConstants, u, j, u_next, j_next, e_next, intervals_left, spent):
    """The next altitudes ``(z_U', z_J')`` moved apart where U, J and E's estimate would be closer than D_min
    (``enforce_budgets``; best effort, :func:`~uav_secure_env.budgets.separate_vertically`): first U from J,
    then each from E. ``u``, ``j`` are the current and ``u_next``, ``j_next`` the moved positions, ``e_next``
    E's estimate in the next slot (triples of floats or arrays); ``spent`` the energy spent before the move.
    Each altitude stays within what the speed, band, endpoint and vertical budget allow.
    """
    xp = namespace(u[0])
    clear = c.d_min * c.d_min * (1.0 + 1e-9)  # pairs this far apart are left as they are, bit for bit
    if not (any_true(xp, _distance_sq(u_next, j_next) <= clear) or any_true(xp, _distance_sq(u_next, e_next) <= clear)
            or any_true(xp, _distance_sq(j_next, e_next) <= clear)):
        return u_next[2], j_next[2]
    ranges = []
    for uav, now, target, weight in (("u", u, c.u_end, c.weight_u), ("j", j, c.j_end, c.weight_j)):
        ranges.append(budgets.vertical_interval(now[2], target[2], energy_left(c, spent, uav)[1], weight, c.slot_s,
                                                c.v_z_max, intervals_left, c.h_min, c.h_max))
    dx, dy = u_next[0] - j_next[0], u_next[1] - j_next[1]
    zu, zj = budgets.separate_vertically(u_next[2], j_next[2], xp.sqrt(dx * dx + dy * dy), c.d_min, *ranges)
    heights = []
    for z, pos, limits in ((zu, u_next, ranges[0]), (zj, j_next, ranges[1])):
        dx, dy = pos[0] - e_next[0], pos[1] - e_next[1]
        z, _ = budgets.separate_vertically(z, e_next[2], xp.sqrt(dx * dx + dy * dy), c.d_min, limits,
                                           (e_next[2], e_next[2]))
        heights.append(z)
    return heights[0], heights[1]


def _distance_sq(a, b):
    dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return dx * dx + dy * dy + dz * dz


@dataclass(frozen=True)
class ResidualBase:
    """The heuristic plan a residual action corrects (``EnvConfig.residual_to``): U's and J's ``[N, 3]``
    positions, and per slot ``[N, 9 + K]`` the action entries it fixes in advance (zero velocities, its
    powers, +-0.5 scores for its scheduled GD in the observation's GD order)."""

    u: np.ndarray
    j: np.ndarray
    fixed: np.ndarray


def residual_base(scenario: Scenario, config: EnvConfig) -> ResidualBase | None:
    """The :class:`ResidualBase` of ``config.residual_to`` on ``scenario`` (None for ``"none"``): built once per
    scenario, base and GD order in a process and then reused (:data:`RESIDUAL_BASES_KEPT`; its arrays are read-only).
    A grading plays each of its scenarios again at every evaluation, and the searched tour takes a tenth of a second."""
    return None if config.residual_to == "none" else _base_entry(scenario, config)[0]


def residual_base_seconds(scenario: Scenario, config: EnvConfig) -> float:
    """Seconds the first build of :func:`residual_base` took here: its base's plan, which an environment builds at
    reset on a residual policy's behalf, so part of that policy's decision time (0 without a base)."""
    return 0.0 if config.residual_to == "none" else _base_entry(scenario, config)[1]


def _base_entry(scenario: Scenario, config: EnvConfig) -> tuple[ResidualBase, float]:
    """:func:`_built_base` of ``config``'s base and GD order, keyed also on the searched tour's implementation
    (:func:`~uav_secure_env.tour_search.set_search_backend`), whose plans agree to float rounding."""
    from .tour_search import search_backend

    return _built_base(scenario, config.residual_to, config.gd_order, search_backend())


#: The residual bases :func:`residual_base` keeps, the least recently used dropped first (a few kB each).
RESIDUAL_BASES_KEPT = 1024


@lru_cache(maxsize=RESIDUAL_BASES_KEPT)
def _built_base(scenario: Scenario, residual_to: str, order: str, backend: str) -> tuple[ResidualBase, float]:
    """:func:`residual_base` and the seconds its plan took (a registered base's plan is a function of the scenario),
    after the base's one-off set-up for the scenario's shape (``Baseline.prepare``: a compilation), which is not
    counted: it is paid once per process and shape, as loading a policy is."""
    from . import baselines

    del backend  # a cache key only
    s = scenario
    plan, seconds = baselines.get(residual_to).timed_plan(s)
    position = {k: i for i, k in enumerate(gd_order(s.gd_xy, order))}
    position[-1] = s.n_gds
    fixed = np.zeros((s.n_slots, actions.action_size(s.n_gds)))
    fixed[:, actions.IDX_P_GD] = 2.0 * plan.p_gd / s.p_gd_max_w - 1.0
    fixed[:, actions.IDX_P_J] = 2.0 * plan.p_j / s.p_j_max_w - 1.0
    fixed[:, actions.IDX_SCHEDULE:] = -0.5
    fixed[np.arange(s.n_slots), actions.IDX_SCHEDULE + np.array([position[int(k)] for k in plan.schedule])] = 0.5
    arrays = [np.array(a) for a in (plan.u, plan.j, fixed)]
    for a in arrays:
        a.setflags(write=False)
    return ResidualBase(*arrays), seconds


def residual_action(c: StepConstants, action: np.ndarray, fixed: np.ndarray, u, j, u_target, j_target) -> np.ndarray:
    """The action applied under ``residual_to``: ``action`` (clipped to [-1, 1]) plus the heuristic's.

    ``fixed`` is :class:`ResidualBase`'s row of the slot; the velocities fly from ``u``, ``j`` towards the
    heuristic's next positions ``u_target``, ``j_target`` (``[..., 3]`` arrays). The velocity and power
    entries of the sum are clipped to [-1, 1]; the scores (in [-1.5, 1.5]) are divided by 1.5, which
    keeps them in the action box without changing their argmax.
    """
    xp = namespace(action)
    scale = xp.asarray([c.v_xy_max, c.v_xy_max, c.v_z_max]) * c.slot_s
    out = action + fixed
    u, j, u_target, j_target = (xp.asarray(v) for v in (u, j, u_target, j_target))
    velocities = out[..., 0:6] + xp.concatenate(((u_target - u) / scale, (j_target - j) / scale), axis=-1)
    head = xp.concatenate((velocities, out[..., 6:actions.IDX_SCHEDULE]), axis=-1)
    return xp.concatenate((xp.minimum(xp.maximum(head, -1.0), 1.0), out[..., actions.IDX_SCHEDULE:] / 1.5), axis=-1)


def penalty_it(c: StepConstants, cfg: EnvConfig, interference):
    """``it_penalty * (I/Gamma - 1) / N`` where the interference at P exceeds Gamma (IT)."""
    xp = namespace(interference)
    return xp.where(interference > c.gamma + c.tol_it, cfg.it_penalty * (interference / c.gamma - 1.0) / c.n_slots,
                    0.0)


def penalty_distance(c: StepConstants, cfg: EnvConfig, u, j, e):
    """``distance_penalty * sum (1 - d/D_min) / N`` over the pairs of U, J and E closer than D_min (p01q).

    ``u``, ``j`` and ``e`` are ``(x, y, z)`` triples of floats or arrays.
    """
    xp = namespace(u[0])
    breach = 0.0
    limit = c.d_min - c.tol_dist
    if traced(xp) or limit > 0.0:  # (with limit <= 0 no pair breaches it)
        for a, b in ((u, j), (u, e), (j, e)):
            dx, dy, dz = a[0] - b[0], a[1] - b[1], a[2] - b[2]
            d_sq = dx * dx + dy * dy + dz * dz
            if any_true(xp, d_sq < 1.000001 * limit * limit):  # a cheap pre-check; the test itself is on d
                d = xp.sqrt(d_sq)
                breach = breach + xp.where(d < limit, 1.0 - d / c.d_min, 0.0)
    return cfg.distance_penalty * breach / c.n_slots


def energy_overrun_growth(spent_before, spent_after, allowed: float, total: float, norm: float):
    """How much one budget's overrun grew in a step, in units of ``norm`` (p01d, p01e).

    An overrun counts from the budget itself once the spending passes the allowance, so the
    penalty starts exactly where :func:`~uav_secure_env.plan.score_plan` calls the budget broken.
    """
    xp = namespace(spent_before, spent_after)
    before = xp.where(spent_before > allowed, spent_before - total, 0.0)
    after = xp.where(spent_after > allowed, spent_after - total, 0.0)
    return (after - before) / norm


def rmin_shortfall(c: StepConstants, average_sse):
    """``max(0, 1 - SSE_k / R_min)`` of each GD whose average secrecy SE misses R_min (p01r)."""
    xp = namespace(average_sse)
    return xp.where(average_sse < c.r_min - c.tol_rmin, 1.0 - average_sse / c.r_min, 0.0)
