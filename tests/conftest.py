import os
import tempfile

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# solver results cached by the tests go to a fresh folder, not the user's cache
os.environ["UAV_SECURE_ENV_CACHE"] = tempfile.mkdtemp(prefix="uav-secure-env-test-cache-")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # torch is a runtime dependency; tolerate a partial dev install
    pass

from hypothesis import settings

from uav_secure_env import Scenario

# Property tests draw the same examples on every run ("ci", the default), so a run of the suite is
# reproducible; `pytest --hypothesis-profile=explore` (or HYPOTHESIS_PROFILE=explore) searches new ones.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


#: The tests marked ``slow`` (``python -m pytest -m "not slow"`` runs the rest, for a quick check while developing):
#: whole modules that train agents, build venvs or sweep the solver, and single tests of 5 s or more elsewhere
#: (measured with ``--durations`` on the project's 2-core machine). One home: add a test here, not in its module.
SLOW_MODULES = {"test_example_rllib", "test_example_skrl", "test_example_cleanrl", "test_seeds", "test_reproduce_paper",
                "test_train_jax", "test_jax_ppo", "test_fresh_draws", "test_other_libraries", "test_agents",
                "test_sweep", "test_leaderboard", "test_weights", "test_compiled_search", "test_compiled_search_plans"}
SLOW_TESTS = {"test_robustness.py::test_fuzz_random_and_extreme_actions",
              "test_bad_input_round3.py::test_a_sweep_survives_a_killed_worker",
              "test_bad_input_round3.py::test_only_the_scenario_that_kills_its_worker_fails",
              "test_bad_input_round3.py::test_a_ray_address_where_nothing_answers_is_one_line_at_once",
              "test_bad_input_round3.py::test_a_ray_address_that_answers_but_is_no_cluster_is_one_line_in_time",
              "test_bad_input_round3.py::test_a_report_killed_part_way_leaves_the_earlier_one",
              "test_bad_input_round3.py::test_an_unwritable_cache_costs_the_reuse_not_the_result",
              "test_bad_input_round3.py::test_a_sweep_stopped_part_way_leaves_the_earlier_results",
              "test_suites.py::test_evaluate_on_a_suite_uses_the_shipped_results",
              "test_suites.py::test_a_failed_scenario_is_a_row_not_an_abort",
              "test_benchmark.py::test_evaluate_policy_flag",
              "test_train_cli.py::test_flags_reach_the_model_and_a_resumed_run_keeps_them",
              "test_train_cli.py::test_help_lists_every_section_with_its_defaults",
              "test_bad_input.py::test_a_non_finite_solver_flag_is_refused_before_the_solve",
              "test_bad_input.py::test_an_output_that_would_overwrite_an_input_is_a_one_line_error",
              "test_figures.py::test_record_video_writes_an_mp4",
              "test_solver_phase1.py::test_several_starts_keep_the_best",
              "test_conventions.py::test_the_longest_allowed_episode_ends_terminated_not_truncated",
              "test_docs.py::test_the_site_builds_with_warnings_as_errors",
              "test_docs.py::test_the_readme_examples_run",
              "test_solver_faults.py::test_tiny_gamma_is_a_clear_infeasibility_report",
              "test_solver_phase1.py::test_a_given_plan_is_one_more_start",
              "test_jax_env.py::test_episodes_equal_the_numpy_vector_environment",
              "test_jax_env.py::test_padded_scenarios_of_different_k_step_as_their_own_k",
              "test_suites.py::test_unknown_suite_is_one_line",
              "test_physics_properties.py::test_propulsion_minimum_matches_grid_argmin_and_minimum_mean_power",
              "test_solver.py::test_cli_solve", "test_figures.py::test_scenario_figures_eight_policies",
              "test_suites.py::test_held_out_scenarios_never_come_from_training_seeds"}


def pytest_collection_modifyitems(config, items):
    # the slow modules first (a stable sort keeps each module's own order): pytest-xdist's loadscope hands modules to
    # the workers in this order, so the long ones start at once and the short ones fill the gaps at the end
    items.sort(key=lambda item: item.path.stem not in SLOW_MODULES)
    seen, files = set(), set()
    for item in items:
        module = item.path.stem
        name = f"{item.path.name}::{item.originalname}"
        seen.add(name)
        files.add(item.path.name)
        if module in SLOW_MODULES or name in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)
    if not config.getoption("keyword"):  # a renamed slow test must not fall out of the list unnoticed
        lost = sorted(t for t in SLOW_TESTS if t.split("::")[0] in files and t not in seen)
        if lost:
            raise pytest.UsageError(f"tests/conftest.py SLOW_TESTS names tests that do not exist: {lost}")


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario.paper_default()


@pytest.fixture(scope="session")
def small() -> Scenario:
    """16 slots, 2 GDs, P near D1, E crossing the area: every mechanism of the default, smaller."""
    return Scenario.paper_default().replace(
        duration_s=16.0, u_start_m=(-80.0, 0.0, 30.0), u_end_m=(80.0, 0.0, 30.0), j_start_m=(-80.0, 0.0, 50.0),
        j_end_m=(80.0, 0.0, 50.0), e_start_m=(-100.0, 80.0, 85.0), e_end_m=(100.0, -20.0, 85.0),
        gd_xy_m=((-40.0, 30.0), (40.0, -30.0)), pu_xy_m=(-40.0, 40.0))
