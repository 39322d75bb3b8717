"""The physics of the paper, in one module: channels, rates, interference and propulsion.

Every formula of the System Model that the environment, the solver and the reports need lives here,
as a pure numpy function that broadcasts over any leading batch dimensions (slots, environments,
candidate positions). Nothing else in the toolkit recomputes a channel, a rate, the interference at
the primary user or a propulsion power. Equation labels refer to
``shared/paper/dual_uav_secure_underlay.tex``.

Conventions: distances in metres, powers in watts, gains and SNRs linear, rates (spectral
efficiencies) in bps/Hz, angles in degrees (as in the paper's LoS-probability model).

The low-level functions take every constant as a keyword argument, so they can be checked against
hand-computed values without a scenario; :func:`slot_outcome` bundles them for a
:class:`~uav_secure_env.scenario.Scenario` and is the single evaluation used by the environment's
step and by :func:`~uav_secure_env.plan.score_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
    "SlotOutcome",
    "slot_outcome",
]

_LN2 = float(np.log(2.0))


def _log2_1p(x: np.ndarray) -> np.ndarray:
    """``log2(1 + x)`` computed accurately for small ``x``."""
    return np.log1p(x) / _LN2


def elevation_deg(height, horizontal_distance):
    """Elevation angle in degrees, ``theta = (180/pi) arctan(z / ||q - w||)`` (p01h, p01i).

    ``arctan2`` makes a node straight overhead (zero horizontal distance) exactly 90 degrees.
    """
    return np.degrees(np.arctan2(height, horizontal_distance))


def los_probability(elevation, *, a: float, b: float):
    """Probability of a line-of-sight link, ``P^L = 1 / (1 + a exp(-b (theta - a)))`` (Al-Hourani model).

    ``elevation`` is in degrees; ``a`` and ``b`` are the environment constants of Table III.
    """
    return 1.0 / (1.0 + a * np.exp(-b * (np.asarray(elevation, dtype=float) - a)))


def ground_to_air_gains(distance, *, rho0: float, mu: float, alpha_los: float, alpha_nlos: float):
    """LoS and NLoS channel gains ``h^L = rho0 d^-alpha_L`` and ``h^N = mu rho0 d^-alpha_N``."""
    d = np.asarray(distance, dtype=float)
    return rho0 * d ** (-alpha_los), mu * rho0 * d ** (-alpha_nlos)


def _g2a_rates(power, horizontal_distance, height, *, rho0, mu, alpha_los, alpha_nlos, plos_a, plos_b, noise_power):
    """LoS probability and the LoS / NLoS rates of a ground-to-air link with noise only."""
    h_xy = np.asarray(horizontal_distance, dtype=float)
    z = np.asarray(height, dtype=float)
    p_los = los_probability(elevation_deg(z, h_xy), a=plos_a, b=plos_b)
    h_los, h_nlos = ground_to_air_gains(np.sqrt(h_xy**2 + z**2), rho0=rho0, mu=mu, alpha_los=alpha_los,
                                        alpha_nlos=alpha_nlos)
    p = np.asarray(power, dtype=float)
    return p_los, _log2_1p(p * h_los / noise_power), _log2_1p(p * h_nlos / noise_power)


def expected_rate_gd_to_u(power, horizontal_distance, height, *, rho0, mu, alpha_los, alpha_nlos, plos_a, plos_b,
                          noise_power):
    """Expected SE from D_k to U over the PLoS mixture, ``P^L R^L + (1 - P^L) R^N`` (expectedRkU).

    ``horizontal_distance`` is ``||q_U - w_k||`` and ``height`` is ``z_U``.
    """
    p_los, r_los, r_nlos = _g2a_rates(power, horizontal_distance, height, rho0=rho0, mu=mu, alpha_los=alpha_los,
                                      alpha_nlos=alpha_nlos, plos_a=plos_a, plos_b=plos_b, noise_power=noise_power)
    return p_los * r_los + (1.0 - p_los) * r_nlos


def rate_gd_to_u_lower_bound(power, horizontal_distance, height, *, rho0, alpha_los, plos_a, plos_b, noise_power):
    """LoS-only lower bound of the expected SE, ``P^L log2(1 + P_k h^L / sigma^2)`` (keda1).

    It drops the non-negative NLoS term of (expectedRkU), so it never exceeds
    :func:`expected_rate_gd_to_u`. This is the rate of the paper's objective.
    """
    h_xy = np.asarray(horizontal_distance, dtype=float)
    z = np.asarray(height, dtype=float)
    p_los = los_probability(elevation_deg(z, h_xy), a=plos_a, b=plos_b)
    h_los = rho0 * (h_xy**2 + z**2) ** (-alpha_los / 2.0)
    return p_los * _log2_1p(np.asarray(power, dtype=float) * h_los / noise_power)


def a2a_gain(distance_sq, *, rho0: float):
    """Air-to-air LoS channel gain ``h = rho0 / d^2`` for a squared 3D distance ``d^2`` (eq. h_JE)."""
    return rho0 / np.asarray(distance_sq, dtype=float)


def jammer_to_eavesdropper_gain_lb(horizontal_distance_to_estimate, height_difference, *, r_e: float, rho0: float):
    """Worst-case (smallest) J -> E gain under the bounded location error (h_JE^lb).

    ``h_JE^lb = rho0 / ((||q_J - q_E_hat|| + r_E)^2 + (z_J - z_E)^2)``: E may be up to ``r_E`` further
    from J than its estimate (triangle inequality).
    """
    d = np.asarray(horizontal_distance_to_estimate, dtype=float) + r_e
    return a2a_gain(d**2 + np.asarray(height_difference, dtype=float) ** 2, rho0=rho0)


def eavesdropper_channel_ub(gd_to_estimate_distance, height_e, *, r_e, rho0, mu, alpha_los, alpha_nlos, plos_a,
                            plos_b):
    """Worst-case D_k -> E channel under the location error: ``(P^{L,ub}, h^{L,ub}, h^{N,ub})``.

    E may be up to ``r_E`` closer to D_k than its estimate, so the horizontal distance is at least
    ``||q_E_hat - w_k|| - r_E`` (clamped at zero): this raises h_kE^{L,ub}, h_kE^{N,ub} and the
    elevation theta_kE^ub, hence the LoS probability P_kE^{L,ub}.
    """
    d_xy = np.maximum(np.asarray(gd_to_estimate_distance, dtype=float) - r_e, 0.0)
    z = np.asarray(height_e, dtype=float)
    p_los = los_probability(elevation_deg(z, d_xy), a=plos_a, b=plos_b)
    h_los, h_nlos = ground_to_air_gains(np.sqrt(d_xy**2 + z**2), rho0=rho0, mu=mu, alpha_los=alpha_los,
                                        alpha_nlos=alpha_nlos)
    return p_los, h_los, h_nlos


def eavesdropper_rate_ub(power_gd, power_j, gd_to_estimate_distance, height_e, j_to_estimate_distance,
                         height_difference_je, *, r_e, rho0, mu, alpha_los, alpha_nlos, plos_a, plos_b, noise_power):
    """Upper bound of E's expected SE under the location error ``r_E`` (expectedRkE with h^ub, P^L,ub).

    The D_k -> E channel is :func:`eavesdropper_channel_ub` and the jamming gain is at least
    h_JE^lb (:func:`jammer_to_eavesdropper_gain_lb`). Because R^L >= R^N, the mixture grows with
    the LoS probability, so using P^{L,ub} gives an upper bound.
    """
    p_los, h_los, h_nlos = eavesdropper_channel_ub(gd_to_estimate_distance, height_e, r_e=r_e, rho0=rho0, mu=mu,
                                                   alpha_los=alpha_los, alpha_nlos=alpha_nlos, plos_a=plos_a,
                                                   plos_b=plos_b)
    jamming = np.asarray(power_j, dtype=float) * jammer_to_eavesdropper_gain_lb(
        j_to_estimate_distance, height_difference_je, r_e=r_e, rho0=rho0)
    p = np.asarray(power_gd, dtype=float)
    denominator = noise_power + jamming
    return p_los * _log2_1p(p * h_los / denominator) + (1.0 - p_los) * _log2_1p(p * h_nlos / denominator)


def secrecy_rate(rate_legitimate, rate_eavesdropper):
    """Secrecy SE ``[R_U - R_E]^+`` (securerate1); with (keda1) and R^ub it is the paper's lower bound."""
    return np.maximum(np.asarray(rate_legitimate, dtype=float) - rate_eavesdropper, 0.0)


def mean_gain_gd_to_pu(distance, *, rho0: float, alpha_pu: float):
    """Mean D_k -> P gain ``E[h_kP] = rho0 / d_kP^alpha_P`` (unit-mean exponential fading xi_kP, eq. IT)."""
    return rho0 * np.asarray(distance, dtype=float) ** (-alpha_pu)


def jammer_interference_at_pu(power_j, horizontal_distance, height, *, rho0, mu, alpha_los, alpha_nlos, plos_a,
                              plos_b):
    """J's expected interference at P, ``P_JP^L P_J rho0 d^-alpha_L + P_JP^N P_J mu rho0 d^-alpha_N`` (IT)."""
    h_xy = np.asarray(horizontal_distance, dtype=float)
    z = np.asarray(height, dtype=float)
    p_los = los_probability(elevation_deg(z, h_xy), a=plos_a, b=plos_b)
    h_los, h_nlos = ground_to_air_gains(np.sqrt(h_xy**2 + z**2), rho0=rho0, mu=mu, alpha_los=alpha_los,
                                        alpha_nlos=alpha_nlos)
    return np.asarray(power_j, dtype=float) * (p_los * h_los + (1.0 - p_los) * h_nlos)


def interference_at_pu(power_j, j_to_pu_distance, height_j, power_gd_scheduled, mean_gain_scheduled, *, rho0, mu,
                       alpha_los, alpha_nlos, plos_a, plos_b):
    """Total expected interference at P in one slot, the left side of (IT).

    ``power_gd_scheduled * mean_gain_scheduled`` is ``sum_k a_k[n] P_k[n] E[h_kP]`` for a one-hot
    schedule (pass zero power when no GD is scheduled).
    """
    jam = jammer_interference_at_pu(power_j, j_to_pu_distance, height_j, rho0=rho0, mu=mu, alpha_los=alpha_los,
                                    alpha_nlos=alpha_nlos, plos_a=plos_a, plos_b=plos_b)
    return jam + np.asarray(power_gd_scheduled, dtype=float) * mean_gain_scheduled


def propulsion_power_horizontal(speed, *, p0, p1, tip_speed, induced_velocity, fuselage_drag_ratio, air_density,
                                rotor_solidity, disc_area):
    """Rotary-wing horizontal propulsion power at horizontal speed ``V`` (speedxy; Zeng et al. 2019).

    ``P0 (1 + 3V^2/U_tip^2) + 0.5 d0 rho s A V^3 + P1 (sqrt(1 + V^4/(4 v0^4)) - V^2/(2 v0^2))^(1/2)``.
    The induced term uses the identity ``sqrt(1 + x^2) - x = 1 / (sqrt(1 + x^2) + x)`` so that it
    stays accurate at high speed. At ``V = 0`` it is the hover power ``P0 + P1``.
    """
    v = np.asarray(speed, dtype=float)
    x = v**2 / (2.0 * induced_velocity**2)
    induced = p1 * np.sqrt(1.0 / (np.sqrt(1.0 + x**2) + x))
    blade = p0 * (1.0 + 3.0 * v**2 / tip_speed**2)
    parasite = 0.5 * fuselage_drag_ratio * air_density * rotor_solidity * disc_area * v**3
    return blade + parasite + induced


def propulsion_power_vertical(vertical_speed, *, weight):
    """Vertical propulsion power ``W v_z`` when climbing and zero when descending (speedz)."""
    return weight * np.maximum(np.asarray(vertical_speed, dtype=float), 0.0)


def channel_constants(scenario) -> dict:
    """The channel constants of a scenario as the keyword arguments of the functions above."""
    s = scenario
    return dict(rho0=s.rho0, mu=s.mu, alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos, plos_a=s.plos_a, plos_b=s.plos_b)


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
    active = k >= 0
    p_gd = np.where(active, np.asarray(p_gd, dtype=float), 0.0)
    w = s.gd_xy[np.maximum(k, 0)]
    ch = dict(rho0=s.rho0, plos_a=s.plos_a, plos_b=s.plos_b)
    d_ku = np.hypot(u[..., 0] - w[..., 0], u[..., 1] - w[..., 1])
    p_los, r_los, r_nlos = _g2a_rates(p_gd, d_ku, u[..., 2], mu=s.mu, alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos,
                                      noise_power=s.noise_power_w, **ch)
    rate_u = p_los * r_los  # (keda1), as rate_gd_to_u_lower_bound
    rate_u_exp = rate_u + (1.0 - p_los) * r_nlos  # (expectedRkU), as expected_rate_gd_to_u
    d_ke = np.hypot(e_hat[..., 0] - w[..., 0], e_hat[..., 1] - w[..., 1])
    d_je = np.hypot(j[..., 0] - e_hat[..., 0], j[..., 1] - e_hat[..., 1])
    rate_e = eavesdropper_rate_ub(p_gd, p_j, d_ke, e_hat[..., 2], d_je, j[..., 2] - e_hat[..., 2], r_e=s.r_e_m,
                                  mu=s.mu, alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos,
                                  noise_power=s.noise_power_w, **ch)
    d_jp = np.hypot(j[..., 0] - s.pu_xy[0], j[..., 1] - s.pu_xy[1])
    interference = interference_at_pu(p_j, d_jp, j[..., 2], p_gd, s.gd_pu_mean_gain[np.maximum(k, 0)], mu=s.mu,
                                      alpha_los=s.alpha_los, alpha_nlos=s.alpha_nlos, **ch)
    zero = np.zeros_like(rate_u)
    rate_u = np.where(active, rate_u, zero)
    rate_u_exp = np.where(active, rate_u_exp, zero)
    rate_e = np.where(active, rate_e, zero)
    return SlotOutcome(rate_u=rate_u, rate_u_expected=rate_u_exp, rate_e=rate_e, sse=secrecy_rate(rate_u, rate_e),
                       sse_exact=secrecy_rate(rate_u_exp, rate_e), interference=interference)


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
