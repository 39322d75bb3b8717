"""The expansion-point values shared by the trajectory subproblems P2.3b and P2.4b.

Both subproblems bound the same three things at the current plan (U's rate, E's rate through J's
jamming, and J's interference at P); this module computes those values once, in the scaled units of
the subproblems (lengths in ``LENGTH_SCALE_M``), from :mod:`uav_secure_env.physics` and
:mod:`solvers.bounds`. Each subproblem then adds the bounds that depend on which coordinates it moves.
"""

from __future__ import annotations

import numpy as np

from uav_secure_env import Plan, physics
from uav_secure_env.scenario import Scenario

from . import bounds
from .channels import scheduled_channels

__all__ = ["trajectory_point", "SHARED_KEYS", "LENGTH_SCALE_M", "DEG", "LOG_ZERO"]

LENGTH_SCALE_M = 100.0
DEG = 180.0 / np.pi
LOG_ZERO = -60.0  # ln b for a slot without eavesdropping (b = 0): logistic(-60) ~ 1e-26


def trajectory_point(s: Scenario, plan: Plan) -> dict[str, np.ndarray]:
    """Values at ``plan`` of every parameter P2.3b and P2.4b share, plus the geometry they start from.

    Keys: ``u``, ``j``, ``e``, ``w`` (scaled positions), ``r_u`` (U to the scheduled GD), ``x0``,
    ``t0``; U's rate expansion ``f_c``, ``f_x``, ``f_t`` (:func:`~solvers.bounds.rate_taylor`); E's
    ``w_l``, ``w_n``, ``ln_b_l``, ``ln_b_n``, ``e_cap_l``, ``e_cap_n``; the jamming terms ``h_je2``,
    ``dz_je2``, ``y0``, ``yy_a``, ``yy_b``, ``y_cap`` (yySCA as ``D <= D0 (2 - y)``); J's geometry to
    P ``off_jp``, ``r_jp``, ``z_j`` and the IT terms ``k1a``, ``k1b`` (kappa_1), ``k2a``, ``k2b``
    (kappa_2, divided by p_N at the point), ``ln_it_l``, ``ln_it_n`` (logs of J's interference coefficients
    over Gamma) and their cube roots ``it_root_l``, ``it_root_n``, ``it_gd``; the one-hot ``assign``.
    """
    L = LENGTH_SCALE_M
    ch = scheduled_channels(s, plan.schedule)
    act = ch.active.astype(float)
    u, j, e = plan.u / L, plan.j / L, s.e_track / L
    w = ch.w / L
    pt: dict[str, np.ndarray] = {"u": u, "j": j, "e": e, "w": w}
    # U's rate: f(x, t) = ln(1 + A / t) / x with x = 1 / P_kU^L and t = d_kU^alpha_L (secure2lb)
    r_u = np.hypot(u[:, 0] - w[:, 0], u[:, 1] - w[:, 1])
    x0 = 1.0 / physics.los_probability(physics.elevation_deg(u[:, 2], r_u), a=s.plos_a, b=s.plos_b)
    t0 = (r_u**2 + u[:, 2] ** 2) ** (s.alpha_los / 2)
    f0, fx, ft = bounds.rate_taylor(plan.p_gd * s.rho0 / s.noise_power_w * L ** (-s.alpha_los), x0, t0)
    pt.update(r_u=r_u, x0=x0, t0=t0, f_c=act * (f0 - fx * x0 - ft * t0), f_x=act * fx, f_t=act * ft)
    # E's rate: b_h = P h_kE^{h,ub} / sigma^2 and the jamming ratio through J's worst-case distance
    b_l = plan.p_gd * ch.e_h_los / s.noise_power_w
    b_n = plan.p_gd * ch.e_h_nlos / s.noise_power_w
    pt.update(w_l=ch.e_plos, w_n=act * (1.0 - ch.e_plos),
              ln_b_l=np.where(b_l > 0, np.log(np.maximum(b_l, 1e-300)), LOG_ZERO),
              ln_b_n=np.where(b_n > 0, np.log(np.maximum(b_n, 1e-300)), LOG_ZERO),
              e_cap_l=np.log1p(b_l) + 1e-3, e_cap_n=np.log1p(b_n) + 1e-3)
    h_je2 = (np.hypot(j[:, 0] - e[:, 0], j[:, 1] - e[:, 1]) + s.r_e_m / L) ** 2
    dz_je2 = (j[:, 2] - e[:, 2]) ** 2
    d0 = h_je2 + dz_je2
    g = plan.p_j * s.rho0 / s.noise_power_w / L**2
    on = g > 0
    # y is the jamming ratio divided by its value y0 at the point, so the tangent of 1/y reads
    # D <= D0 (2 - y) whatever the jamming power; a silent J has y = 0 and no distance constraint
    pt.update(h_je2=h_je2, dz_je2=dz_je2, y0=np.where(on, g / d0, 0.0), yy_a=np.where(on, 2 * d0, 1e4),
              yy_b=np.where(on, d0, 0.0), y_cap=np.where(on, 2.0, 0.0))
    # J's interference at P (ITnew1): p_L = 1 / P^L, p_N = 1 / P^N, tangents in the elevation angle
    off = j[:, :2] - s.pu_xy / L
    r_j = np.hypot(off[:, 0], off[:, 1])
    z_j = j[:, 2]
    th0 = DEG * np.arctan2(z_j, r_j)
    cc = s.plos_a * np.exp(s.plos_a * s.plos_b)
    e1 = bounds.exp_tangent(-s.plos_b, th0)
    cn = np.exp(-s.plos_a * s.plos_b) / s.plos_a
    e2 = bounds.exp_tangent(s.plos_b, th0)
    p_n0 = 1 + cn * e2
    pj = np.maximum(plan.p_j, 1e-30)  # a silent J gets a tiny floor: its terms are then ~0
    pt.update(off_jp=off, r_jp=r_j, z_j=z_j, k1a=1 + cc * e1 * (1 + s.plos_b * th0), k1b=cc * e1 * s.plos_b,
              k2a=(1 + cn * e2 * (1 - s.plos_b * th0)) / p_n0, k2b=cn * e2 * s.plos_b / p_n0,
              ln_it_l=np.log(pj * s.rho0 * L ** (-s.alpha_los) / s.gamma_w),
              ln_it_n=np.log(pj * s.rho0 * s.mu * L ** (-s.alpha_nlos) / s.gamma_w) - np.log(p_n0),
              it_root_l=np.cbrt(pj * s.rho0 * L ** (-s.alpha_los) / s.gamma_w),
              it_root_n=np.cbrt(pj * s.rho0 * s.mu * L ** (-s.alpha_nlos) / s.gamma_w / p_n0),
              it_gd=np.where(ch.active, plan.p_gd, 0.0) * ch.gain_pu / s.gamma_w,
              assign=(plan.schedule[None, :] == np.arange(s.n_gds)[:, None]).astype(float))
    return pt


SHARED_KEYS = ("f_c", "f_x", "f_t", "w_l", "w_n", "ln_b_l", "ln_b_n", "e_cap_l", "e_cap_n", "y0", "yy_a", "yy_b",
               "y_cap", "k1a", "k1b", "k2a", "k2b", "it_root_l", "it_root_n", "it_gd", "assign")
