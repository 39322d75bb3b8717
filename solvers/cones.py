"""Cone constraints gathered per cone type, so that cvxpy compiles one constraint object per type.

cvxpy's compile time (``ConicSolver.format_constraints``) grows with the number of cone constraint
*objects* times the size of the DPP parameter tensor: each object costs one sparse product whose
width is (variables + 1) x (parameters + 1). Atoms such as ``exp``, ``log``, ``logistic``,
``norm``, ``square`` and ``power`` each add their own cone objects (and auxiliary variables).
The trajectory subproblems therefore state their cones explicitly through :class:`ConeSet`, which
stacks them into one ``ExpCone``, one ``PowCone3D`` and one ``SOC`` per cone dimension. The
feasible set is the same; P2.3b compiles about ten times faster (``benchmarks/solver_bench.py``).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from cvxpy.constraints import SOC, ExpCone, PowCone3D

__all__ = ["ConeSet"]


LN2 = float(np.log(2.0))


def _vec(expr) -> cp.Expression:
    expr = cp.Expression.cast_to_const(expr) if not isinstance(expr, cp.Expression) else expr
    return cp.reshape(expr, (expr.size,), order="C") if expr.ndim != 1 else expr


class ConeSet:
    """Collects elementwise cone constraints on 1-D expressions; :meth:`constraints` stacks them."""

    def __init__(self) -> None:
        self._exp: list[tuple[cp.Expression, cp.Expression]] = []
        self._pow: list[tuple[cp.Expression, cp.Expression, cp.Expression, np.ndarray]] = []
        self._soc: dict[int, list[tuple[cp.Expression, list[cp.Expression]]]] = {}

    def exp_le(self, x, z) -> None:
        """``exp(x) <= z`` elementwise (the exponential cone with y = 1)."""
        x, z = _vec(x), _vec(z)
        self._exp.append((x, z))

    def log_ge(self, z, x) -> None:
        """``log(z) >= x`` elementwise (the same cone as ``exp(x) <= z``)."""
        self.exp_le(x, z)

    def norm_le(self, parts, t) -> None:
        """``||(parts[0][i], parts[1][i], ...)||_2 <= t[i]`` for every i (a second-order cone each)."""
        parts = [_vec(p) for p in parts]
        self._soc.setdefault(len(parts), []).append((_vec(t), parts))

    def square_le(self, x, t) -> None:
        """``x^2 <= t`` elementwise, as the rotated cone ``||(2x, t - 1)|| <= t + 1``."""
        t = _vec(t)
        self.norm_le([2 * _vec(x), t - 1], t + 1)

    def hyperbolic_le(self, x, y, z) -> None:
        """``x^2 <= y z`` with ``y, z >= 0`` elementwise, as ``||(2x, y - z)|| <= y + z``."""
        y, z = _vec(y), _vec(z)
        self.norm_le([2 * _vec(x), y - z], y + z)

    def pow_ge(self, x, y, z, alpha: float) -> None:
        """``x^alpha y^(1 - alpha) >= |z|`` elementwise (a 3D power cone each), 0 < alpha < 1."""
        x, y, z = _vec(x), _vec(y), _vec(z)
        self._pow.append((x, y, z, np.full(x.size, float(alpha))))

    def constraints(self) -> list[cp.Constraint]:
        """One ExpCone, one PowCone3D and one SOC per dimension, each over every collected cone."""
        out: list[cp.Constraint] = []
        if self._exp:
            x = cp.hstack([x for x, _ in self._exp])
            z = cp.hstack([z for _, z in self._exp])
            out.append(ExpCone(x, np.ones(x.size), z))
        if self._pow:
            x, y, z = (cp.hstack([item[i] for item in self._pow]) for i in range(3))
            out.append(PowCone3D(x, y, z, np.concatenate([item[3] for item in self._pow])))
        for dim in sorted(self._soc):
            items = self._soc[dim]
            t = cp.hstack([t for t, _ in items])
            rows = [cp.hstack([parts[i] for _, parts in items]) for i in range(dim)]
            out.append(SOC(t, cp.vstack(rows), axis=0))
        return out

    @property
    def counts(self) -> dict[str, int]:
        """Number of cones per type (for diagnostics)."""
        return {"exp": sum(x.size for x, _ in self._exp), "pow": sum(x.size for x, *_ in self._pow),
                **{f"soc{d + 1}": sum(t.size for t, _ in items) for d, items in self._soc.items()}}


def eavesdropper_and_secrecy(cones: ConeSet, p, y, l_y, e_l, e_n, sse, eta, rate_u, n: int) -> list[cp.Constraint]:
    """The part of P2.3b and P2.4b after the jamming ratio ``y``: E's rate (yySCA), the SSE and R_min.

    ``l_y <= ln(1 + y0 y)`` is shared by both logistic terms; ``e_h >= logistic(z_h)`` is stated as
    ``exp(-e_h) + exp(z_h - e_h) <= 1``; the SSE is the legitimate rate's bound minus E's
    (secure2lb); ``eta_k`` is at most each GD's average SSE over its slots and at most ``cap_k``, and
    meets the requirement ``r_req_k`` (p01r: R_min with a small margin, or less in phase 1, see
    :mod:`solvers.phase1`). Returns the non-cone constraints; the cones go into ``cones``.
    """
    cones.log_ge(1 + cp.multiply(p["y0"], y), l_y)
    cons = [y >= 0, y <= p["y_cap"]]
    for e_h, ln_b in ((e_l, p["ln_b_l"]), (e_n, p["ln_b_n"])):
        v = cp.Variable((2, n), name=f"logistic_{e_h.name()}")
        cones.exp_le(-e_h, v[0])
        cones.exp_le(ln_b - l_y - e_h, v[1])
        cons += [v[0] + v[1] <= 1]
    cons += [sse <= (rate_u - cp.multiply(p["w_l"], e_l) - cp.multiply(p["w_n"], e_n)) / LN2,
             eta <= p["assign"] @ sse / n, eta <= p["cap"], eta >= p["r_req"]]  # p01r
    return cons
