"""Physics against hand-computed values and an independent scalar implementation of the paper."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_secure_env import physics

# Table III constants, written out independently of Scenario.
RHO0, MU, AL, AN, A, B, SIGMA2 = 1e-6, 0.01, 2.2, 3.4, 11.95, 0.14, 1e-13
ROTOR = dict(p0=79.86, p1=88.63, tip_speed=120.0, induced_velocity=4.03, fuselage_drag_ratio=0.6, air_density=1.225,
             rotor_solidity=0.05, disc_area=0.503)
CH = dict(rho0=RHO0, mu=MU, alpha_los=AL, alpha_nlos=AN, plos_a=A, plos_b=B, noise_power=SIGMA2)


# ---------------------------------------------------------------- an independent reference (math only)
def ref_plos(z, dxy):
    theta = 180.0 / math.pi * math.atan(z / dxy) if dxy > 0 else 90.0
    return 1.0 / (1.0 + A * math.exp(-B * (theta - A)))


def ref_rate_u(p, dxy, z):
    d = math.sqrt(dxy**2 + z**2)
    pl = ref_plos(z, dxy)
    rl = log2_1p(p * RHO0 * d**-AL / SIGMA2)
    rn = log2_1p(p * MU * RHO0 * d**-AN / SIGMA2)
    return pl * rl + (1 - pl) * rn, pl * rl


def ref_rate_e_ub(pk, pj, q_e_hat, z_e, w_k, q_j, z_j, r_e):
    dke = math.dist(q_e_hat, w_k) - r_e
    hl = RHO0 / (dke**2 + z_e**2) ** (AL / 2)
    hn = MU * RHO0 / (dke**2 + z_e**2) ** (AN / 2)
    hje = RHO0 / ((math.dist(q_j, q_e_hat) + r_e) ** 2 + (z_j - z_e) ** 2)
    theta = 180 / math.pi * math.atan(z_e / dke)
    pl = 1 / (1 + A * math.exp(-B * (theta - A)))
    den = pj * hje + SIGMA2
    return pl * log2_1p(pk * hl / den) + (1 - pl) * log2_1p(pk * hn / den)


def ref_p_hor(v):
    r = ROTOR
    return (r["p0"] * (1 + 3 * v**2 / r["tip_speed"] ** 2)
            + 0.5 * r["fuselage_drag_ratio"] * r["air_density"] * r["rotor_solidity"] * r["disc_area"] * v**3
            + r["p1"] * (math.sqrt(1 + v**4 / (4 * r["induced_velocity"] ** 4))
                         - v**2 / (2 * r["induced_velocity"] ** 2)) ** 0.5)


def log2_1p(x):
    return math.log1p(x) / math.log(2.0)


def rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


# ---------------------------------------------------------------- hand-computed values
def test_los_probability_hand_values():
    assert physics.los_probability(A, a=A, b=B) == pytest.approx(1.0 / (1.0 + A), rel=1e-15)
    assert physics.los_probability(90.0, a=A, b=B) == pytest.approx(1 / (1 + 11.95 * math.exp(-0.14 * 78.05)),
                                                                    rel=1e-15)
    assert physics.elevation_deg(30.0, 30.0) == pytest.approx(45.0, rel=1e-15)
    assert physics.elevation_deg(30.0, 0.0) == 90.0


def test_rate_hand_value_directly_above():
    # U 30 m straight above D_k at 0.05 W: theta = 90 deg, d = 30 m.
    pl = 1 / (1 + 11.95 * math.exp(-0.14 * (90 - 11.95)))
    snr_l = 0.05 * 1e-6 * 30**-2.2 / 1e-13
    snr_n = 0.05 * 1e-8 * 30**-3.4 / 1e-13
    expected = pl * math.log2(1 + snr_l) + (1 - pl) * math.log2(1 + snr_n)
    assert physics.expected_rate_gd_to_u(0.05, 0.0, 30.0, **CH) == pytest.approx(expected, rel=1e-12)
    lb = physics.rate_gd_to_u_lower_bound(0.05, 0.0, 30.0, rho0=RHO0, alpha_los=AL, plos_a=A, plos_b=B,
                                          noise_power=SIGMA2)
    assert lb == pytest.approx(pl * math.log2(1 + snr_l), rel=1e-12)
    assert lb == pytest.approx(0.99979 * math.log2(1 + 0.05e7 * 30**-2.2), rel=1e-4)  # P^L ~ 1 overhead


def test_propulsion_hand_values():
    assert physics.propulsion_power_horizontal(0.0, **ROTOR) == pytest.approx(79.86 + 88.63, rel=1e-15)
    v = np.linspace(0, 25, 25001)
    p = physics.propulsion_power_horizontal(v, **ROTOR)
    assert v[p.argmin()] == pytest.approx(10.2, abs=0.1)
    assert p.min() == pytest.approx(126.0, abs=0.1)
    assert physics.propulsion_power_vertical(3.0, weight=20.0) == 60.0
    assert physics.propulsion_power_vertical(-3.0, weight=20.0) == 0.0


def test_interference_hand_value():
    # J 40 m above P at 0.1 W, D1 10 m from P at 0.02 W with alpha_P = 3.
    pl = 1 / (1 + 11.95 * math.exp(-0.14 * (90 - 11.95)))
    jam = 0.1 * (pl * 1e-6 * 40**-2.2 + (1 - pl) * 1e-8 * 40**-3.4)
    gd = 0.02 * 1e-6 / 10**3
    got = physics.interference_at_pu(0.1, 0.0, 40.0, 0.02, physics.mean_gain_gd_to_pu(10.0, rho0=RHO0, alpha_pu=3.0),
                                     rho0=RHO0, mu=MU, alpha_los=AL, alpha_nlos=AN, plos_a=A, plos_b=B)
    assert got == pytest.approx(jam + gd, rel=1e-12)


def test_minimum_mean_horizontal_power():
    # below the minimum-power speed, mixing speeds reaches the global minimum; above it the curve itself
    best = physics.propulsion_power_horizontal(np.linspace(0, 25, 250001), **ROTOR).min()
    assert physics.minimum_mean_horizontal_power(3.0, max_speed=25.0, rotor=ROTOR) == pytest.approx(best, abs=1e-4)
    assert physics.minimum_mean_horizontal_power(400 / 39, max_speed=25.0, rotor=ROTOR) == pytest.approx(
        ref_p_hor(400 / 39), abs=1e-4)
    assert physics.minimum_mean_horizontal_power(20.0, max_speed=25.0, rotor=ROTOR) == pytest.approx(
        ref_p_hor(20.0), abs=1e-4)


# ---------------------------------------------------------------- against the reference on random inputs
coord = st.floats(-400, 400, allow_nan=False)
height = st.floats(30, 150, allow_nan=False)
power = st.floats(1e-4, 0.2, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(p=power, x=coord, y=coord, z=height)
def test_rates_match_reference(p, x, y, z):
    dxy = math.hypot(x, y)
    exp_ref, lb_ref = ref_rate_u(p, dxy, z)
    assert rel(float(physics.expected_rate_gd_to_u(p, dxy, z, **CH)), exp_ref) < 1e-9
    lb = physics.rate_gd_to_u_lower_bound(p, dxy, z, rho0=RHO0, alpha_los=AL, plos_a=A, plos_b=B, noise_power=SIGMA2)
    assert rel(float(lb), lb_ref) < 1e-9
    assert lb <= physics.expected_rate_gd_to_u(p, dxy, z, **CH)


@settings(max_examples=200, deadline=None)
@given(pk=power, pj=st.floats(0, 0.1), ex=coord, ey=coord, jx=coord, jy=coord, zj=height,
       r_e=st.floats(0, 20), k=st.integers(0, 3))
def test_eavesdropper_bound_matches_reference(pk, pj, ex, ey, jx, jy, zj, r_e, k):
    w = [(-150, 50), (-90, -60), (60, 60), (160, -50)][k]
    if math.dist((ex, ey), w) < r_e + 1e-3 or math.dist((jx, jy), (ex, ey)) + abs(zj - 85.0) < 1.0:
        return  # outside the model: ||q_E_hat - w_k|| >= r_E, and J is not on top of E (p01q)
    ref = ref_rate_e_ub(pk, pj, (ex, ey), 85.0, w, (jx, jy), zj, r_e)
    got = physics.eavesdropper_rate_ub(pk, pj, math.dist((ex, ey), w), 85.0, math.dist((jx, jy), (ex, ey)), zj - 85.0,
                                       r_e=r_e, **CH)
    assert rel(float(got), ref) < 1e-9


@settings(max_examples=200, deadline=None)
@given(v=st.floats(0, 25))
def test_propulsion_matches_reference(v):
    assert rel(float(physics.propulsion_power_horizontal(v, **ROTOR)), ref_p_hor(v)) < 1e-9


# ---------------------------------------------------------------- invariants
@settings(max_examples=150, deadline=None)
@given(pk=power, pj=st.floats(0, 0.1), ex=coord, ey=coord, jx=coord, jy=coord, zj=height,
       r_e=st.floats(1, 20), angle=st.floats(0, 2 * math.pi), frac=st.floats(0, 1))
def test_eavesdropper_bound_covers_every_true_position(pk, pj, ex, ey, jx, jy, zj, r_e, angle, frac):
    """E anywhere within r_E of its estimate never gets more SE than the bound."""
    w = (-90.0, -60.0)
    if math.dist((ex, ey), w) < r_e:
        return
    tx, ty = ex + frac * r_e * math.cos(angle), ey + frac * r_e * math.sin(angle)
    d_true = math.dist((tx, ty), w)
    jam = pj * RHO0 / (math.dist((jx, jy), (tx, ty)) ** 2 + (zj - 85.0) ** 2)
    true_rate = physics.expected_rate_gd_to_u(pk, d_true, 85.0, **{**CH, "noise_power": SIGMA2 + jam})
    bound = physics.eavesdropper_rate_ub(pk, pj, math.dist((ex, ey), w), 85.0, math.dist((jx, jy), (ex, ey)),
                                         zj - 85.0, r_e=r_e, **CH)
    assert true_rate <= bound * (1 + 1e-12) + 1e-15


@settings(max_examples=100, deadline=None)
@given(z=height, d1=st.floats(0, 300), d2=st.floats(0, 300))
def test_los_probability_in_unit_interval_and_rises_with_elevation(z, d1, d2):
    near, far = sorted((d1, d2))
    p_near = physics.los_probability(physics.elevation_deg(z, near), a=A, b=B)
    p_far = physics.los_probability(physics.elevation_deg(z, far), a=A, b=B)
    assert 0.0 < p_far <= p_near < 1.0


def test_rates_fall_with_distance_and_secrecy_below_legitimate():
    d = np.linspace(0, 400, 401)
    r = physics.expected_rate_gd_to_u(0.05, d, 60.0, **CH)
    assert np.all(np.diff(r) < 0)
    sse = physics.secrecy_rate(r, r[::-1])
    assert np.all(sse <= r) and np.all(sse >= 0)


def test_broadcasting_over_batches():
    p = np.full((5, 7), 0.05)
    d = np.random.default_rng(0).uniform(0, 300, (5, 7))
    z = np.random.default_rng(1).uniform(30, 150, (7,))
    r = physics.expected_rate_gd_to_u(p, d, z, **CH)
    assert r.shape == (5, 7)
    assert r[2, 3] == pytest.approx(ref_rate_u(0.05, d[2, 3], z[3])[0], rel=1e-12)


def test_slot_outcome_idle_and_scheduled(scenario):
    u, j, e = np.array([-150.0, 50.0, 60.0]), np.array([0.0, 0.0, 80.0]), scenario.e_track[10]
    idle = physics.slot_outcome(scenario, u, j, e, 0.1, 0.05, -1)
    assert idle.sse == 0 and idle.rate_u == 0 and idle.rate_e == 0
    jam_only = physics.jammer_interference_at_pu(0.05, math.dist(j[:2], scenario.pu_xy), 80.0, rho0=RHO0, mu=MU,
                                                 alpha_los=AL, alpha_nlos=AN, plos_a=A, plos_b=B)
    assert idle.interference == pytest.approx(jam_only, rel=1e-12)
    out = physics.slot_outcome(scenario, u, j, e, 0.02, 0.05, 0)
    ref_u = ref_rate_u(0.02, 0.0, 60.0)
    ref_e = ref_rate_e_ub(0.02, 0.05, e[:2], e[2], (-150, 50), j[:2], j[2], scenario.r_e_m)
    assert out.rate_u == pytest.approx(ref_u[1], rel=1e-9)
    assert out.rate_u_expected == pytest.approx(ref_u[0], rel=1e-9)
    assert out.sse == pytest.approx(max(ref_u[1] - ref_e, 0.0), rel=1e-9)
    assert out.interference == pytest.approx(jam_only + 0.02 * 1e-6 / 10**3, rel=1e-9)
