"""Every SCA bound of the solver is tight at its expansion point and a global bound where stated."""

import numpy as np
import pytest

from solvers import bounds

RNG = np.random.default_rng(0)


def test_rate_taylor_is_tight_global_lower_bound():
    a = RNG.uniform(0.01, 100, 2000)
    x0, t0 = RNG.uniform(1, 60, 2000), RNG.uniform(0.05, 30, 2000)
    x, t = RNG.uniform(1, 60, 2000), RNG.uniform(0.05, 30, 2000)
    f0, fx, ft = bounds.rate_taylor(a, x0, t0)
    assert f0 == pytest.approx(np.log1p(a / t0) / x0, rel=1e-14)
    assert np.all(f0 + fx * (x - x0) + ft * (t - t0) <= np.log1p(a / t) / x + 1e-12)
    h = 1e-6  # slopes match the function's
    assert fx == pytest.approx((np.log1p(a / t0) / (x0 + h) - np.log1p(a / t0) / (x0 - h)) / (2 * h), rel=1e-5)
    assert ft == pytest.approx((np.log1p(a / (t0 + h)) - np.log1p(a / (t0 - h))) / (2 * h) / x0, rel=1e-4)


def test_arctan_lower_in_distance():
    z, r0, r = RNG.uniform(0.3, 1.5, 2000), RNG.uniform(0, 4, 2000), RNG.uniform(0, 4, 2000)
    c0, c1 = bounds.arctan_lower_in_distance(z, r0)
    assert c0 - c1 * r0 == pytest.approx(np.arctan2(z, r0), rel=1e-14)
    assert np.all(c0 - c1 * r <= np.arctan2(z, r) + 1e-12)


def test_arctan_upper_in_linear_distance_holds_for_any_x_below_r():
    z, x0 = RNG.uniform(0.3, 1.5, 4000), RNG.uniform(0, 4, 4000)
    r = RNG.uniform(0, 4, 4000)
    x = r - RNG.uniform(0, 6, 4000)  # any tangent value x <= r, negative ones included
    f0, f1, m = bounds.arctan_upper_in_linear_distance(z, x0)
    assert f0 == pytest.approx(np.arctan2(z, x0), rel=1e-14)
    assert np.all(f0 + f1 * (x - x0) + 0.5 * m * (x - x0) ** 2 >= np.arctan2(z, r) - 1e-12)


def test_arctan_bounds_in_height():
    r, z0, z = RNG.uniform(0, 4, 4000), RNG.uniform(0.3, 1.5, 4000), RNG.uniform(0.3, 1.5, 4000)
    f0, f1, m = bounds.arctan_lower_in_height(r, z0, 0.3, 1.5)
    assert f0 == pytest.approx(np.arctan2(z0, r), rel=1e-14)
    assert np.all(f0 + f1 * (z - z0) - 0.5 * m * (z - z0) ** 2 <= np.arctan2(z, r) + 1e-12)
    g0, g1 = bounds.arctan_upper_in_height(r, z0)
    assert np.all(g0 + g1 * (z - z0) >= np.arctan2(z, r) - 1e-12)
    assert f1 == pytest.approx(g1) and g1 == pytest.approx((np.arctan2(z0 + 1e-7, r) - np.arctan2(z0 - 1e-7, r)) / 2e-7,
                                                           rel=1e-5)


@pytest.mark.parametrize("beta", [-0.14, 0.14])
def test_exp_tangent(beta):
    th0, th = RNG.uniform(0, 90, 1000), RNG.uniform(0, 90, 1000)
    e0 = bounds.exp_tangent(beta, th0)
    assert np.all(e0 * (1 + beta * (th - th0)) <= np.exp(beta * th) * (1 + 1e-12))


@pytest.mark.parametrize("alpha", [2.2, 3.4])
def test_distance_power_tangent(alpha):
    o0, h0 = RNG.uniform(-3, 3, (1000, 2)), RNG.uniform(0.3, 1.5, 1000)
    o, h = RNG.uniform(-3, 3, (1000, 2)), RNG.uniform(0.3, 1.5, 1000)
    v, g_o, g_h = bounds.distance_power_tangent(o0, h0, alpha)
    assert v == pytest.approx((np.sum(o0**2, 1) + h0**2) ** (alpha / 2), rel=1e-14)
    lin = v + np.sum(g_o * (o - o0), 1) + g_h * (h - h0)
    assert np.all(lin <= (np.sum(o**2, 1) + h**2) ** (alpha / 2) * (1 + 1e-12))
