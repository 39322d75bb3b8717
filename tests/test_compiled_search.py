"""The compiled searched tour end to end (uav_secure_env.compiled_search) and the switch between the search's backends.

One compilation (K = 4, N = 40: the paper's layout and a val-wide draw with four GDs and other budgets, powers,
Gamma and R_min) serves both scenarios; the plan is the numpy search's, its schedule equal and its floats to 1e-9.
The parts are checked one by one against numpy on more shapes in ``test_compiled_search_tracks.py`` and
``test_compiled_search_plans.py``.
"""

import numpy as np
import pytest

jax = pytest.importorskip("jax", reason="the JAX extra (pip install -e '.[jax]'; dev includes it)")

import uav_secure_env.compiled_search as compiled_search_package  # noqa: E402
from uav_secure_env import EnvConfig, Scenario, baselines, core, score_plan, tour_search  # noqa: E402
from uav_secure_env.compiled_search import compiled_searched_tour_plan, prepare, search  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def _four_gd_scenarios() -> list[Scenario]:
    wide = next(s for s in load_suite("val-wide").scenarios.values() if s.n_gds == 4)
    assert wide.gamma_w != Scenario().gamma_w
    return [Scenario(), wide]


def _assert_same_plan(got, ref, scenario: Scenario):
    np.testing.assert_array_equal(got.schedule, ref.schedule)
    for field in ("u", "j", "p_gd", "p_j"):
        np.testing.assert_allclose(getattr(got, field), getattr(ref, field), rtol=1e-9, atol=1e-12)
    a, b = score_plan(scenario, got), score_plan(scenario, ref)
    assert a.feasible == b.feasible
    assert a.asse == pytest.approx(b.asse, rel=1e-9)


@pytest.fixture(autouse=True)
def _numpy_backend_after():
    yield
    tour_search.set_search_backend("numpy")


def test_the_compiled_search_plans_the_numpy_searchs_plan_with_one_compilation():
    scenarios = _four_gd_scenarios()
    seconds = prepare(scenarios[0])
    assert seconds > 0.0
    compiled = search.compiled_search.cache_info().currsize
    for s in scenarios:
        _assert_same_plan(compiled_searched_tour_plan(s), tour_search.searched_tour_plan(s), s)
    assert search.compiled_search.cache_info().currsize == compiled  # the same K and N: no new compilation


def test_the_backend_switch_plans_the_baseline_and_the_residual_base(monkeypatch):
    s = _four_gd_scenarios()[1]
    with pytest.raises(ValueError, match="search backend: must be one of"):
        tour_search.set_search_backend("torch")
    config = EnvConfig(residual_to="tour-search", gd_order="x")
    numpy_base = core.residual_base(s, config)
    tour_search.set_search_backend("jax")
    assert tour_search.search_backend() == "jax"
    _assert_same_plan(baselines.get("tour-search").plan(s), tour_search.searched_tour_plan(s), s)
    # the base's one-off set-up (the compilation) runs before its plan, which core times: the seconds it reports
    calls = []
    for module, name in ((compiled_search_package, "prepare"), (tour_search, "backend_plan")):
        monkeypatch.setattr(module, name, lambda x, f=getattr(module, name), n=name: calls.append(n) or f(x))
    jax_base = core.residual_base(s, config)
    assert calls == ["prepare", "backend_plan"]
    assert jax_base is not numpy_base  # each backend's base is its own entry of the cache
    for field in ("u", "j", "fixed"):
        np.testing.assert_allclose(getattr(jax_base, field), getattr(numpy_base, field), rtol=1e-9, atol=1e-12)
