"""Subproblem P2.2b: GD and J powers for a fixed schedule and trajectories (SCA of eq. zhankai2)."""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan, physics
from uav_secure_env.scenario import Scenario

from .channels import jammer_pu_gain, scheduled_channels
from .cones import ConeSet
from .params import ParameterPack
from .phase1 import Targets

__all__ = ["PowerSubproblem", "power_surrogate"]

LN2 = float(np.log(2.0))


def power_surrogate(c_u, w_u, c_j, c_l, c_n, w_l, w_n, p, pj, p0, pj0):
    """The P2.2b lower bound of the secrecy SE (bps/Hz) in numpy, for tests and diagnostics.

    With SNR coefficients ``c_u = P^max h_kU^L / sigma^2``, ``c_j = P_J^max h_JE^lb / sigma^2``,
    ``c_h = P^max h_kE^{h,ub} / sigma^2`` and powers scaled to [0, 1], the secrecy SE (zhankai1) is
    ``w_u ln(1 + c_u p) + ln(1 + c_j pj) - sum_h w_h ln(1 + c_j pj + c_h p)`` over ln 2. The last
    terms are concave, so their first-order Taylor expansion at ``(p0, pj0)`` is a global upper
    bound, which makes the whole a global lower bound, tight at ``(p0, pj0)`` (eq. zhankai2, written
    with SNRs: the paper's ``log2(P_J h + sigma^2)`` form is the same up to the constant sigma^2).
    """
    value = w_u * np.log1p(c_u * p) + (w_l + w_n) * np.log1p(c_j * pj)
    for w, c in ((w_l, c_l), (w_n, c_n)):
        d0 = 1.0 + c_j * pj0 + c * p0
        value = value - w * (np.log(d0) + (c * (p - p0) + c_j * (pj - pj0)) / d0)
    return value / LN2


class PowerSubproblem:
    """P2.2b, built once per scenario (DPP) and re-solved with the SCA point and geometry as parameters.

    Variables are the scheduled GD's power ``p[n] = P_k[n] / P_K^max`` and J's ``pj[n] = P_J[n] /
    P_J^max`` (both in [0, 1], p01c, p01g). The objective is ``sum_k w_k eta_k`` with ``eta_k`` at most
    D_k's mean surrogate secrecy SE over the slots ``s[n]`` (:func:`power_surrogate`) and at most
    ``cap_k``; eta_k >= r_req_k (p01r; the weights, caps and requirements are
    :class:`~solvers.phase1.Targets`: 1, none and R_min in Algorithm 1 proper, so the objective is the
    surrogate ASSE), the IT constraint divided by Gamma (IT), and the average budgets (p01b, p01f) hold. The concave log
    terms go through epigraph variables ``r_u``, ``r_j`` so that every parameter multiplies a
    variable (DPP).
    """

    def __init__(self, scenario: Scenario, it_margin: float = 1e-7):
        s = scenario
        n, k = s.n_slots, s.n_gds
        self.scenario = s
        self.p = cp.Variable(n, name="P_k")  # scaled by P_K^max
        self.pj = cp.Variable(n, name="P_J")  # scaled by P_J^max
        self.r_u = cp.Variable(n, name="ln_1p_snr_U")
        self.r_j = cp.Variable(n, name="ln_1p_jnr_E")
        self.sse = cp.Variable(n, name="R_sec_lb")
        # the point in one parameter vector (solvers.params): c_U, P_kU^L, c_JE, w_JE, the Taylor terms
        # g_p, g_j, g_0, the IT coefficients, the active-slot mask, the slot weights, the one-hot schedule and r_req
        vec = ("c_u", "w_u", "c_j", "w_j", "g_p", "g_j", "g_0", "it_j", "it_gd", "active")
        pk = self.params = ParameterPack({**{key: n for key in vec}, "assign": (k, n), "r_req": k, "weight": k,
                                          "cap": k}, "P2.2b_point")
        surrogate = (cp.multiply(pk["w_u"], self.r_u) + cp.multiply(pk["w_j"], self.r_j)
                     + cp.multiply(pk["g_p"], self.p) + cp.multiply(pk["g_j"], self.pj) + pk["g_0"]) / LN2
        eta = cp.Variable(k, name="eta")
        cones = ConeSet()
        cones.log_ge(1 + cp.multiply(pk["c_u"], self.p), self.r_u)
        cones.log_ge(1 + cp.multiply(pk["c_j"], self.pj), self.r_j)
        constraints = cones.constraints() + [
            self.sse <= surrogate,  # zhankai2
            eta <= pk["assign"] @ self.sse / n, eta <= pk["cap"],
            eta >= pk["r_req"],  # p01r
            cp.multiply(pk["it_j"], self.pj) + cp.multiply(pk["it_gd"], self.p) <= 1 - it_margin,  # IT / Gamma
            cp.sum(cp.multiply(pk["active"], self.p)) <= n * s.p_gd_avg_w / s.p_gd_max_w,  # p01b
            cp.sum(self.pj) <= n * s.p_j_avg_w / s.p_j_max_w,  # p01f
            self.p >= 0, self.p <= 1, self.pj >= 0, self.pj <= 1,  # p01c, p01g
        ]
        self.problem = cp.Problem(cp.Maximize(pk["weight"] @ eta), constraints)
        assert self.problem.is_dpp()

    def set_point(self, plan: Plan, targets: Targets | None = None) -> None:
        """Expand the surrogate at ``plan``, with ``targets`` (default: :meth:`~solvers.phase1.Targets.normal`)."""
        s = self.scenario
        targets = targets or Targets.normal(s)
        ch = scheduled_channels(s, plan.schedule)
        e = s.e_track
        u, j = plan.u, plan.j
        r_u = np.hypot(u[:, 0] - ch.w[:, 0], u[:, 1] - ch.w[:, 1])
        w_u = np.where(ch.active, physics.los_probability(physics.elevation_deg(u[:, 2], r_u), a=s.plos_a,
                                                          b=s.plos_b), 0.0)
        h_u, _ = physics.ground_to_air_gains(np.hypot(r_u, u[:, 2]), rho0=s.rho0, mu=s.mu, alpha_los=s.alpha_los,
                                             alpha_nlos=s.alpha_nlos)
        h_je = physics.jammer_to_eavesdropper_gain_lb(np.hypot(j[:, 0] - e[:, 0], j[:, 1] - e[:, 1]),
                                                      j[:, 2] - e[:, 2], r_e=s.r_e_m, rho0=s.rho0)
        act = ch.active.astype(float)
        c_u = act * s.p_gd_max_w * h_u / s.noise_power_w
        c_j = act * s.p_j_max_w * h_je / s.noise_power_w
        c_l = s.p_gd_max_w * ch.e_h_los / s.noise_power_w
        c_n = s.p_gd_max_w * ch.e_h_nlos / s.noise_power_w
        w_l, w_n = ch.e_plos, act * (1.0 - ch.e_plos)
        p0 = np.where(ch.active, plan.p_gd, 0.0) / s.p_gd_max_w
        pj0 = plan.p_j / s.p_j_max_w
        g_p = g_j = g_0 = 0.0
        for w, c in ((w_l, c_l), (w_n, c_n)):
            d0 = 1.0 + c_j * pj0 + c * p0
            g_p = g_p - w * c / d0
            g_j = g_j - w * c_j / d0
            g_0 = g_0 - w * (np.log(d0) - (c * p0 + c_j * pj0) / d0)
        pk = self.params
        pk["c_u"], pk["w_u"], pk["c_j"], pk["w_j"] = c_u, w_u, c_j, w_l + w_n
        pk["g_p"], pk["g_j"], pk["g_0"] = g_p, g_j, g_0
        pk["it_j"] = s.p_j_max_w * jammer_pu_gain(s, j) / s.gamma_w
        pk["it_gd"] = s.p_gd_max_w * ch.gain_pu / s.gamma_w
        pk["active"] = act
        pk["assign"] = (plan.schedule[None, :] == np.arange(s.n_gds)[:, None]).astype(float)
        pk["weight"], pk["r_req"], pk["cap"] = targets.weight, targets.r_req, targets.cap
        pk.commit()

    def powers(self) -> tuple[np.ndarray, np.ndarray]:
        """(P_k[n], P_J[n]) in watts, clipped to their boxes (solver round-off)."""
        s = self.scenario
        return (np.clip(np.asarray(self.p.value), 0.0, 1.0) * s.p_gd_max_w,
                np.clip(np.asarray(self.pj.value), 0.0, 1.0) * s.p_j_max_w)
