"""Subproblem P2.3b: horizontal trajectories of U and J for a fixed schedule, powers and altitudes.

Positions are in units of ``L = 100 m`` so every quantity is O(1). The surrogate secrecy SE of
slot n (scheduled GD k, power P) is (secure2lb, corrected):

    s[n] <= [f0 + f_x (x - x0) + f_t (t - t0) - w_L e_L - w_N e_N] / ln 2

* ``f = ln(1 + A / t) / x`` with ``A = P gamma L^-alpha_L``: U's rate with ``x = 1 / P_kU^L`` and
  ``t = d_kU^alpha_L`` (:func:`~solvers.bounds.rate_taylor`). Because f falls in x and t, the
  constraints only need ``t >= ||q_U - w_k, z_U||^alpha_L`` (convex) and ``x >= 1 + a e^{ab}
  e^{-b theta}`` with ``theta <= (180/pi)(c0 - c1 ||q_U - w_k||)`` (F1, kappa_5).
* ``e_h >= ln(1 + b_h / (1 + y0 y))`` written as ``logistic(ln b_h - ln(1 + y0 y))`` (convex),
  where ``y0 y`` is J's jamming-to-noise ratio at E (y0 its value at the SCA point), kept below its
  worst case ``P_J gamma / D`` by the tangent of 1/y: ``D(q_J) <= D0 (2 - y)`` (yySCA with the
  sigma^2 / rho0 factor restored; D is the squared worst-case distance
  ``(||q_J - q_E_hat|| + r_E)^2 + dz^2`` and D0 its value at the SCA point).

The interference at P (ITnew1) is ``P_J rho0 (u_L / L^alpha_L + mu u_N / L^alpha_N) + P_k E[h_kP]
<= Gamma`` with ``u_h >= 1 / (p_h t_h)`` and lower bounds ``p_L`` (Aconvex with B made convex by
:func:`~solvers.bounds.arctan_upper_in_linear_distance`), ``p_N`` (Cconvex, Dconvex) and ``t_h``
(Econvex, the corrected kappa_4). Propulsion uses the slack ``lambda`` of (shuipingslack) with
(lambdasca); minimum distances use the tangent of the squared distance (Da-Dc; the paper's Db is
not the standard first-order bound). Every bound is tight at the current plan, so that plan is
feasible for the subproblem and its surrogate objective equals its true ASSE.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan
from uav_secure_env.scenario import Scenario

from . import bounds
from .sca_point import DEG, LENGTH_SCALE_M, SHARED_KEYS, trajectory_point

__all__ = ["HorizontalSubproblem", "POWER_SCALE_W"]

LN2 = float(np.log(2.0))
POWER_SCALE_W = 100.0


class HorizontalSubproblem:
    """P2.3b built once per scenario (DPP); ``set_point(plan)`` loads the SCA point, then solve.

    Args:
        scenario: the scenario.
        fix_u: keep U's horizontal trajectory at its current value (the FUOJ benchmark).
        margin: relative safety margin on the speed, budget, IT and R_min constraints, so that
            solver round-off does not leave the new plan a hair outside the feasible set.
    """

    def __init__(self, scenario: Scenario, fix_u: bool = False, margin: float = 1e-7):
        s = scenario
        if s.alpha_los < 2.0:
            raise ValueError(f"scenario.alpha_los: the trajectory subproblems need >= 2 (convex d^alpha); got "
                             f"{s.alpha_los}")
        n, k, L = s.n_slots, s.n_gds, LENGTH_SCALE_M
        self.scenario, self.fix_u = s, fix_u
        self.q_u = cp.Variable((n, 2), name="q_U")
        self.q_j = cp.Variable((n, 2), name="q_J")
        V = lambda name, size=n: cp.Variable(size, name=name)  # noqa: E731
        P = lambda name, size=n, **kw: cp.Parameter(size, name=name, **kw)  # noqa: E731
        x, t, theta, y, e_l, e_n, sse = (V(nm) for nm in ("x_k", "t_kU", "theta_kU", "y_JE", "e_L", "e_N", "R_sec_lb"))
        theta_jp, phi_jp, p_l, p_n = V("theta_JP"), V("phi_JP"), V("p_L"), V("p_N")
        t_l, t_n, u_l, u_n, delta = V("t_PL"), V("t_PN"), V("u_L"), V("u_N"), V("delta_JP")
        # --- parameters: the SCA point and what the other blocks fix
        self.p = dict(
            w=P("w_k", (n, 2)), z_u=P("z_U", nonneg=True), f_c=P("f_const"), f_x=P("f_x", nonpos=True),
            f_t=P("f_t", nonpos=True), k5a=P("kappa5_a"), k5b=P("kappa5_b", nonneg=True),
            w_l=P("w_L", nonneg=True), w_n=P("w_N", nonneg=True), ln_b_l=P("ln_b_L"), ln_b_n=P("ln_b_N"),
            dz_je2=P("dz_JE2", nonneg=True), yy_a=P("yy_a", nonneg=True), yy_b=P("yy_b", nonneg=True),
            y_cap=P("y_cap", nonneg=True), y0=P("y0", nonneg=True),
            k1a=P("kappa1_a"), k1b=P("kappa1_b", nonneg=True), k2a=P("kappa2_a"), k2b=P("kappa2_b", nonneg=True),
            k3a=P("kappa3_a"), k3b=P("kappa3_b", nonneg=True), b_u0=P("B_u0", (n, 2)), b_c=P("B_c"),
            b_f0=P("B_f0"), b_f1=P("B_f1"), b_m=P("B_m", nonneg=True),
            k4l_a=P("kappa4L_a"), k4l_g=P("kappa4L_g", (n, 2)), k4n_a=P("kappa4N_a"), k4n_g=P("kappa4N_g", (n, 2)),
            ln_it_l=P("ln_it_L"), ln_it_n=P("ln_it_N"), it_gd=P("it_gd", nonneg=True),
            e_cap_l=P("e_cap_L", nonneg=True), e_cap_n=P("e_cap_N", nonneg=True),
            assign=cp.Parameter((k, n), nonneg=True, name="a"),
        )
        p = self.p
        c = s.plos_a * np.exp(s.plos_a * s.plos_b)  # a e^{ab} of (A)
        e_hat = s.e_track[:, :2] / L
        w_p = s.pu_xy / L
        cons = []
        # U's rate (secure2lb) with F1 and the convex t-constraint
        off_u = cp.Variable((n, 2), name="q_U_minus_w_k")  # keeps the norms parameter-free (DPP)
        cons += [off_u == self.q_u - p["w"],
                 t >= cp.power(cp.norm(cp.hstack([off_u, cp.reshape(p["z_u"], (n, 1), order="C")]), 2, axis=1),
                               s.alpha_los, approx=False),
                 x >= 1 + c * cp.exp(-s.plos_b * theta),
                 theta <= p["k5a"] - cp.multiply(p["k5b"], cp.norm(off_u, 2, axis=1))]  # F1
        rate_u = p["f_c"] + cp.multiply(p["f_x"], x) + cp.multiply(p["f_t"], t)
        # E's worst-case rate through the jamming ratio y (yySCA)
        dist_je = cp.norm(self.q_j - e_hat, 2, axis=1) + s.r_e_m / L
        cons += [cp.square(dist_je) + p["dz_je2"] <= p["yy_a"] - cp.multiply(p["yy_b"], y), y >= 0, y <= p["y_cap"],
                 e_l >= cp.logistic(p["ln_b_l"] - cp.log(1 + cp.multiply(p["y0"], y))),
                 e_n >= cp.logistic(p["ln_b_n"] - cp.log(1 + cp.multiply(p["y0"], y)))]
        cons += [sse <= (rate_u - cp.multiply(p["w_l"], e_l) - cp.multiply(p["w_n"], e_n)) / LN2,
                 p["assign"] @ sse / n >= s.r_min_bps_hz * (1 + 10 * margin)]  # p01r
        # IT at P (ITnew1) with (A)-(E) made convex. u_h is the share of Gamma taken by J's LoS / NLoS
        # interference and p_N is divided by its value at the SCA point, so that every variable is O(1).
        r_jp = cp.norm(self.q_j - w_p, 2, axis=1)
        cons += [delta == cp.sum(cp.multiply(p["b_u0"], self.q_j), axis=1) - p["b_c"],
                 theta_jp >= DEG * (p["b_f0"] + cp.multiply(p["b_f1"], delta) + cp.multiply(p["b_m"],
                                                                                         cp.square(delta)) / 2),  # B
                 p_l <= p["k1a"] - cp.multiply(p["k1b"], theta_jp),  # Aconvex
                 phi_jp <= DEG * (p["k3a"] - cp.multiply(p["k3b"], r_jp)),  # Dconvex
                 p_n <= p["k2a"] + cp.multiply(p["k2b"], phi_jp),  # Cconvex (scaled by p_N at the SCA point)
                 t_l <= p["k4l_a"] + cp.sum(cp.multiply(p["k4l_g"], self.q_j), axis=1),  # Econvex, h = L
                 t_n <= p["k4n_a"] + cp.sum(cp.multiply(p["k4n_g"], self.q_j), axis=1),  # Econvex, h = N
                 cp.log(p_l) + cp.log(t_l) + cp.log(u_l) >= p["ln_it_l"],
                 cp.log(p_n) + cp.log(t_n) + cp.log(u_n) >= p["ln_it_n"],
                 u_l + u_n + p["it_gd"] <= 1 - margin]  # ITnew1 divided by Gamma
        # bounded slacks: none of these cuts a feasible trajectory, they keep the interior-point steps tame
        cons += [theta >= 0, x <= 1 + c, t <= 1e3, e_l <= p["e_cap_l"], e_n <= p["e_cap_n"]]
        # kinematics, propulsion and distances per UAV
        self._lam, self._speed_par = {}, {}
        for uav, q in (("u", self.q_u), ("j", self.q_j)):
            start, end = s.endpoints(uav)
            cons += [q[0] == start[:2] / L, q[-1] == end[:2] / L]  # p01n
            step = q[1:] - q[:-1]
            speed = cp.norm(step, 2, axis=1)
            cons += [speed <= s.v_xy_max_mps * s.slot_s / L * (1 - margin)]  # p01k
            lam = cp.Variable(n - 1, name=f"lambda_{uav.upper()}")
            lam0 = cp.Parameter(n - 1, nonneg=True, name=f"lambda0_{uav.upper()}")
            lam_c = cp.Parameter(n - 1, name=f"lambda_const_{uav.upper()}")
            v_prev = cp.Parameter((n - 1, 2), name=f"v0_{uav.upper()}")
            self._lam[uav], self._speed_par[uav] = (lam, lam0, lam_c), v_prev
            r = s.rotor(uav)
            to_mps = L / s.slot_s
            v0sq = r["induced_velocity"] ** 2
            power = (r["p0"] * (1 + 3 * to_mps**2 * cp.sum(cp.square(step), axis=1) / r["tip_speed"] ** 2)
                     + 0.5 * r["fuselage_drag_ratio"] * r["air_density"] * r["rotor_solidity"] * r["disc_area"]
                     * to_mps**3 * cp.power(speed, 3) + r["p1"] * lam)
            budget = s.budgets(uav)[0]
            cons += [cp.sum(power) / (n - 1) / POWER_SCALE_W <= budget * (1 - margin) / POWER_SCALE_W,  # shuipingslack
                     # lambdasca: lam0^2 + 2 lam0 (lam - lam0) + (2 v0^T (v - v0) + |v0|^2) / v_0^2, with the
                     # parameter-only part -lam0^2 - |v0|^2 / v_0^2 precomputed in lam_c (DPP)
                     cp.power(lam, -2) <= lam_c + 2 * cp.multiply(lam0, lam)
                     + 2 * to_mps * cp.sum(cp.multiply(v_prev, step), axis=1) / v0sq]
        self._dist = {}
        for a_, b_ in (("u", "j"), ("u", "e"), ("j", "e")):
            g = cp.Parameter((n, 2), name=f"D_{a_}{b_}_grad")
            rhs = cp.Parameter(n, name=f"D_{a_}{b_}_rhs")
            qa = self.q_u if a_ == "u" else self.q_j
            qb = self.q_j if b_ == "j" else e_hat
            cons += [cp.sum(cp.multiply(g, qa - qb), axis=1) >= rhs]  # Da-Dc
            self._dist[(a_, b_)] = (g, rhs)
        # trust region around the SCA point (the bounds are global, the region only keeps steps modest)
        self.radius = cp.Parameter(nonneg=True, name="trust_radius")
        self.q_u0 = cp.Parameter((n, 2), name="q_U0")
        self.q_j0 = cp.Parameter((n, 2), name="q_J0")
        cons += [cp.abs(self.q_j - self.q_j0) <= self.radius]
        if fix_u:
            cons += [self.q_u == self.q_u0]
        else:
            cons += [cp.abs(self.q_u - self.q_u0) <= self.radius]
        self.problem = cp.Problem(cp.Maximize(cp.sum(sse) / n), cons)
        if not self.problem.is_dpp():
            bad = [str(c)[:90] for c in cons if not c.is_dpp()]
            raise AssertionError(f"P2.3b must be DPP: {bad}")

    # ------------------------------------------------------------------ SCA point
    def set_point(self, plan: Plan, trust_radius_m: float = 100.0) -> None:
        """Expand every bound at ``plan``; moves are limited to ``trust_radius_m`` per coordinate."""
        s, p, L = self.scenario, self.p, LENGTH_SCALE_M
        self.radius.value = trust_radius_m / L
        pt = trajectory_point(s, plan)
        for key in SHARED_KEYS + ("dz_je2",):
            p[key].value = pt[key]
        u, j, e, w = pt["u"], pt["j"], pt["e"], pt["w"]
        p["w"].value, p["z_u"].value = w, u[:, 2]
        c0, c1 = bounds.arctan_lower_in_distance(u[:, 2], pt["r_u"])
        p["k5a"].value, p["k5b"].value = DEG * c0, DEG * c1  # F1
        # IT: the bounds in the horizontal position of J
        wp = s.pu_xy / L
        off, r_j, z_j = pt["off_jp"], pt["r_jp"], pt["z_j"]
        a3, b3 = bounds.arctan_lower_in_distance(z_j, r_j)
        p["k3a"].value, p["k3b"].value = a3, b3
        unit = np.where(r_j[:, None] > 1e-12, off / np.maximum(r_j, 1e-12)[:, None], np.array([1.0, 0.0]))
        p["b_u0"].value = unit
        p["b_c"].value = unit @ wp + r_j
        f0b, f1b, mb = bounds.arctan_upper_in_linear_distance(z_j, r_j)
        p["b_f0"].value, p["b_f1"].value, p["b_m"].value = f0b, f1b, mb
        for key, alpha in (("k4l", s.alpha_los), ("k4n", s.alpha_nlos)):
            val, g_o, _ = bounds.distance_power_tangent(off, z_j, alpha)
            p[f"{key}_a"].value = val - np.sum(g_o * j[:, :2], axis=1)
            p[f"{key}_g"].value = g_o
        # propulsion slacks
        for uav, pos in (("u", plan.u), ("j", plan.j)):
            v = np.diff(pos[:, :2], axis=0) / s.slot_s
            speed = np.hypot(v[:, 0], v[:, 1])
            v0 = s.rotor(uav)["induced_velocity"]
            xx = speed**2 / (2 * v0**2)
            lam0 = np.sqrt(1.0 / (np.sqrt(1.0 + xx**2) + xx))
            self._lam[uav][1].value = lam0
            self._lam[uav][2].value = -(lam0**2) - speed**2 / v0**2
            self._speed_par[uav].value = v
        # minimum distances: tangent of the squared distance, vacuous where the altitude gap suffices
        d2min = (s.d_min_m / L) ** 2
        pos = {"u": u, "j": j, "e": e}
        for (a_, b_), (g_par, rhs_par) in self._dist.items():
            delta = pos[a_][:, :2] - pos[b_][:, :2]
            dz2 = (pos[a_][:, 2] - pos[b_][:, 2]) ** 2
            needed = dz2 < d2min * (1 + 1e-6)
            g_par.value = np.where(needed[:, None], 2 * delta, 0.0)
            rhs_par.value = np.where(needed, d2min * (1 + 1e-6) - dz2 + np.sum(delta**2, axis=1), -1.0)
        self.q_u0.value, self.q_j0.value = u[:, :2], j[:, :2]
        self._z = (plan.u[:, 2], plan.j[:, 2])

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """New (U, J) positions in metres with the altitudes kept; endpoints exact."""
        s, L = self.scenario, LENGTH_SCALE_M
        out = []
        for uav, q, z in (("u", self.q_u, self._z[0]), ("j", self.q_j, self._z[1])):
            xy = np.asarray(q.value) * L
            start, end = s.endpoints(uav)
            xy[0], xy[-1] = start[:2], end[:2]
            out.append(np.column_stack([xy, z]))
        return out[0], out[1]
