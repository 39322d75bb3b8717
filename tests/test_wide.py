"""The wide scenario distribution (issue #24): ScenarioRandomizer.wide(), its ranges, and the wide suites."""

import math

import numpy as np
import pytest

from uav_secure_env import Scenario, ScenarioRandomizer
from uav_secure_env.randomizer import WIDE
from uav_secure_env.suites import draw_suite_scenarios, fingerprint, held_out_fingerprints, load_suite


@pytest.fixture(scope="module")
def wide_draws():
    base, r = Scenario.paper_default(), ScenarioRandomizer.wide()
    return [r.sample(base, np.random.default_rng(s)) for s in range(60)]


def test_wide_draws_stay_inside_the_documented_ranges(wide_draws):
    base = Scenario.paper_default()
    for s in wide_draws:
        assert 2 <= s.n_gds <= 8
        assert -120.0 <= 10.0 * math.log10(s.gamma_w) <= -90.0
        assert 30.0 <= s.duration_s <= 50.0 and s.n_slots == base.n_slots  # N fixed, delta_t = T / N
        assert s.slot_s * s.n_slots == pytest.approx(s.duration_s, rel=1e-12)
        assert 0.0 <= s.r_min_bps_hz <= 0.5 and 5.0 <= s.r_e_m <= 15.0
        for avg, peak in (("p_gd_avg_w", "p_gd_max_w"), ("p_j_avg_w", "p_j_max_w")):
            ratio = getattr(s, avg) / getattr(base, avg)
            assert 0.5 - 1e-12 <= ratio <= 2.0 + 1e-12 and getattr(s, avg) <= getattr(s, peak)
        for uav in ("u", "j"):
            least_hor, least_ver = s.minimum_budgets(uav)
            hor, ver = s.budgets(uav)
            base_hor, base_ver = base.budgets(uav)
            assert hor >= 1.02 * least_hor - 1e-9 and hor <= max(1.15 * base_hor, 1.02 * least_hor) + 1e-9
            assert ver >= 0.85 * base_ver - 1e-9 and ver <= 1.15 * base_ver + 1e-9 and ver >= least_ver
        d = np.hypot(*(s.gd_xy[:, None] - s.gd_xy[None]).transpose(2, 0, 1))[np.triu_indices(s.n_gds, 1)]
        assert d.min() >= 40.0


def test_wide_draws_cover_their_ranges(wide_draws):
    """Not a degenerate distribution: every K appears and each range is spread over most of its width."""
    assert {s.n_gds for s in wide_draws} == set(range(2, 9))
    spans = {"gamma": [10 * math.log10(s.gamma_w) for s in wide_draws], "T": [s.duration_s for s in wide_draws],
             "rmin": [s.r_min_bps_hz for s in wide_draws], "re": [s.r_e_m for s in wide_draws]}
    for name, (low, high) in {"gamma": (-120, -90), "T": (30, 50), "rmin": (0, 0.5), "re": (5, 15)}.items():
        assert max(spans[name]) - min(spans[name]) > 0.7 * (high - low), name


def test_the_wide_randomizer_is_seeded():
    base, r = Scenario.paper_default(), ScenarioRandomizer.wide()
    assert r.sample(base, np.random.default_rng(7)) == r.sample(base, np.random.default_rng(7))
    assert r.sample(base, np.random.default_rng(7)) != r.sample(base, np.random.default_rng(8))


def test_a_wide_range_left_out_keeps_the_base_value():
    base = Scenario.paper_default()
    r = ScenarioRandomizer.wide(gamma_db_range=None, n_gds_range=None)
    s = r.sample(base, np.random.default_rng(3))
    assert s.gamma_w == base.gamma_w and s.n_gds == base.n_gds and s.r_min_bps_hz != base.r_min_bps_hz


@pytest.mark.parametrize("changes, field", [
    ({"n_gds_range": (5, 3)}, "n_gds_range"),
    ({"n_gds_range": (2.5, 3)}, "n_gds_range"),
    ({"gamma_db_range": (-90, 10)}, "gamma_db_range"),
    ({"duration_s_range": "long"}, "duration_s_range"),
    ({"budget_scale_range": (float("nan"), 1.0)}, "budget_scale_range"),
    ({"budget_floor_margin": -0.1}, "budget_floor_margin"),
])
def test_bad_wide_ranges_are_one_line_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=f"randomizer.{field}") as info:
        ScenarioRandomizer.wide(**changes)
    assert "\n" not in str(info.value)


def test_wide_suites_are_stratified_by_k():
    for name, size in (("val-wide", 35), ("test-wide", 161)):
        suite = load_suite(name)
        ks = [e.scenario.n_gds for e in suite.entries]
        assert len(ks) == size and ks[:14] == [2, 3, 4, 5, 6, 7, 8] * 2
        assert min(ks.count(k) for k in range(2, 9)) >= (23 if name == "test-wide" else 5)
    assert [s.n_gds for s in draw_suite_scenarios("val-wide", 7)] == list(range(2, 9))


def test_wide_training_draws_miss_the_held_out_suites(wide_draws):
    held_out = held_out_fingerprints()
    assert {fingerprint(e.scenario) for e in load_suite("test-wide").entries} <= held_out
    assert not {fingerprint(s) for s in wide_draws} & held_out
    assert set(WIDE) <= {f for f in vars(ScenarioRandomizer.wide())}


def test_the_paper_sweeps_points_span_the_wide_ranges_on_the_paper_layout():
    """scripts/paper_sweeps.py: each sweep moves one number of the paper's scenario over the wide range (a budget
    never below the wide distribution's floor, so J's horizontal budget starts at it), the rest Table III's."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("paper_sweeps", Path(__file__).resolve().parents[1] / "scripts" /
                                                  "paper_sweeps.py")
    sweeps = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sweeps)
    base = Scenario.paper_default()
    pts = sweeps.points(3)
    assert [round(v, 6) for v, _ in pts["gamma"]] == [-120.0, -105.0, -90.0]
    assert [v for v, _ in pts["duration"]] == [30.0, 40.0, 50.0]
    assert all(s.n_slots == 40 and s.slot_s == pytest.approx(v / 40, rel=1e-12) for v, s in pts["duration"])
    least = base.minimum_budgets("j")[0]
    j_hor = [v for v, _ in pts["j_hor_budget"]]
    assert j_hor[0] == pytest.approx(1.02 * least, rel=1e-9) and j_hor[-1] == pytest.approx(130 * 1.15, rel=1e-9)
    assert [v for v, _ in pts["u_hor_budget"]] == pytest.approx([175 * 0.85, 175.0, 175 * 1.15], rel=1e-9)
    short = dict(pts["duration"])[30.0]  # J's 130 W is short of what 400 m in 29.25 s need: raised to its floor
    assert short.j_hor_budget_w == pytest.approx(1.02 * short.minimum_budgets("j")[0], rel=1e-12)
    assert short.j_hor_budget_w > 130.0 and short.u_hor_budget_w == 175.0
    for name, points in pts.items():
        for _, s in points:  # one number moved, the layout and the rest as Table III
            assert s.gd_xy_m == base.gd_xy_m and s.r_min_bps_hz == base.r_min_bps_hz
