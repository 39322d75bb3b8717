"""Subproblem P2.4b: altitudes of U and J for a fixed schedule, powers and horizontal trajectories.

The structure mirrors :mod:`solvers.horizontal` (units of L = 100 m), with the bounds taken in
the altitude instead of the horizontal position:

* U's rate: ``t >= ||r_kU, z_U||^alpha_L`` (convex in z) and ``theta <= (180/pi) [f0 + f1 dz -
  (m/2) dz^2]``, the concave lower bound of arctan(z / r) over [H_min, H_max]
  (:func:`~solvers.bounds.arctan_lower_in_height`; the paper's kappa_8 is the tangent, an upper
  bound) (F6);
* E's rate: ``(||q_J - q_E_hat|| + r_E)^2 + (z_J - z_E)^2 <= D0 (2 - y)`` (yySCA, as in P2.3b);
* IT: ``theta_JP >= tangent of arctan(z_J / r)`` (F8, kappa_7), ``phi_JP <=`` the concave lower
  bound (D), ``t_h <= kappa_6`` (F7), with (A), (C) as in P2.3b;
* vertical propulsion ``W max(v_z, 0)`` averaged over the N - 1 intervals (p01e, exact and
  convex: the paper's ``|dz|`` in p01l would charge descents too);
* minimum distances with the tangent of the squared altitude gap (Dd-Df), the same sum over
  slots for every GD (the paper's P2.4b carries a stray sum over k).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan
from uav_secure_env.scenario import Scenario

from . import bounds
from .horizontal import LN2, POWER_SCALE_W
from .sca_point import DEG, LENGTH_SCALE_M, SHARED_KEYS, trajectory_point

__all__ = ["VerticalSubproblem"]


class VerticalSubproblem:
    """P2.4b built once per scenario (DPP); ``set_point(plan)`` loads the SCA point, then solve.

    Args:
        scenario: the scenario.
        fix_u: keep U's altitude profile at its current value (the FUOJ benchmark).
        margin: relative safety margin on the speed, budget, IT and R_min constraints.
    """

    def __init__(self, scenario: Scenario, fix_u: bool = False, margin: float = 1e-7):
        s = scenario
        n, k, L = s.n_slots, s.n_gds, LENGTH_SCALE_M
        self.scenario, self.fix_u = s, fix_u
        self.z_u = cp.Variable(n, name="z_U")
        self.z_j = cp.Variable(n, name="z_J")
        V = lambda name: cp.Variable(n, name=name)  # noqa: E731
        P = lambda name, size=n, **kw: cp.Parameter(size, name=name, **kw)  # noqa: E731
        x, t, theta, y, e_l, e_n, sse = (V(nm) for nm in ("x_k", "t_kU", "theta_kU", "y_JE", "e_L", "e_N", "R_sec_lb"))
        dz_u, dz_j = V("dz_U"), V("dz_J")
        theta_jp, phi_jp, p_l, p_n, t_l, t_n, u_l, u_n = (V(nm) for nm in ("theta_JP", "phi_JP", "p_L", "p_N", "t_PL",
                                                                          "t_PN", "u_L", "u_N"))
        self.p = dict(
            r_u=P("r_kU", nonneg=True), f_c=P("f_const"), f_x=P("f_x", nonpos=True), f_t=P("f_t", nonpos=True),
            z_u0=P("z_U0"), z_j0=P("z_J0"), k8a=P("kappa8_a"), k8b=P("kappa8_b"), k8m=P("kappa8_m", nonneg=True),
            w_l=P("w_L", nonneg=True), w_n=P("w_N", nonneg=True), ln_b_l=P("ln_b_L"), ln_b_n=P("ln_b_N"),
            h_je2=P("h_JE2", nonneg=True), yy_a=P("yy_a", nonneg=True), yy_b=P("yy_b", nonneg=True),
            y_cap=P("y_cap", nonneg=True), y0=P("y0", nonneg=True), e_cap_l=P("e_cap_L", nonneg=True),
            e_cap_n=P("e_cap_N", nonneg=True),
            k1a=P("kappa1_a"), k1b=P("kappa1_b", nonneg=True), k2a=P("kappa2_a"), k2b=P("kappa2_b", nonneg=True),
            k7a=P("kappa7_a"), k7b=P("kappa7_b"), kda=P("D_a"), kdb=P("D_b"), kdm=P("D_m", nonneg=True),
            k6l_a=P("kappa6L_a"), k6l_b=P("kappa6L_b"), k6n_a=P("kappa6N_a"), k6n_b=P("kappa6N_b"),
            ln_it_l=P("ln_it_L"), ln_it_n=P("ln_it_N"), it_gd=P("it_gd", nonneg=True),
            radius=cp.Parameter(nonneg=True, name="trust_radius"),
            assign=cp.Parameter((k, n), nonneg=True, name="a"),
        )
        p = self.p
        c = s.plos_a * np.exp(s.plos_a * s.plos_b)
        e_z = s.e_track[:, 2] / L
        cons = [dz_u == self.z_u - p["z_u0"], dz_j == self.z_j - p["z_j0"]]
        # U's rate with F6
        cons += [t >= cp.power(cp.norm(cp.vstack([p["r_u"], self.z_u]), 2, axis=0), s.alpha_los, approx=False),
                 x >= 1 + c * cp.exp(-s.plos_b * theta),
                 theta <= DEG * (p["k8a"] + cp.multiply(p["k8b"], dz_u) - cp.multiply(p["k8m"], cp.square(dz_u)) / 2)]
        rate_u = p["f_c"] + cp.multiply(p["f_x"], x) + cp.multiply(p["f_t"], t)
        # E's rate (yySCA in z)
        cons += [p["h_je2"] + cp.square(self.z_j - e_z) <= p["yy_a"] - cp.multiply(p["yy_b"], y), y >= 0,
                 y <= p["y_cap"], e_l >= cp.logistic(p["ln_b_l"] - cp.log(1 + cp.multiply(p["y0"], y))),
                 e_n >= cp.logistic(p["ln_b_n"] - cp.log(1 + cp.multiply(p["y0"], y)))]
        cons += [sse <= (rate_u - cp.multiply(p["w_l"], e_l) - cp.multiply(p["w_n"], e_n)) / LN2,
                 p["assign"] @ sse / n >= s.r_min_bps_hz * (1 + 10 * margin)]  # p01r
        # IT (ITnew1) with F7, F8 and the concave (D)
        cons += [theta_jp >= DEG * (p["k7a"] + cp.multiply(p["k7b"], dz_j)),  # F8
                 p_l <= p["k1a"] - cp.multiply(p["k1b"], theta_jp),  # A (tangent kappa_1)
                 phi_jp <= DEG * (p["kda"] + cp.multiply(p["kdb"], dz_j) - cp.multiply(p["kdm"], cp.square(dz_j)) / 2),
                 p_n <= p["k2a"] + cp.multiply(p["k2b"], phi_jp),  # C (tangent kappa_2, scaled by p_N0)
                 t_l <= p["k6l_a"] + cp.multiply(p["k6l_b"], dz_j),  # F7, h = L
                 t_n <= p["k6n_a"] + cp.multiply(p["k6n_b"], dz_j),  # F7, h = N
                 cp.log(p_l) + cp.log(t_l) + cp.log(u_l) >= p["ln_it_l"],
                 cp.log(p_n) + cp.log(t_n) + cp.log(u_n) >= p["ln_it_n"],
                 u_l + u_n + p["it_gd"] <= 1 - margin]
        cons += [theta >= 0, x <= 1 + c, t <= 1e3, e_l <= p["e_cap_l"], e_n <= p["e_cap_n"]]
        # kinematics and vertical propulsion
        for uav, z, dz in (("u", self.z_u, dz_u), ("j", self.z_j, dz_j)):
            start, end = s.endpoints(uav)
            cons += [z[0] == start[2] / L, z[-1] == end[2] / L,  # p01o
                     z >= s.h_min_m / L, z <= s.h_max_m / L,  # p01p
                     cp.abs(z[1:] - z[:-1]) <= s.v_z_max_mps * s.slot_s / L * (1 - margin),  # p01m
                     cp.abs(dz) <= p["radius"]]
            climb = s.weight(uav) * cp.pos(z[1:] - z[:-1]) * L / s.slot_s
            cons += [cp.sum(climb) / (n - 1) / POWER_SCALE_W <= s.budgets(uav)[1] * (1 - margin) / POWER_SCALE_W]
        self._dist = {}
        for a_, b_ in (("u", "j"), ("u", "e"), ("j", "e")):
            g = cp.Parameter(n, name=f"D_{a_}{b_}_grad")
            rhs = cp.Parameter(n, name=f"D_{a_}{b_}_rhs")
            za = self.z_u if a_ == "u" else self.z_j
            zb = self.z_j if b_ == "j" else e_z
            cons += [cp.multiply(g, za - zb) >= rhs]  # Dd-Df
            self._dist[(a_, b_)] = (g, rhs)
        if fix_u:
            cons += [dz_u == 0]
        self.problem = cp.Problem(cp.Maximize(cp.sum(sse) / n), cons)
        if not self.problem.is_dpp():
            raise AssertionError(f"P2.4b must be DPP: {[str(c)[:90] for c in cons if not c.is_dpp()]}")

    def set_point(self, plan: Plan, trust_radius_m: float = 40.0) -> None:
        """Expand every bound at ``plan``; altitudes move at most ``trust_radius_m`` per slot."""
        s, p, L = self.scenario, self.p, LENGTH_SCALE_M
        pt = trajectory_point(s, plan)
        for key in SHARED_KEYS + ("h_je2", "r_u"):
            p[key].value = pt[key]
        u, j, e = pt["u"], pt["j"], pt["e"]
        p["radius"].value = trust_radius_m / L
        p["z_u0"].value, p["z_j0"].value = u[:, 2], j[:, 2]
        a8, b8, m8 = bounds.arctan_lower_in_height(pt["r_u"], u[:, 2], s.h_min_m / L, s.h_max_m / L)
        p["k8a"].value, p["k8b"].value, p["k8m"].value = a8, b8, m8  # F6
        # IT: the bounds in the altitude of J
        off, r_j, z_j = pt["off_jp"], pt["r_jp"], pt["z_j"]
        a7, b7 = bounds.arctan_upper_in_height(r_j, z_j)
        p["k7a"].value, p["k7b"].value = a7, b7
        ad, bd, md = bounds.arctan_lower_in_height(r_j, z_j, s.h_min_m / L, s.h_max_m / L)
        p["kda"].value, p["kdb"].value, p["kdm"].value = ad, bd, md
        for key, alpha in (("k6l", s.alpha_los), ("k6n", s.alpha_nlos)):
            val, _, g_h = bounds.distance_power_tangent(off, z_j, alpha)
            p[f"{key}_a"].value, p[f"{key}_b"].value = val, g_h
        # minimum distances (tangent of the squared altitude gap), vacuous where the horizontal gap suffices
        d2min = (s.d_min_m / L) ** 2
        pos = {"u": u, "j": j, "e": e}
        for (a_, b_), (g_par, rhs_par) in self._dist.items():
            h2_ab = np.sum((pos[a_][:, :2] - pos[b_][:, :2]) ** 2, axis=1)
            dz = pos[a_][:, 2] - pos[b_][:, 2]
            needed = h2_ab < d2min * (1 + 1e-6)
            g_par.value = np.where(needed, 2 * dz, 0.0)
            rhs_par.value = np.where(needed, d2min * (1 + 1e-6) - h2_ab + dz**2, -1.0)
        self._xy = (plan.u[:, :2], plan.j[:, :2])

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """New (U, J) positions in metres, altitudes clipped to [H_min, H_max] and endpoints exact."""
        s, L = self.scenario, LENGTH_SCALE_M
        out = []
        for uav, z, xy in (("u", self.z_u, self._xy[0]), ("j", self.z_j, self._xy[1])):
            zz = np.clip(np.asarray(z.value) * L, s.h_min_m, s.h_max_m)
            start, end = s.endpoints(uav)
            zz[0], zz[-1] = start[2], end[2]
            out.append(np.column_stack([xy, zz]))
        return out[0], out[1]
