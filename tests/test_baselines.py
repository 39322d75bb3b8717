"""uav_secure_env.baselines: one registry of named policies; registering a toy is the one edit that makes it known to
evaluate.py, the reports, EnvConfig.residual_to and the leaderboard."""

from __future__ import annotations

import numpy as np
import pytest

from agents.evaluation import play
from agents.report import resolve_policy
from uav_secure_env import EnvConfig, Scenario, baselines, score_plan
from uav_secure_env.policies import tour_plan
from uav_secure_env.tour_search import searched_tour_plan


@pytest.fixture
def toy():
    """A toy baseline: the loitering tour with J's power halved (a plan, usable as a residual base)."""
    def plan(scenario):
        p = tour_plan(scenario)
        return type(p)(u=p.u, j=p.j, p_gd=p.p_gd, p_j=p.p_j / 2, schedule=p.schedule)

    baselines.register("toy-tour", "the tour with half J's power (a test's toy)", plan=plan, residual_base=True)
    yield plan
    baselines.unregister("toy-tour")


def test_a_registered_toy_is_known_everywhere(toy, small, capsys):
    import evaluate
    from agents import leaderboard

    spec = resolve_policy("toy-tour")
    assert spec.description == "the tour with half J's power (a test's toy)"
    policy, planning_s = spec.build(small)
    episode = play(policy, small)
    expected = score_plan(small, toy(small))
    assert episode.score.asse == pytest.approx(expected.asse, rel=1e-9)  # the plan it replays
    assert "toy-tour" in leaderboard.board_baselines()
    assert "toy-tour" in baselines.residual_bases()
    # a residual agent's zero action replays its base exactly
    import gymnasium as gym

    env = gym.make("DualUAVSecure-v0", scenario=small, config=EnvConfig(residual_to="toy-tour"))
    env.reset(seed=0)
    done = False
    while not done:
        *_, terminated, truncated, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        done = terminated or truncated
    replayed = env.unwrapped.episode_plan()
    np.testing.assert_allclose(replayed.p_j, toy(small).p_j, rtol=1e-9)
    with pytest.raises(SystemExit):  # evaluate.py's POLICY help lists the registry
        evaluate.report_main(["--help"])
    assert "toy-tour" in capsys.readouterr().out


def test_unknown_and_bad_registrations_are_errors(toy):
    bases = "\\['none', 'tour', 'tour-climb', 'tour-fair', 'tour-search', 'toy-tour'\\]"
    with pytest.raises(ValueError, match="residual_to: must be one of " + bases):
        EnvConfig(residual_to="nothing")
    with pytest.raises(ValueError, match="already registered"):
        baselines.register("tour", "again", plan=toy)
    with pytest.raises(ValueError, match="needs a plan"):
        baselines.register("toy-2", "x", build=lambda s: (None, 0.0), residual_base=True)
    with pytest.raises(ValueError, match="not 'none'"):
        baselines.register("none", "x", plan=toy)
    with pytest.raises(ValueError, match="not one of the baselines"):
        baselines.get("nothing")
    assert "toy-2" not in baselines.names()


def test_the_built_in_registry():
    assert baselines.names() == ("bcd", "fuoj", "ujnp", "uj2d", "heuristic", "tour", "tour-climb", "tour-fair",
                                 "tour-search", "random")
    assert baselines.solver_names() == ("bcd", "fuoj", "ujnp", "uj2d")
    assert baselines.residual_bases() == ("tour", "tour-climb", "tour-fair", "tour-search")
    scenario = Scenario.paper_default()
    plans = {name: tour_plan(scenario, climb=name != "tour", fair=name == "tour-fair")
             for name in ("tour", "tour-climb", "tour-fair")}
    plans["tour-search"] = searched_tour_plan(scenario)
    for name, plan in plans.items():  # the residual bases are the plans the tour policies play
        policy, _ = baselines.get(name).build(scenario)
        assert play(policy, scenario).score.asse == pytest.approx(score_plan(scenario, plan).asse, rel=1e-9)
