"""Property tests of the physics over random parameters (hypothesis), on both evaluation paths.

tests/test_physics.py checks the formulas against an independent implementation at Table III's
constants; these check the shape of the model for any physically valid constants: LoS
probability, rate monotonicity, secrecy below the legitimate rate, the propulsion minimum, and
interference growing with power. Each property is checked on Python floats (the single
environment's path) and on numpy arrays (the vector environment, the solver, score_plan).
"""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from uav_secure_env import physics

SETTINGS = settings(max_examples=200, deadline=None)


def finite(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


@st.composite
def channels(draw):
    """Channel constants in the ranges the scenario's validation allows, with d >= 1 m links."""
    alpha_los = draw(finite(2.0, 3.5))
    return dict(rho0=draw(finite(1e-8, 1e-4)), mu=draw(finite(1e-3, 1.0)), alpha_los=alpha_los,
                alpha_nlos=draw(finite(alpha_los, 5.0)), plos_a=draw(finite(1.0, 30.0)), plos_b=draw(finite(0.05, 1.0)),
                noise_power=draw(finite(1e-15, 1e-11)))


@st.composite
def rotors(draw):
    return dict(p0=draw(finite(20.0, 200.0)), p1=draw(finite(20.0, 200.0)), tip_speed=draw(finite(80.0, 200.0)),
                induced_velocity=draw(finite(2.0, 10.0)), fuselage_drag_ratio=draw(finite(0.1, 1.0)),
                air_density=draw(finite(1.0, 1.3)), rotor_solidity=draw(finite(0.02, 0.1)),
                disc_area=draw(finite(0.1, 1.0)))


def both_paths(f, *args, **kwargs):
    """``f`` on Python floats and on numpy arrays; the two must agree."""
    scalar = float(f(*(float(a) for a in args), **kwargs))
    array = float(f(*(np.array([a], dtype=float) for a in args), **kwargs)[0])
    assert math.isclose(scalar, array, rel_tol=1e-12, abs_tol=1e-300), (f.__name__, scalar, array)
    return scalar


# ---------------------------------------------------------------------------------------------- LoS probability
@SETTINGS
@given(a=finite(0.5, 90.0), b=finite(0.01, 5.0), t1=finite(0.0, 90.0), t2=finite(0.0, 90.0))
def test_los_probability_in_unit_interval_and_non_decreasing_in_elevation(a, b, t1, t2):
    low, high = sorted((t1, t2))
    p_low = both_paths(physics.los_probability, low, a=a, b=b)
    p_high = both_paths(physics.los_probability, high, a=a, b=b)
    assert 0.0 <= p_low <= p_high <= 1.0


@SETTINGS
@given(z=finite(1.0, 1000.0), d1=finite(0.0, 2000.0), d2=finite(0.0, 2000.0))
def test_elevation_falls_with_horizontal_distance(z, d1, d2):
    near, far = sorted((d1, d2))
    assert 90.0 >= both_paths(physics.elevation_deg, z, near) >= both_paths(physics.elevation_deg, z, far) > 0.0


# ---------------------------------------------------------------------------------------------- rates
@SETTINGS
@given(ch=channels(), p=finite(1e-6, 1.0), z=finite(30.0, 150.0), d1=finite(0.0, 1000.0), d2=finite(0.0, 1000.0))
def test_rates_decrease_with_distance(ch, p, z, d1, d2):
    near, far = sorted((d1, d2))
    lb = {k: v for k, v in ch.items() if k not in ("mu", "alpha_nlos")}
    for f, kw in ((physics.expected_rate_gd_to_u, ch), (physics.rate_gd_to_u_lower_bound, lb)):
        r_near, r_far = both_paths(f, p, near, z, **kw), both_paths(f, p, far, z, **kw)
        assert r_near >= r_far * (1 - 1e-12) >= 0.0, (f.__name__, r_near, r_far)
    assert both_paths(physics.rate_gd_to_u_lower_bound, p, far, z, **lb) <= both_paths(
        physics.expected_rate_gd_to_u, p, far, z, **ch) * (1 + 1e-12)


@SETTINGS
@given(ch=channels(), pk=finite(1e-6, 1.0), pj1=finite(0.0, 1.0), pj2=finite(0.0, 1.0), r_e=finite(0.0, 30.0),
       d1=finite(0.0, 500.0), d2=finite(0.0, 500.0), d_je=finite(0.0, 500.0), dz=finite(-120.0, 120.0),
       z_e=finite(30.0, 150.0))
def test_eavesdropper_bound_falls_with_distance_and_jamming(ch, pk, pj1, pj2, r_e, d1, d2, d_je, dz, z_e):
    assume(d_je + r_e > 1e-3 or abs(dz) > 1e-3)  # J on top of E with r_E = 0: outside the model (p01q)
    near, far = sorted((d1, d2))
    weak, strong = sorted((pj1, pj2))
    rate = lambda d, pj: both_paths(physics.eavesdropper_rate_ub, pk, pj, d, z_e, d_je, dz, r_e=r_e, **ch)  # noqa
    assert rate(near, weak) >= rate(far, weak) * (1 - 1e-12) >= 0.0
    assert rate(near, weak) >= rate(near, strong) * (1 - 1e-12)


@SETTINGS
@given(ux=finite(-300, 300), uy=finite(-300, 300), uz=finite(30, 150), jx=finite(-300, 300), jy=finite(-300, 300),
       jz=finite(30, 150), slot=st.integers(0, 39), p_gd=finite(0.0, 0.2), p_j=finite(0.0, 0.1),
       k=st.integers(-1, 3), r_e=finite(0.0, 10.0))
def test_secrecy_never_above_the_legitimate_rate(scenario, ux, uy, uz, jx, jy, jz, slot, p_gd, p_j, k, r_e):
    s = scenario.replace(r_e_m=r_e)
    e = s.e_track[slot]
    assume(math.dist((jx, jy, jz), e) > 1e-3 or r_e > 0)
    for u, j, e_hat in (((ux, uy, uz), (jx, jy, jz), e), ([(ux, uy, uz)] * 2, [(jx, jy, jz)] * 2, [e, e])):
        out = physics.slot_outcome(s, np.array(u), np.array(j), np.array(e_hat), p_gd, p_j, k)
        values = [np.ravel(getattr(out, f)) for f in ("rate_u", "rate_u_expected", "rate_e", "sse", "sse_exact")]
        rate_u, rate_u_exp, rate_e, sse, sse_exact = values
        assert all(np.all(np.isfinite(v)) for v in values)
        assert np.all(sse >= 0.0) and np.all(sse <= rate_u) and np.all(sse_exact <= rate_u_exp)
        assert np.all(rate_u <= rate_u_exp * (1 + 1e-12)) and np.all(sse <= sse_exact + 1e-12)
        if k < 0:
            assert np.all(sse == 0.0)


# ---------------------------------------------------------------------------------------------- propulsion
@SETTINGS
@given(rotor=rotors(), max_speed=finite(10.0, 40.0), frac=finite(0.0, 1.0))
def test_propulsion_minimum_matches_grid_argmin_and_minimum_mean_power(rotor, max_speed, frac):
    v = np.linspace(0.0, max_speed, 100_001)
    p = physics.propulsion_power_horizontal(v, **rotor)
    i = int(np.argmin(p))
    v_star, p_star = v[i], p[i]
    # the grid minimum is a minimum of the curve: nothing nearby is lower (scalar path)
    for dv in (1e-3, 1e-2, 0.1, 1.0):
        for w in (v_star - dv, v_star + dv):
            if 0.0 <= w <= max_speed:
                assert both_paths(physics.propulsion_power_horizontal, w, **rotor) >= p_star - 1e-9
    # below the minimum-power speed, mixing speeds reaches the curve's minimum
    slow = frac * v_star
    assert abs(physics.minimum_mean_horizontal_power(slow, max_speed=max_speed, rotor=rotor) - p_star) <= 1e-3
    # above it the envelope never exceeds the curve (up to the documented 1e-3 W of its 4001-point hull)
    fast = v_star + frac * (max_speed - v_star)
    env_fast = physics.minimum_mean_horizontal_power(fast, max_speed=max_speed, rotor=rotor)
    assert p_star - 1e-3 <= env_fast <= both_paths(physics.propulsion_power_horizontal, fast, **rotor) + 1e-3


def test_scenario_minimum_budget_is_the_curve_minimum_at_low_speed(scenario):
    """A UAV that must barely move needs the curve's minimum (cheapest speed ~10.2 m/s) on average."""
    s = scenario.replace(u_end_m=(-190.0, 0.0, 30.0), j_end_m=(-190.0, 0.0, 50.0))
    v = np.linspace(0.0, s.v_xy_max_mps, 250_001)
    grid_min = physics.propulsion_power_horizontal(v, **s.rotor("u")).min()
    hor, ver = s.minimum_budgets("u")
    assert abs(hor - grid_min) <= 1e-3 and ver == 0.0


# ---------------------------------------------------------------------------------------------- interference
powers = st.one_of(st.just(0.0), finite(1e-6, 1.0))  # no denormal powers: their products underflow to zero


@SETTINGS
@given(ch=channels(), pj1=powers, pj2=powers, pg1=powers, pg2=powers,
       d=finite(0.0, 500.0), d2=finite(0.0, 500.0), z=finite(30.0, 150.0), d_kp=finite(1.0, 500.0),
       alpha_pu=finite(2.0, 4.0))
def test_interference_increases_with_power_and_falls_with_distance(ch, pj1, pj2, pg1, pg2, d, d2, z, d_kp, alpha_pu):
    kw = {k: v for k, v in ch.items() if k != "noise_power"}
    gain = float(physics.mean_gain_gd_to_pu(d_kp, rho0=ch["rho0"], alpha_pu=alpha_pu))
    (lo_j, hi_j), (lo_g, hi_g) = sorted((pj1, pj2)), sorted((pg1, pg2))
    near, far = sorted((d, d2))
    total = lambda pj, pg, dist: both_paths(physics.interference_at_pu, pj, dist, z, pg, gain, **kw)  # noqa: E731
    base = total(lo_j, lo_g, near)
    assert total(hi_j, lo_g, near) >= base and total(lo_j, hi_g, near) >= base >= 0.0
    jam, gd = (lambda pj: total(pj, 0.0, near)), (lambda pg: total(0.0, pg, near))  # noqa: E731
    if hi_j > lo_j * (1 + 1e-12):
        assert jam(hi_j) > jam(lo_j)  # strictly: every gain is positive
    if hi_g > lo_g * (1 + 1e-12):
        assert gd(hi_g) > gd(lo_g)
    # in the sum, strictly wherever the increase is above the total's floating-point resolution (a
    # one-ulp change of the GD's power under full jamming is absorbed: 1e-6 W and 1e-6 W + 1 ulp)
    if jam(hi_j) - jam(lo_j) > 1e-12 * base:
        assert total(hi_j, lo_g, near) > base
    if gd(hi_g) - gd(lo_g) > 1e-12 * base:
        assert total(lo_j, hi_g, near) > base
    assert total(hi_j, hi_g, far) <= total(hi_j, hi_g, near) * (1 + 1e-12)
    assert math.isclose(total(2 * hi_j, 2 * hi_g, near), 2 * total(hi_j, hi_g, near), rel_tol=1e-12)  # linear

