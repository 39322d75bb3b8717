"""The physics of the paper, in one module: channels, rates, interference and propulsion.

Every formula of the System Model that the environment, the solver and the reports need lives here,
as a pure numpy function that broadcasts over any leading batch dimensions (slots, environments,
candidate positions). Nothing else in the toolkit recomputes a channel, a rate, the interference at
the primary user or a propulsion power. Equation labels refer to
``shared/paper/dual_uav_secure_underlay.tex``.

Every function also takes plain Python floats and then computes with :mod:`math` (see
:mod:`uav_secure_env.xp`): the single environment's step uses that path, the vector environment
and the solver the numpy one, and both run the same formula code.

Conventions: distances in metres, powers in watts, gains and SNRs linear, rates (spectral
efficiencies) in bps/Hz, angles in degrees (as in the paper's LoS-probability model).

The low-level functions take every constant as a keyword argument, so they can be checked against
hand-computed values without a scenario; :func:`slot_outcome` bundles them for a
:class:`~uav_secure_env.scenario.Scenario` and is the single evaluation used by the environment's
step and by :func:`~uav_secure_env.plan.score_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .xp import arctan2, namespace, power

__all__ = [
    "elevation_deg",
    "los_probability",
    "ground_to_air_gains",
    "expected_rate_gd_to_u",
    "rate_gd_to_u_lower_bound",
    "a2a_gain",
    "jammer_to_eavesdropper_gain_lb",
    "eavesdropper_channel_ub",
    "eavesdropper_rate_ub",
    "secrecy_rate",
    "mean_gain_gd_to_pu",
    "jammer_interference_at_pu",
    "interference_at_pu",
    "propulsion_power_horizontal",
    "propulsion_power_vertical",
    "minimum_mean_horizontal_power",
    "channel_constants",
    "ChannelConstants",
    "slot_kernel",
    "eavesdropper_channel_table",
    "SlotOutcome",
    "slot_outcome",
]

_LN2 = float(np.log(2.0))  # log2(1 + x) is computed as log1p(x) / ln 2, accurate for small x


# ----------------------------------------------------------------------------- the formulas
# Each ``_name(xp, ..., c)`` below holds one formula of the paper, written once against the array
# namespace ``xp`` (uav_secure_env.xp), with the constants as attributes of ``c`` (a
# ChannelConstants, or a SimpleNamespace built by a public function), so that slot_kernel can chain
# them without re-dispatching; the public functions after them coerce their inputs and call them.


def _elevation(xp, height, horizontal_distance):
    """(p01h, p01i): ``arctan2`` makes a node straight overhead exactly 90 degrees."""
    return xp.degrees(arctan2(xp, height, horizontal_distance))


def _los(xp, elevation, a, b):
    """Al-Hourani LoS probability."""
    return 1.0 / (1.0 + a * xp.exp(-b * (elevation - a)))


def _g2a_gains(xp, distance_sq, c):
    """``(h^L, h^N) = (rho0 d^-alpha_L, mu rho0 d^-alpha_N)`` from the squared distance ``d^2``."""
    return (c.rho0 * power(xp, distance_sq, -c.alpha_los / 2.0),
            c.mu * c.rho0 * power(xp, distance_sq, -c.alpha_nlos / 2.0))


def _g2a_channel(xp, horizontal_distance, height, c):
    """``(P^L, h^L, h^N)`` of a ground-to-air link."""
    p_los = _los(xp, _elevation(xp, height, horizontal_distance), c.plos_a, c.plos_b)
    return (p_los, *_g2a_gains(xp, horizontal_distance * horizontal_distance + height * height, c))


def _g2a_rates(xp, power, horizontal_distance, height, c):
    """LoS probability and the LoS / NLoS rates of a ground-to-air link with noise only."""
    p_los, h_los, h_nlos = _g2a_channel(xp, horizontal_distance, height, c)
    return p_los, xp.log1p(power * h_los / c.noise_power) / _LN2, xp.log1p(power * h_nlos / c.noise_power) / _LN2


#: Smallest squared J -> E distance in the gain, m^2 (1 mm): the far-field model rho0 / d^2 has no
#: meaning at d = 0, which only r_E = 0 with J exactly at E's estimate reaches.
MIN_A2A_DISTANCE_SQ = 1e-6


def _a2a_gain(xp, distance_sq, rho0):
    """``rho0 / d^2``, with ``d^2`` floored at :data:`MIN_A2A_DISTANCE_SQ`."""
    return rho0 / xp.maximum(distance_sq, MIN_A2A_DISTANCE_SQ)


def _jammer_gain_lb(xp, horizontal_distance_to_estimate, height_difference, r_e, rho0):
    """h_JE^lb: E may be up to r_E further from J than its estimate."""
    d = horizontal_distance_to_estimate + r_e
    return _a2a_gain(xp, d * d + height_difference * height_difference, rho0)


def _eavesdropper_channel_ub(xp, gd_to_estimate_distance, height_e, c):
    """``(P^{L,ub}, h^{L,ub}, h^{N,ub})``: E may be up to r_E closer to D_k than its estimate."""
    return _g2a_channel(xp, xp.maximum(gd_to_estimate_distance - c.r_e, 0.0), height_e, c)


def _eavesdropper_rate_ub(xp, power_gd, power_j, gd_to_estimate_distance, height_e, j_to_estimate_distance,
                          height_difference_je, c):
    channel = _eavesdropper_channel_ub(xp, gd_to_estimate_distance, height_e, c)
    return _eavesdropper_rate_given_channel(xp, power_gd, power_j, channel, j_to_estimate_distance,
                                            height_difference_je, c)


def _eavesdropper_rate_given_channel(xp, power_gd, power_j, channel, j_to_estimate_distance, height_difference_je, c):
    """E's rate upper bound from its worst-case channel ``(P^{L,ub}, h^{L,ub}, h^{N,ub})`` and J's jamming."""
    p_los, h_los, h_nlos = channel
    denominator = c.noise_power + power_j * _jammer_gain_lb(xp, j_to_estimate_distance, height_difference_je, c.r_e,
                                                            c.rho0)
    return (p_los * xp.log1p(power_gd * h_los / denominator) / _LN2
            + (1.0 - p_los) * xp.log1p(power_gd * h_nlos / denominator) / _LN2)


def _jammer_interference(xp, power_j, horizontal_distance, height, c):
    p_los, h_los, h_nlos = _g2a_channel(xp, horizontal_distance, height, c)
    return power_j * (p_los * h_los + (1.0 - p_los) * h_nlos)


def _propulsion_horizontal(xp, v, p0, p1, tip_speed, induced_velocity, fuselage_drag_ratio, air_density,
                           rotor_solidity, disc_area):
    x = v * v / (2.0 * induced_velocity * induced_velocity)
    induced = p1 * xp.sqrt(1.0 / (xp.sqrt(1.0 + x * x) + x))
    blade = p0 * (1.0 + 3.0 * v * v / (tip_speed * tip_speed))
    parasite = 0.5 * fuselage_drag_ratio * air_density * rotor_solidity * disc_area * v * v * v
    return blade + parasite + induced


def _coerce(*values):
    """The namespace of ``values`` and the values as float arrays (numpy) or as they are (scalars)."""
    xp = namespace(*values)
    if xp is np:
        values = tuple(np.asarray(v, dtype=float) for v in values)
    return (xp, *values)


# ----------------------------------------------------------------------------- the public functions
def elevation_deg(height, horizontal_distance):
    """Elevation angle in degrees, ``theta = (180/pi) arctan(z / ||q - w||)`` (p01h, p01i).

    ``arctan2`` makes a node straight overhead (zero horizontal distance) exactly 90 degrees.
    """
    return _elevation(*_coerce(height, horizontal_distance))


def los_probability(elevation, *, a: float, b: float):
    """Probability of a line-of-sight link, ``P^L = 1 / (1 + a exp(-b (theta - a)))`` (Al-Hourani model).

    ``elevation`` is in degrees; ``a`` and ``b`` are the environment constants of Table III.
    """
    return _los(*_coerce(elevation), a, b)


def ground_to_air_gains(distance, *, rho0: float, mu: float, alpha_los: float, alpha_nlos: float):
    """LoS and NLoS channel gains ``h^L = rho0 d^-alpha_L`` and ``h^N = mu rho0 d^-alpha_N``."""
    xp, d = _coerce(distance)
    return _g2a_gains(xp, d * d, SimpleNamespace(rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos))


def expected_rate_gd_to_u(power, horizontal_distance, height, *, rho0, mu, alpha_los, alpha_nlos, plos_a, plos_b,
                          noise_power):
    """Expected SE from D_k to U over the PLoS mixture, ``P^L R^L + (1 - P^L) R^N`` (expectedRkU).

    ``horizontal_distance`` is ``||q_U - w_k||`` and ``height`` is ``z_U``.
    """
    c = SimpleNamespace(rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a, plos_b=plos_b,
                        noise_power=noise_power)
    p_los, r_los, r_nlos = _g2a_rates(*_coerce(power, horizontal_distance, height), c)
    return p_los * r_los + (1.0 - p_los) * r_nlos


def rate_gd_to_u_lower_bound(power, horizontal_distance, height, *, rho0, alpha_los, plos_a, plos_b, noise_power):
    """LoS-only lower bound of the expected SE, ``P^L log2(1 + P_k h^L / sigma^2)`` (keda1).

    It drops the non-negative NLoS term of (expectedRkU), so it never exceeds
    :func:`expected_rate_gd_to_u`. This is the rate of the paper's objective.
    """
    c = SimpleNamespace(rho0=rho0, mu=0.0, alpha_los=alpha_los, alpha_nlos=alpha_los, plos_a=plos_a, plos_b=plos_b,
                        noise_power=noise_power)  # the NLoS term is not used
    p_los, r_los, _ = _g2a_rates(*_coerce(power, horizontal_distance, height), c)
    return p_los * r_los


def a2a_gain(distance_sq, *, rho0: float):
    """Air-to-air LoS channel gain ``h = rho0 / d^2`` for a squared 3D distance ``d^2`` (eq. h_JE).

    ``d^2`` is floored at :data:`MIN_A2A_DISTANCE_SQ` (1 mm^2), as in the jamming gain.
    """
    return _a2a_gain(*_coerce(distance_sq), rho0)


def jammer_to_eavesdropper_gain_lb(horizontal_distance_to_estimate, height_difference, *, r_e: float, rho0: float):
    """Worst-case (smallest) J -> E gain under the bounded location error (h_JE^lb).

    ``h_JE^lb = rho0 / ((||q_J - q_E_hat|| + r_E)^2 + (z_J - z_E)^2)``: E may be up to ``r_E`` further
    from J than its estimate (triangle inequality). The squared distance is floored at
    :data:`MIN_A2A_DISTANCE_SQ` (1 mm), where the far-field model stops meaning anything.
    """
    return _jammer_gain_lb(*_coerce(horizontal_distance_to_estimate, height_difference), r_e, rho0)


def eavesdropper_channel_ub(gd_to_estimate_distance, height_e, *, r_e, rho0, mu, alpha_los, alpha_nlos, plos_a,
                            plos_b):
    """Worst-case D_k -> E channel under the location error: ``(P^{L,ub}, h^{L,ub}, h^{N,ub})``.

    E may be up to ``r_E`` closer to D_k than its estimate, so the horizontal distance is at least
    ``||q_E_hat - w_k|| - r_E`` (clamped at zero): this raises h_kE^{L,ub}, h_kE^{N,ub} and the
    elevation theta_kE^ub, hence the LoS probability P_kE^{L,ub}.
    """
    c = SimpleNamespace(r_e=r_e, rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a,
                        plos_b=plos_b)
    return _eavesdropper_channel_ub(*_coerce(gd_to_estimate_distance, height_e), c)


def eavesdropper_rate_ub(power_gd, power_j, gd_to_estimate_distance, height_e, j_to_estimate_distance,
                         height_difference_je, *, r_e, rho0, mu, alpha_los, alpha_nlos, plos_a, plos_b, noise_power):
    """Upper bound of E's expected SE under the location error ``r_E`` (expectedRkE with h^ub, P^L,ub).

    The D_k -> E channel is :func:`eavesdropper_channel_ub` and the jamming gain is at least
    h_JE^lb (:func:`jammer_to_eavesdropper_gain_lb`). Because R^L >= R^N, the mixture grows with
    the LoS probability, so using P^{L,ub} gives an upper bound.
    """
    c = SimpleNamespace(r_e=r_e, rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a,
                        plos_b=plos_b, noise_power=noise_power)
    return _eavesdropper_rate_ub(*_coerce(power_gd, power_j, gd_to_estimate_distance, height_e,
                                          j_to_estimate_distance, height_difference_je), c)


def secrecy_rate(rate_legitimate, rate_eavesdropper):
    """Secrecy SE ``[R_U - R_E]^+`` (securerate1); with (keda1) and R^ub it is the paper's lower bound."""
    xp, r_u, r_e = _coerce(rate_legitimate, rate_eavesdropper)
    return xp.maximum(r_u - r_e, 0.0)


def mean_gain_gd_to_pu(distance, *, rho0: float, alpha_pu: float):
    """Mean D_k -> P gain ``E[h_kP] = rho0 / d_kP^alpha_P`` (unit-mean exponential fading xi_kP, eq. IT)."""
    return rho0 * _coerce(distance)[1] ** (-alpha_pu)


def jammer_interference_at_pu(power_j, horizontal_distance, height, *, rho0, mu, alpha_los, alpha_nlos, plos_a,
                              plos_b):
    """J's expected interference at P, ``P_JP^L P_J rho0 d^-alpha_L + P_JP^N P_J mu rho0 d^-alpha_N`` (IT)."""
    c = SimpleNamespace(rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a, plos_b=plos_b)
    return _jammer_interference(*_coerce(power_j, horizontal_distance, height), c)


def interference_at_pu(power_j, j_to_pu_distance, height_j, power_gd_scheduled, mean_gain_scheduled, *, rho0, mu,
                       alpha_los, alpha_nlos, plos_a, plos_b):
    """Total expected interference at P in one slot, the left side of (IT).

    ``power_gd_scheduled * mean_gain_scheduled`` is ``sum_k a_k[n] P_k[n] E[h_kP]`` for a one-hot
    schedule (pass zero power when no GD is scheduled).
    """
    xp, p_j, d, z, p_gd, gain = _coerce(power_j, j_to_pu_distance, height_j, power_gd_scheduled, mean_gain_scheduled)
    c = SimpleNamespace(rho0=rho0, mu=mu, alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a, plos_b=plos_b)
    return _jammer_interference(xp, p_j, d, z, c) + p_gd * gain


def propulsion_power_horizontal(speed, *, p0, p1, tip_speed, induced_velocity, fuselage_drag_ratio, air_density,
                                rotor_solidity, disc_area):
    """Rotary-wing horizontal propulsion power at horizontal speed ``V`` (speedxy; Zeng et al. 2019).

    ``P0 (1 + 3V^2/U_tip^2) + 0.5 d0 rho s A V^3 + P1 (sqrt(1 + V^4/(4 v0^4)) - V^2/(2 v0^2))^(1/2)``.
    The induced term uses the identity ``sqrt(1 + x^2) - x = 1 / (sqrt(1 + x^2) + x)`` so that it
    stays accurate at high speed. At ``V = 0`` it is the hover power ``P0 + P1``.
    """
    return _propulsion_horizontal(*_coerce(speed), p0, p1, tip_speed, induced_velocity, fuselage_drag_ratio,
                                  air_density, rotor_solidity, disc_area)


def propulsion_power_vertical(vertical_speed, *, weight):
    """Vertical propulsion power ``W v_z`` when climbing and zero when descending (speedz)."""
    xp, v = _coerce(vertical_speed)
    return weight * xp.maximum(v, 0.0)


def channel_constants(scenario) -> dict:
    """The channel constants of a scenario as the keyword arguments of the functions above."""
    s = scenario
    return dict(rho0=s.rho0, mu=s.mu, alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos, plos_a=s.plos_a, plos_b=s.plos_b)


@dataclass(frozen=True)
class ChannelConstants:
    """The scenario constants that :func:`slot_kernel` needs, as plain floats."""

    rho0: float
    mu: float
    alpha_los: float
    alpha_nlos: float
    plos_a: float
    plos_b: float
    noise_power: float
    r_e: float

    @classmethod
    def of(cls, scenario) -> "ChannelConstants":
        s = scenario
        return cls(rho0=float(s.rho0), mu=float(s.mu), alpha_los=float(s.alpha_los), alpha_nlos=float(s.alpha_nlos),
                   plos_a=float(s.plos_a), plos_b=float(s.plos_b), noise_power=float(s.noise_power_w),
                   r_e=float(s.r_e_m))


def slot_kernel(c: ChannelConstants, ux, uy, uz, jx, jy, jz, ex, ey, ez, wx, wy, gain_kp, pux, puy, p_gd, p_j,
                active, e_channel=None):
    """The per-slot rates, secrecy SE and interference, coordinate by coordinate.

    Positions: U ``(ux, uy, uz)``, J ``(jx, jy, jz)``, E's estimate ``(ex, ey, ez)``, the scheduled
    GD ``(wx, wy)`` with mean gain ``gain_kp`` to P (:func:`mean_gain_gd_to_pu`) and P ``(pux,
    puy)``; powers in W; ``active`` is False in slots where no GD is scheduled. Every argument is a
    float (the single environment) or an array of one broadcast shape (a batch of slots or
    environments). ``e_channel`` is the scheduled GD's worst-case channel to E,
    :func:`eavesdropper_channel_ub` of ``||q_E_hat - w_k||`` and ``z_E``; it depends on the slot and
    the GD only, so the environments look it up in :func:`eavesdropper_channel_table` (computed
    here when it is None). Returns ``(rate_u, rate_u_expected, rate_e, sse, sse_exact,
    interference)`` as in :class:`SlotOutcome`.
    """
    xp = namespace(ux, jx, ex, wx, gain_kp, pux, p_gd, p_j, active)
    p = xp.where(active, p_gd, 0.0)
    sqrt = xp.sqrt  # horizontal distances as sqrt(dx^2 + dy^2): a tenth of the cost of numpy's hypot
    dx, dy = ux - wx, uy - wy
    p_los, r_los, r_nlos = _g2a_rates(xp, p, sqrt(dx * dx + dy * dy), uz, c)
    rate_u = p_los * r_los  # (keda1), as rate_gd_to_u_lower_bound
    rate_u_exp = rate_u + (1.0 - p_los) * r_nlos  # (expectedRkU), as expected_rate_gd_to_u
    if e_channel is None:
        dx, dy = ex - wx, ey - wy
        e_channel = _eavesdropper_channel_ub(xp, sqrt(dx * dx + dy * dy), ez, c)
    dx, dy = jx - ex, jy - ey
    rate_e = _eavesdropper_rate_given_channel(xp, p, p_j, e_channel, sqrt(dx * dx + dy * dy), jz - ez, c)
    dx, dy = jx - pux, jy - puy
    interference = _jammer_interference(xp, p_j, sqrt(dx * dx + dy * dy), jz, c) + p * gain_kp
    rate_u = xp.where(active, rate_u, 0.0)
    rate_u_exp = xp.where(active, rate_u_exp, 0.0)
    rate_e = xp.where(active, rate_e, 0.0)
    return (rate_u, rate_u_exp, rate_e, xp.maximum(rate_u - rate_e, 0.0), xp.maximum(rate_u_exp - rate_e, 0.0),
            interference)


def eavesdropper_channel_table(c: ChannelConstants, e_track, gd_xy) -> np.ndarray:
    """``[3, ..., N, K]``: E's worst-case channel ``(P^{L,ub}, h^{L,ub}, h^{N,ub})`` from each GD in each slot.

    ``e_track`` is ``[..., N, 3]`` (E's estimated positions) and ``gd_xy`` ``[..., K, 2]``; the
    channel is :func:`eavesdropper_channel_ub` of the horizontal distance and E's altitude.
    """
    e_track, gd_xy = np.asarray(e_track, dtype=float), np.asarray(gd_xy, dtype=float)
    dx = e_track[..., :, None, 0] - gd_xy[..., None, :, 0]
    dy = e_track[..., :, None, 1] - gd_xy[..., None, :, 1]
    z = np.broadcast_to(e_track[..., :, None, 2], dx.shape)
    return np.stack(_eavesdropper_channel_ub(np, np.sqrt(dx * dx + dy * dy), z, c))


@dataclass(frozen=True)
class SlotOutcome:
    """Per-slot quantities of one or many slots, all with the broadcast shape of the inputs.

    Attributes:
        rate_u: LoS lower bound of the scheduled GD's SE at U (keda1), bps/Hz.
        rate_u_expected: full PLoS expected SE at U (expectedRkU), bps/Hz.
        rate_e: upper bound of E's SE (expectedRkE with the r_E bounds), bps/Hz.
        sse: the paper's secrecy SE lower bound ``[rate_u - rate_e]^+`` (objective p01a).
        sse_exact: ``[rate_u_expected - rate_e]^+``, the expected-SE variant.
        interference: expected interference at P (left side of IT), W.
    All rates are zero in slots where no GD is scheduled (schedule == -1).
    """

    rate_u: np.ndarray
    rate_u_expected: np.ndarray
    rate_e: np.ndarray
    sse: np.ndarray
    sse_exact: np.ndarray
    interference: np.ndarray


def slot_outcome(scenario, u, j, e_hat, p_gd, p_j, schedule) -> SlotOutcome:
    """Rates, secrecy SE and interference of slots given positions, powers and the schedule.

    Args:
        scenario: a :class:`~uav_secure_env.scenario.Scenario` (its constants and geometry).
        u, j, e_hat: positions ``[..., 3]`` of U, J and E's estimate (x, y, z in metres).
        p_gd: ``[...]`` transmit power of the scheduled GD in W (ignored where schedule == -1).
        p_j: ``[...]`` jamming power of J in W.
        schedule: ``[...]`` integer index of the scheduled GD, or -1 for none (diaodu1).
    """
    s = scenario
    u = np.asarray(u, dtype=float)
    j = np.asarray(j, dtype=float)
    e_hat = np.asarray(e_hat, dtype=float)
    k = np.asarray(schedule, dtype=np.int64)
    w = s.gd_xy[np.maximum(k, 0)]
    pu = s.pu_xy
    terms = slot_kernel(ChannelConstants.of(s), u[..., 0], u[..., 1], u[..., 2], j[..., 0], j[..., 1], j[..., 2],
                        e_hat[..., 0], e_hat[..., 1], e_hat[..., 2], w[..., 0], w[..., 1],
                        s.gd_pu_mean_gain[np.maximum(k, 0)], pu[0], pu[1], np.asarray(p_gd, dtype=float),
                        np.asarray(p_j, dtype=float), k >= 0)
    return SlotOutcome(*(np.asarray(t, dtype=float) for t in terms))


def minimum_mean_horizontal_power(mean_speed, *, max_speed, rotor, grid_points: int = 4001) -> float:
    """Smallest average horizontal propulsion power of any flight whose average speed is ``mean_speed``.

    A UAV that must cover a straight distance D in M intervals of length dt flies at an average
    speed of at least ``D / (M dt)``; mixing speeds in [0, max_speed] lets it reach any average of
    the lower convex envelope of :func:`propulsion_power_horizontal`. The function returns that
    envelope at ``max(mean_speed, argmin)`` (flying faster than needed is allowed, detours absorb
    the distance), a necessary budget for (p01d). ``rotor`` is a mapping of the keyword arguments
    of :func:`propulsion_power_horizontal`. The envelope is the lower hull of ``grid_points``
    samples, linearly interpolated: it overestimates the true envelope by at most about 1e-5 W for
    the default rotor, so callers compare budgets with a tolerance of 1e-3 W.
    """
    v = np.linspace(0.0, max_speed, grid_points)
    p = propulsion_power_horizontal(v, **rotor)
    hull: list[int] = []  # lower convex hull (monotone chain) of the points (v, p)
    for i in range(grid_points):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            if (v[b] - v[a]) * (p[i] - p[a]) - (p[b] - p[a]) * (v[i] - v[a]) <= 0.0:
                hull.pop()
            else:
                break
        hull.append(i)
    vh, ph = v[hull], p[hull]
    target = min(max(float(mean_speed), float(vh[np.argmin(ph)])), max_speed)
    return float(np.interp(target, vh, ph))
