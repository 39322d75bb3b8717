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

Implementation: every cone is stated explicitly and stacked into one cvxpy constraint per cone type
(:mod:`solvers.cones`), and the SCA point is one parameter vector (:mod:`solvers.params`). With
cvxpy's atoms (exp, log, logistic, norm, power) P2.3b's first compile took about 4 s and each
Clarabel solve about twice as long; the feasible set is the same.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan
from uav_secure_env.scenario import Scenario

from . import bounds
from .cones import ConeSet, eavesdropper_and_secrecy
from .params import ParameterPack
from .phase1 import Targets
from .sca_point import DEG, LENGTH_SCALE_M, SHARED_KEYS, trajectory_point

__all__ = ["HorizontalSubproblem", "POWER_SCALE_W"]

POWER_SCALE_W = 100.0
_PAIRS = (("u", "j"), ("u", "e"), ("j", "e"))  # the minimum-distance pairs (Da-Dc)


class HorizontalSubproblem:
    """P2.3b built once per scenario (DPP); ``set_point(plan)`` loads the SCA point, then solve.

    Args:
        scenario: the scenario.
        fix_u: keep U's horizontal trajectory at its current value (the FUOJ benchmark).
        margin: relative safety margin on the speed, budget and IT constraints, so that
            solver round-off does not leave the new plan a hair outside the feasible set (R_min's is in
            :class:`~solvers.phase1.Targets`).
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
        x, t, theta, y, e_l, e_n, sse = (V(nm) for nm in ("x_k", "t_kU", "theta_kU", "y_JE", "e_L", "e_N", "R_sec_lb"))
        theta_jp, phi_jp, u_l, u_n, delta = V("theta_JP"), V("phi_JP"), V("u_L"), V("u_N"), V("delta_JP")
        # --- parameters: the SCA point and what the other blocks fix, in one vector (solvers.params)
        vec = ("z_u", "f_c", "f_x", "f_t", "k5a", "k5b", "w_l", "w_n", "ln_b_l", "ln_b_n", "dz_je2", "yy_a", "yy_b",
               "y_cap", "y0", "k1a", "k1b", "k2a", "k2b", "k3a", "k3b", "b_c", "b_f0", "b_f1", "b_m", "k4l_a", "k4n_a",
               "it_root_l", "it_root_n", "it_gd", "e_cap_l", "e_cap_n") + tuple(
            f"D_{a_}{b_}_rhs" for a_, b_ in _PAIRS)
        mat = ("w", "b_u0", "k4l_g", "k4n_g", "q_u0", "q_j0") + tuple(f"D_{a_}{b_}_grad" for a_, b_ in _PAIRS)
        shapes = {**{key: n for key in vec}, **{key: (n, 2) for key in mat}, "assign": (k, n), "radius": (),
                  "weight": k, "cap": k, "r_req": k}  # w_k, cap_k and p01r's r_req_k (solvers.phase1)
        for uav in ("u", "j"):
            shapes.update({f"lambda0_{uav}": n - 1, f"lambda_const_{uav}": n - 1, f"v0_{uav}": (n - 1, 2)})
        self.p = ParameterPack(shapes, "P2.3b_point")
        p = self.p
        c = s.plos_a * np.exp(s.plos_a * s.plos_b)  # a e^{ab} of (A)
        e_hat = s.e_track[:, :2] / L
        w_p = s.pu_xy / L
        ones = np.ones(n)
        # Every cone is stated explicitly and stacked (solvers.cones): one cvxpy object per cone type
        # compiles far faster than the atoms' own cones, and with fewer auxiliary variables.
        cones = ConeSet()
        cons = []
        # U's rate (secure2lb) with F1 and the convex t-constraint t >= d_kU^alpha_L
        off_u = self.q_u - p["w"]
        d_u, r_u = V("d_kU"), V("r_kU")  # 3D and horizontal distance to the scheduled GD (upper bounds)
        cones.norm_le([off_u[:, 0], off_u[:, 1], p["z_u"]], d_u)
        cones.pow_ge(t, ones, d_u, 1.0 / s.alpha_los)  # t >= d_u^alpha_L
        cones.exp_le(-s.plos_b * theta, (x - 1) / c)  # x >= 1 + c e^{-b theta}
        cones.norm_le([off_u[:, 0], off_u[:, 1]], r_u)
        cons += [theta <= p["k5a"] - cp.multiply(p["k5b"], r_u)]  # F1
        rate_u = p["f_c"] + cp.multiply(p["f_x"], x) + cp.multiply(p["f_t"], t)
        # E's worst-case rate through the jamming ratio y (yySCA); l_y <= ln(1 + y0 y) is shared by
        # both logistic terms, e_h >= logistic(z_h) is exp(-e_h) + exp(z_h - e_h) <= 1
        d_je, l_y = V("d_JE"), V("ln_1p_y")
        cones.norm_le([self.q_j[:, 0] - e_hat[:, 0], self.q_j[:, 1] - e_hat[:, 1]], d_je)
        cones.square_le(d_je + s.r_e_m / L, p["yy_a"] - cp.multiply(p["yy_b"], y) - p["dz_je2"])
        eta = cp.Variable(k, name="eta")  # each GD's average surrogate SSE, counted up to cap_k
        cons += eavesdropper_and_secrecy(cones, p, y, l_y, e_l, e_n, sse, eta, rate_u, n)
        # IT at P (ITnew1) with (A)-(E) made convex. u_h is the share of Gamma taken by J's LoS / NLoS
        # interference and p_N is divided by its value at the SCA point, so that every variable is O(1).
        # The share u_h >= c_h / (p_h t_h) (c_h = it_root_h^3, p_h and t_h the affine lower bounds (A, C, E))
        # is the product u_h p_h t_h >= c_h, stated as a rotated cone and a 3D power cone (instead of
        # ln p_h + ln t_h + ln u_h >= ln c_h: three exponential cones, with which Clarabel often stalled
        # short of its tolerance).
        r_jp = V("r_JP")
        cones.norm_le([self.q_j[:, 0] - w_p[0], self.q_j[:, 1] - w_p[1]], r_jp)
        delta_sq = V("delta_JP_sq")
        cones.square_le(delta, delta_sq)
        cons += [delta == cp.sum(cp.multiply(p["b_u0"], self.q_j), axis=1) - p["b_c"],
                 theta_jp >= DEG * (p["b_f0"] + cp.multiply(p["b_f1"], delta)
                                    + cp.multiply(p["b_m"], delta_sq) / 2),  # B
                 phi_jp <= DEG * (p["k3a"] - cp.multiply(p["k3b"], r_jp))]  # Dconvex
        p_l = p["k1a"] - cp.multiply(p["k1b"], theta_jp)  # Aconvex
        p_n = p["k2a"] + cp.multiply(p["k2b"], phi_jp)  # Cconvex (scaled by p_N at the SCA point)
        t_l = p["k4l_a"] + cp.sum(cp.multiply(p["k4l_g"], self.q_j), axis=1)  # Econvex, h = L
        t_n = p["k4n_a"] + cp.sum(cp.multiply(p["k4n_g"], self.q_j), axis=1)  # Econvex, h = N
        for h, p_h, t_h, u_h in (("L", p_l, t_l, u_l), ("N", p_n, t_n, u_n)):
            g_h = V(f"g_{h}")  # g_h^2 <= p_h t_h, g_h^(2/3) u_h^(1/3) >= it_root_h
            cones.hyperbolic_le(g_h, p_h, t_h)
            cones.pow_ge(g_h, u_h, p[f"it_root_{h.lower()}"], 2.0 / 3.0)
        cons += [u_l + u_n + p["it_gd"] <= 1 - margin]  # ITnew1 divided by Gamma
        # bounded slacks: none of these cuts a feasible trajectory, they keep the interior-point steps tame
        cons += [theta >= 0, x <= 1 + c, t <= 1e3, e_l <= p["e_cap_l"], e_n <= p["e_cap_n"]]
        # kinematics, propulsion and distances per UAV
        for uav, q in (("u", self.q_u), ("j", self.q_j)):
            start, end = s.endpoints(uav)
            cons += [q[0] == start[:2] / L, q[-1] == end[:2] / L]  # p01n
            step = q[1:] - q[:-1]
            # speed >= ||step||, with speed^2 <= speed_sq and speed^3 <= speed_cu: the propulsion power
            # grows with all three, so the budget makes these bounds exact
            speed, speed_sq, speed_cu = (cp.Variable(n - 1, name=f"{nm}_{uav.upper()}")
                                         for nm in ("speed", "speed_sq", "speed_cu"))
            cones.norm_le([step[:, 0], step[:, 1]], speed)
            cones.square_le(speed, speed_sq)
            cones.pow_ge(speed_cu, np.ones(n - 1), speed, 1.0 / 3.0)
            cons += [speed <= s.v_xy_max_mps * s.slot_s / L * (1 - margin)]  # p01k
            lam = cp.Variable(n - 1, name=f"lambda_{uav.upper()}")
            lam0, lam_c, v_prev = p[f"lambda0_{uav}"], p[f"lambda_const_{uav}"], p[f"v0_{uav}"]
            r = s.rotor(uav)
            to_mps = L / s.slot_s
            v0sq = r["induced_velocity"] ** 2
            power = (r["p0"] * (1 + 3 * to_mps**2 * speed_sq / r["tip_speed"] ** 2)
                     + 0.5 * r["fuselage_drag_ratio"] * r["air_density"] * r["rotor_solidity"] * r["disc_area"]
                     * to_mps**3 * speed_cu + r["p1"] * lam)
            budget = s.budgets(uav)[0]
            cons += [cp.sum(power) / (n - 1) / POWER_SCALE_W <= budget * (1 - margin) / POWER_SCALE_W]  # shuipingslack
            # lambdasca: lam^-2 <= lam0^2 + 2 lam0 (lam - lam0) + (2 v0^T (v - v0) + |v0|^2) / v_0^2, with the
            # parameter-only part -lam0^2 - |v0|^2 / v_0^2 precomputed in lam_c (DPP); lam^-2 <= g is the
            # power cone lam^(2/3) g^(1/3) >= 1
            lam_rhs = (lam_c + 2 * cp.multiply(lam0, lam)
                       + 2 * to_mps * cp.sum(cp.multiply(v_prev, step), axis=1) / v0sq)
            cones.pow_ge(lam, lam_rhs, np.ones(n - 1), 2.0 / 3.0)
        for a_, b_ in _PAIRS:
            qa = self.q_u if a_ == "u" else self.q_j
            qb = self.q_j if b_ == "j" else e_hat
            cons += [cp.sum(cp.multiply(p[f"D_{a_}{b_}_grad"], qa - qb), axis=1) >= p[f"D_{a_}{b_}_rhs"]]  # Da-Dc
        # trust region around the SCA point (the bounds are global, the region only keeps steps modest)
        radius, q_u0, q_j0 = p["radius"], p["q_u0"], p["q_j0"]
        cons += [self.q_j - q_j0 <= radius, q_j0 - self.q_j <= radius]
        if fix_u:
            cons += [self.q_u == q_u0]
        else:
            cons += [self.q_u - q_u0 <= radius, q_u0 - self.q_u <= radius]
        cons += cones.constraints()
        self.cone_counts = cones.counts
        self.problem = cp.Problem(cp.Maximize(p["weight"] @ eta), cons)
        if not self.problem.is_dpp():
            bad = [str(c)[:90] for c in cons if not c.is_dpp()]
            raise AssertionError(f"P2.3b must be DPP: {bad}")

    # ------------------------------------------------------------------ SCA point
    def set_point(self, plan: Plan, trust_radius_m: float = 100.0, targets: Targets | None = None) -> None:
        """Expand every bound at ``plan``; moves are limited to ``trust_radius_m`` per coordinate; ``targets``
        are the R_min requirements and weights (default :meth:`~solvers.phase1.Targets.normal`).

        Raises :class:`~solvers.params.NonFiniteParameterError` if the point has non-finite values.
        """
        s, p, L = self.scenario, self.p, LENGTH_SCALE_M
        p["radius"] = trust_radius_m / L
        pt = trajectory_point(s, plan)
        for key in SHARED_KEYS + ("dz_je2",):
            p[key] = pt[key]
        u, j, e, w = pt["u"], pt["j"], pt["e"], pt["w"]
        p["w"], p["z_u"] = w, u[:, 2]
        c0, c1 = bounds.arctan_lower_in_distance(u[:, 2], pt["r_u"])
        p["k5a"], p["k5b"] = DEG * c0, DEG * c1  # F1
        # IT: the bounds in the horizontal position of J
        wp = s.pu_xy / L
        off, r_j, z_j = pt["off_jp"], pt["r_jp"], pt["z_j"]
        a3, b3 = bounds.arctan_lower_in_distance(z_j, r_j)
        p["k3a"], p["k3b"] = a3, b3
        unit = np.where(r_j[:, None] > 1e-12, off / np.maximum(r_j, 1e-12)[:, None], np.array([1.0, 0.0]))
        p["b_u0"] = unit
        p["b_c"] = unit @ wp + r_j
        f0b, f1b, mb = bounds.arctan_upper_in_linear_distance(z_j, r_j)
        p["b_f0"], p["b_f1"], p["b_m"] = f0b, f1b, mb
        for key, alpha in (("k4l", s.alpha_los), ("k4n", s.alpha_nlos)):
            val, g_o, _ = bounds.distance_power_tangent(off, z_j, alpha)
            p[f"{key}_a"] = val - np.sum(g_o * j[:, :2], axis=1)
            p[f"{key}_g"] = g_o
        # propulsion slacks
        for uav, pos in (("u", plan.u), ("j", plan.j)):
            v = np.diff(pos[:, :2], axis=0) / s.slot_s
            speed = np.hypot(v[:, 0], v[:, 1])
            v0 = s.rotor(uav)["induced_velocity"]
            xx = speed**2 / (2 * v0**2)
            lam0 = np.sqrt(1.0 / (np.sqrt(1.0 + xx**2) + xx))
            p[f"lambda0_{uav}"] = lam0
            p[f"lambda_const_{uav}"] = -(lam0**2) - speed**2 / v0**2
            p[f"v0_{uav}"] = v
        # minimum distances: tangent of the squared distance, vacuous where the altitude gap suffices
        d2min = (s.d_min_m / L) ** 2
        pos = {"u": u, "j": j, "e": e}
        for a_, b_ in _PAIRS:
            delta = pos[a_][:, :2] - pos[b_][:, :2]
            dz2 = (pos[a_][:, 2] - pos[b_][:, 2]) ** 2
            needed = dz2 < d2min * (1 + 1e-6)
            p[f"D_{a_}{b_}_grad"] = np.where(needed[:, None], 2 * delta, 0.0)
            p[f"D_{a_}{b_}_rhs"] = np.where(needed, d2min * (1 + 1e-6) - dz2 + np.sum(delta**2, axis=1), -1.0)
        p["q_u0"], p["q_j0"] = u[:, :2], j[:, :2]
        self._z = (plan.u[:, 2], plan.j[:, 2])
        targets = targets or Targets.normal(s)
        p["weight"], p["r_req"], p["cap"] = targets.weight, targets.r_req, targets.cap
        p.commit()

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
