"""The SCA bounds of the trajectory subproblems, derived here and tested as global bounds.

Each function returns the coefficients of a bound that is tight (value and slope) at the
expansion point and holds for every point of the stated domain; ``tests/test_bounds.py`` checks
both. Angles are in radians here; the subproblems convert with 180/pi. Where the paper's version
differs, the docstring says how.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rate_taylor", "arctan_lower_in_distance", "arctan_upper_in_linear_distance", "arctan_lower_in_height",
           "arctan_upper_in_height", "exp_tangent", "distance_power_tangent", "ARCTAN_CURVATURE"]

#: sup over x > 0 of d^2/dx^2 arctan(z/x), times z^2: 9 / (8 sqrt 3), reached at x = z / sqrt 3.
ARCTAN_CURVATURE = 9.0 / (8.0 * np.sqrt(3.0))


def rate_taylor(a, x0, t0):
    """First-order expansion of ``f(x, t) = ln(1 + A / t) / x`` at ``(x0, t0)``: ``(f0, f_x, f_t)``.

    f is jointly convex for x, t > 0 (Hessian: ``2 g g'' >= g'^2`` with ``g = ln(1 + A/t)``, which
    reduces to ``ln(1 + u) >= u / (2 (2 + u))``), so ``f0 + f_x (x - x0) + f_t (t - t0) <= f(x, t)``
    everywhere. With x = 1 / P^L and t = d^alpha_L this is the U-rate part of (secure2lb); the
    paper's third term writes ``log2(1 + P gamma / t)`` where the expansion point's ``t0`` belongs.
    """
    a, x0, t0 = (np.asarray(v, dtype=float) for v in (a, x0, t0))
    g0 = np.log1p(a / t0)
    return g0 / x0, -g0 / x0**2, -a / (x0 * t0 * (t0 + a))


def arctan_lower_in_distance(z, r0):
    """``arctan(z / r) >= c0 - c1 r`` for all r >= 0, tight at r0 (kappa_3, kappa_5).

    arctan(z / r) is convex in r > 0, so its tangent is a global lower bound; with
    ``r = ||q - w||`` (convex in q) the bound ``c0 - c1 ||q - w||`` is concave in q.
    """
    z, r0 = np.asarray(z, dtype=float), np.asarray(r0, dtype=float)
    c1 = z / (r0**2 + z**2)
    return np.arctan2(z, r0) + c1 * r0, c1


def arctan_upper_in_linear_distance(z, x0):
    """``arctan(z / r) <= f0 + f1 (x - x0) + (m / 2) (x - x0)^2`` for every x <= r, tight at x = x0 = r.

    Used with ``x = u0^T (q - w)``, the tangent of ``r = ||q - w||`` (x <= r by Cauchy-Schwarz).
    arctan(z / x) is decreasing, so arctan(z / r) <= arctan(z / x) for 0 < x <= r; its second
    derivative never exceeds ``m = ARCTAN_CURVATURE / z^2``, so the quadratic is above it for all
    x > 0; at x -> 0 the quadratic is at least pi/2 and it decreases on x <= 0, where it therefore
    still exceeds arctan(z / r) <= pi/2. The result is convex in q, which (B) needs: the paper
    keeps (B) as a non-convex constraint.
    """
    z, x0 = np.asarray(z, dtype=float), np.asarray(x0, dtype=float)
    return np.arctan2(z, x0), -z / (x0**2 + z**2), ARCTAN_CURVATURE / z**2


def arctan_lower_in_height(r, z0, z_lo, z_hi, grid: int = 257):
    """``arctan(z / r) >= f0 + f1 (z - z0) - (m / 2) (z - z0)^2`` for z in [z_lo, z_hi], tight at z0.

    arctan(z / r) is concave in z, so the tangent is an upper bound; subtracting the largest
    curvature ``m = max |d^2/dz^2 arctan(z / r)|`` over the altitude band gives a concave lower
    bound with the true slope. The paper's kappa_8 is the tangent itself, an upper bound, which
    would let the surrogate overstate the LoS probability.
    """
    r, z0 = np.asarray(r, dtype=float), np.asarray(z0, dtype=float)
    zz = np.linspace(z_lo, z_hi, grid)
    rr = r[..., None]
    curvature = 2.0 * zz * rr / (rr**2 + zz**2) ** 2
    peak = np.clip(r / np.sqrt(3.0), z_lo, z_hi)  # the maximiser z = r / sqrt(3), clipped to the band
    m = np.maximum(curvature.max(axis=-1), 2.0 * peak * r / np.maximum(r**2 + peak**2, 1e-300) ** 2)
    return np.arctan2(z0, r), r / (r**2 + z0**2), m * (1.0 + 1e-9)


def arctan_upper_in_height(r, z0):
    """``arctan(z / r) <= f0 + f1 (z - z0)`` for all z (concave in z), tight at z0 (kappa_7)."""
    r, z0 = np.asarray(r, dtype=float), np.asarray(z0, dtype=float)
    return np.arctan2(z0, r), r / (r**2 + z0**2)


def exp_tangent(beta, theta0):
    """``exp(beta theta) >= e0 (1 + beta (theta - theta0))`` for all theta: ``e0 = exp(beta theta0)``.

    With beta = -b this is kappa_1 (p_L), with beta = +b kappa_2 (p_N); both are tangents of a
    convex function, so they are global lower bounds, as the constraints (A), (C) need.
    """
    return np.exp(np.asarray(beta, dtype=float) * np.asarray(theta0, dtype=float))


def distance_power_tangent(offset0, height0, alpha):
    """Tangent of ``(||o||^2 + h^2)^(alpha/2)`` at ``(o0, h0)``: ``(value, d/do, d/dh)``.

    The function is convex for alpha >= 2, so ``value + g_o^T (o - o0) + g_h (h - h0)`` is a global
    lower bound (kappa_4 in o with h fixed, kappa_6 in h with o fixed). The paper's kappa_4 writes
    ``alpha d^(alpha - 2)`` as a separate summand instead of the factor of the inner product.
    """
    o0 = np.asarray(offset0, dtype=float)
    h0 = np.asarray(height0, dtype=float)
    d2 = np.sum(o0**2, axis=-1) + h0**2
    value = d2 ** (alpha / 2.0)
    factor = alpha * d2 ** (alpha / 2.0 - 1.0)
    return value, factor[..., None] * o0, factor * h0
