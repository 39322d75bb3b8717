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

The cones and parameters are stated as in P2.3b (:mod:`solvers.cones`, :mod:`solvers.params`).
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
from .horizontal import _PAIRS, POWER_SCALE_W
from .sca_point import DEG, LENGTH_SCALE_M, SHARED_KEYS, trajectory_point

__all__ = ["VerticalSubproblem"]


class VerticalSubproblem:
    """P2.4b built once per scenario (DPP); ``set_point(plan)`` loads the SCA point, then solve.

    Args:
        scenario: the scenario.
        fix_u: keep U's altitude profile at its current value (the FUOJ benchmark).
        margin: relative safety margin on the speed, budget and IT constraints (R_min's is in
            :class:`~solvers.phase1.Targets`).
    """

    def __init__(self, scenario: Scenario, fix_u: bool = False, margin: float = 1e-7):
        s = scenario
        n, k, L = s.n_slots, s.n_gds, LENGTH_SCALE_M
        self.scenario, self.fix_u = s, fix_u
        self.z_u = cp.Variable(n, name="z_U")
        self.z_j = cp.Variable(n, name="z_J")
        V = lambda name: cp.Variable(n, name=name)  # noqa: E731
        x, t, y, e_l, e_n, sse = (V(nm) for nm in ("x_k", "t_kU", "y_JE", "e_L", "e_N", "R_sec_lb"))
        theta_jp, phi_jp, u_l, u_n = (V(nm) for nm in ("theta_JP", "phi_JP", "u_L", "u_N"))
        vec = ("r_u", "f_c", "f_x", "f_t", "z_u0", "z_j0", "k8a", "k8b", "k8m", "w_l", "w_n", "ln_b_l", "ln_b_n",
               "h_je2", "yy_a", "yy_b", "y_cap", "y0", "e_cap_l", "e_cap_n", "k1a", "k1b", "k2a", "k2b", "k7a", "k7b",
               "kda", "kdb", "kdm", "k6l_a", "k6l_b", "k6n_a", "k6n_b", "it_root_l", "it_root_n", "it_gd") + tuple(
            f"D_{a_}{b_}_{part}" for a_, b_ in _PAIRS for part in ("grad", "rhs"))
        self.p = ParameterPack({**{key: n for key in vec}, "radius": (), "assign": (k, n), "weight": k, "cap": k,
                                "r_req": k}, "P2.4b_point")  # w_k, cap_k and p01r's r_req_k (solvers.phase1)
        p = self.p
        c = s.plos_a * np.exp(s.plos_a * s.plos_b)
        e_z = s.e_track[:, 2] / L
        ones = np.ones(n)
        cones = ConeSet()  # explicit, stacked cones (solvers.cones), as in P2.3b
        cons = []
        # The altitude steps dz = z - z0 enter the bounds through z: each bound's constant term is shifted
        # by its slope times z0 in set_point (a parameter times z0 would not be DPP), so no dz variables.
        dz_u, dz_j = self.z_u - p["z_u0"], self.z_j - p["z_j0"]
        # U's rate with F6: t >= d_kU^alpha_L through d_kU >= ||r_kU, z_U||, and x >= 1 + c e^{-b theta}
        # with U's elevation theta at its concave lower bound (F6) (theta >= 0 follows from x <= 1 + c)
        d_u, dz_u_sq = V("d_kU"), V("dz_U_sq")
        cones.norm_le([p["r_u"], self.z_u], d_u)
        cones.pow_ge(t, ones, d_u, 1.0 / s.alpha_los)
        cones.square_le(dz_u, dz_u_sq)
        theta = DEG * (p["k8a"] + cp.multiply(p["k8b"], self.z_u) - cp.multiply(p["k8m"], dz_u_sq) / 2)
        cones.exp_le(-s.plos_b * theta, (x - 1) / c)
        rate_u = p["f_c"] + cp.multiply(p["f_x"], x) + cp.multiply(p["f_t"], t)
        # E's rate (yySCA in z), with l_y <= ln(1 + y0 y) shared by the two logistic terms
        l_y = V("ln_1p_y")
        cones.square_le(self.z_j - e_z, p["yy_a"] - cp.multiply(p["yy_b"], y) - p["h_je2"])
        eta = cp.Variable(k, name="eta")  # each GD's average surrogate SSE, counted up to cap_k
        cons += eavesdropper_and_secrecy(cones, p, y, l_y, e_l, e_n, sse, eta, rate_u, n)
        # IT (ITnew1) with F7, F8 and the concave (D); the logs as in P2.3b
        dz_j_sq = V("dz_J_sq")
        cones.square_le(dz_j, dz_j_sq)
        cons += [theta_jp >= DEG * (p["k7a"] + cp.multiply(p["k7b"], self.z_j)),  # F8
                 phi_jp <= DEG * (p["kda"] + cp.multiply(p["kdb"], self.z_j) - cp.multiply(p["kdm"], dz_j_sq) / 2)]
        p_l = p["k1a"] - cp.multiply(p["k1b"], theta_jp)  # A (tangent kappa_1)
        p_n = p["k2a"] + cp.multiply(p["k2b"], phi_jp)  # C (tangent kappa_2, scaled by p_N0)
        t_l = p["k6l_a"] + cp.multiply(p["k6l_b"], self.z_j)  # F7, h = L
        t_n = p["k6n_a"] + cp.multiply(p["k6n_b"], self.z_j)  # F7, h = N
        for h, p_h, t_h, u_h in (("L", p_l, t_l, u_l), ("N", p_n, t_n, u_n)):
            g_h = V(f"g_{h}")  # g_h^2 <= p_h t_h, g_h^(2/3) u_h^(1/3) >= it_root_h
            cones.hyperbolic_le(g_h, p_h, t_h)
            cones.pow_ge(g_h, u_h, p[f"it_root_{h.lower()}"], 2.0 / 3.0)
        cons += [u_l + u_n + p["it_gd"] <= 1 - margin]
        cons += [x <= 1 + c, t <= 1e3, e_l <= p["e_cap_l"], e_n <= p["e_cap_n"]]
        # kinematics and vertical propulsion
        v_step = s.v_z_max_mps * s.slot_s / L * (1 - margin)
        for uav, z, dz in (("u", self.z_u, dz_u), ("j", self.z_j, dz_j)):
            start, end = s.endpoints(uav)
            rise = z[1:] - z[:-1]
            climb = cp.Variable(n - 1, nonneg=True, name=f"climb_{uav.upper()}")  # max(rise, 0)
            cons += [z[0] == start[2] / L, z[-1] == end[2] / L,  # p01o
                     z >= s.h_min_m / L, z <= s.h_max_m / L,  # p01p
                     rise <= v_step, rise >= -v_step,  # p01m
                     dz <= p["radius"], dz >= -p["radius"],
                     climb >= rise]
            power = s.weight(uav) * climb * L / s.slot_s
            cons += [cp.sum(power) / (n - 1) / POWER_SCALE_W <= s.budgets(uav)[1] * (1 - margin) / POWER_SCALE_W]
        for a_, b_ in _PAIRS:
            za = self.z_u if a_ == "u" else self.z_j
            zb = self.z_j if b_ == "j" else e_z
            cons += [cp.multiply(p[f"D_{a_}{b_}_grad"], za - zb) >= p[f"D_{a_}{b_}_rhs"]]  # Dd-Df
        if fix_u:
            cons += [self.z_u == p["z_u0"]]
        cons += cones.constraints()
        self.cone_counts = cones.counts
        self.problem = cp.Problem(cp.Maximize(p["weight"] @ eta), cons)
        if not self.problem.is_dpp():
            raise AssertionError(f"P2.4b must be DPP: {[str(c)[:90] for c in cons if not c.is_dpp()]}")

    def set_point(self, plan: Plan, trust_radius_m: float = 40.0, targets: Targets | None = None) -> None:
        """Expand every bound at ``plan``; altitudes move at most ``trust_radius_m`` per slot; ``targets``
        are the R_min requirements and weights (default :meth:`~solvers.phase1.Targets.normal`).

        Raises :class:`~solvers.params.NonFiniteParameterError` if the point has non-finite values.
        """
        s, p, L = self.scenario, self.p, LENGTH_SCALE_M
        pt = trajectory_point(s, plan)
        for key in SHARED_KEYS + ("h_je2", "r_u"):
            p[key] = pt[key]
        u, j, e = pt["u"], pt["j"], pt["e"]
        p["radius"] = trust_radius_m / L
        p["z_u0"], p["z_j0"] = u[:, 2], j[:, 2]
        a8, b8, m8 = bounds.arctan_lower_in_height(pt["r_u"], u[:, 2], s.h_min_m / L, s.h_max_m / L)
        p["k8a"], p["k8b"], p["k8m"] = a8 - b8 * u[:, 2], b8, m8  # F6, constant shifted from dz to z
        # IT: the bounds in the altitude of J
        off, r_j, z_j = pt["off_jp"], pt["r_jp"], pt["z_j"]
        a7, b7 = bounds.arctan_upper_in_height(r_j, z_j)
        p["k7a"], p["k7b"] = a7 - b7 * z_j, b7
        ad, bd, md = bounds.arctan_lower_in_height(r_j, z_j, s.h_min_m / L, s.h_max_m / L)
        p["kda"], p["kdb"], p["kdm"] = ad - bd * z_j, bd, md
        for key, alpha in (("k6l", s.alpha_los), ("k6n", s.alpha_nlos)):
            val, _, g_h = bounds.distance_power_tangent(off, z_j, alpha)
            p[f"{key}_a"], p[f"{key}_b"] = val - g_h * z_j, g_h
        # minimum distances (tangent of the squared altitude gap), vacuous where the horizontal gap suffices
        d2min = (s.d_min_m / L) ** 2
        pos = {"u": u, "j": j, "e": e}
        for a_, b_ in _PAIRS:
            h2_ab = np.sum((pos[a_][:, :2] - pos[b_][:, :2]) ** 2, axis=1)
            dz = pos[a_][:, 2] - pos[b_][:, 2]
            needed = h2_ab < d2min * (1 + 1e-6)
            p[f"D_{a_}{b_}_grad"] = np.where(needed, 2 * dz, 0.0)
            p[f"D_{a_}{b_}_rhs"] = np.where(needed, d2min * (1 + 1e-6) - h2_ab + dz**2, -1.0)
        self._xy = (plan.u[:, :2], plan.j[:, :2])
        targets = targets or Targets.normal(s)
        p["weight"], p["r_req"], p["cap"] = targets.weight, targets.r_req, targets.cap
        p.commit()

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
