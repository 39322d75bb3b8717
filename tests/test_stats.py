"""agents.stats: per-seed summaries (mean, min, max, IQM with a bootstrap interval)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agents.stats import iqm, summarize


def test_iqm_by_hand():
    # 8 values: trim 2 at each end, the mean of the middle four
    assert iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx((3 + 4 + 5 + 6) / 4, rel=1e-15)
    # 5 values: int(0.25 * 5) = 1 trimmed at each end
    assert iqm([0.949, 0.968, 0.976, 0.960, 0.955]) == pytest.approx((0.955 + 0.960 + 0.968) / 3, rel=1e-15)


def test_summary_of_five_seeds():
    s = summarize([0.949, 0.968, 0.976, 0.960, 0.955])
    assert (s.n, s.min, s.max) == (5, 0.949, 0.976)
    assert s.mean == pytest.approx(np.mean([0.949, 0.968, 0.976, 0.960, 0.955]), rel=1e-15)
    assert s.min <= s.iqm_ci_low <= s.iqm <= s.iqm_ci_high <= s.max
    assert summarize([0.949, 0.968, 0.976, 0.960, 0.955]) == s  # the bootstrap is seeded
    assert set(s.to_dict()) == {"n", "mean", "min", "max", "iqm", "iqm_ci_low", "iqm_ci_high"}


def test_equal_seeds_give_a_point_interval():
    s = summarize([0.5, 0.5, 0.5])
    assert s.iqm == s.iqm_ci_low == s.iqm_ci_high == 0.5


@pytest.mark.parametrize("bad", [[0.5], [], [0.5, float("nan")], [[0.5, 0.6]]])
def test_bad_values_are_one_clear_error(bad):
    with pytest.raises(ValueError, match="values: need at least 2 finite numbers"):
        summarize(bad)


@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=12))
def test_summary_is_ordered(values):
    s = summarize(values, n_resamples=200)
    tol = 1e-9 * max(1.0, max(abs(v) for v in values))
    assert s.min - tol <= s.iqm_ci_low <= s.iqm_ci_high <= s.max + tol
    assert s.min - tol <= s.iqm <= s.max + tol and s.min - tol <= s.mean <= s.max + tol
