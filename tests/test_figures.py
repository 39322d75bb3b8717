"""Report figures (agents.figures), the episode animation (agents.animation) and the environment's frames."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)
from agents import figures
from agents.animation import animate, frame_caption
from agents.evaluation import Episode, play
from uav_secure_env.baselines import RandomPolicy
from uav_secure_env import Plan, PlanPolicy, score_plan, straight_line_plan
from uav_secure_env.policies import tour_plan
from uav_secure_env.rendering import SCENE_COLORS, draw_episode, e_band_polygon, frame_title

EIGHT = ("sac", "bcd", "ppo", "fuoj", "ujnp", "uj2d", "heuristic", "random")


@pytest.fixture(scope="module")
def episodes(small) -> dict[str, Episode]:
    """Three different episodes on the small scenario: the tour, the straight line and a random policy."""
    return {"tour": play(PlanPolicy(small, tour_plan(small)), small),
            "heuristic": play(PlanPolicy(small, straight_line_plan(small)), small),
            "random": play(RandomPolicy(small), small)}


@pytest.fixture(scope="module")
def eight(episodes) -> dict[str, Episode]:
    """Eight policies (the three episodes under several names), as a full report has."""
    plays = list(episodes.values())
    return {name: plays[i % len(plays)] for i, name in enumerate(EIGHT)}


def _with_idle_slots(scenario, plan: Plan, idle: list[int]) -> Episode:
    """``plan`` with no GD served in the slots ``idle``, as a scored episode."""
    schedule = plan.schedule.copy()
    schedule[idle] = -1
    changed = Plan(u=plan.u, j=plan.j, p_gd=np.where(schedule >= 0, plan.p_gd, 0.0), p_j=plan.p_j, schedule=schedule)
    return Episode(plan=changed, score=score_plan(scenario, changed), episode_return=0.0, decision_s=0.0)


def _assert_pngs(folder, names, tag):
    import matplotlib.image as mpimg

    assert names and len(set(names)) == len(names)
    for name in names:
        assert name.startswith(f"{tag}_") and name.endswith(".png")
        image = mpimg.imread(folder / name)
        assert image.ndim == 3 and image.shape[0] >= 200 and image.shape[1] >= 400, (name, image.shape)
        assert image.shape[0] <= 4000 and image.shape[1] <= 4000, (name, image.shape)
        assert np.ptp(image[..., :3]) > 0.5, f"{name} is blank"
    assert sorted(p.name for p in folder.iterdir()) == sorted(names), "temporary files left behind"


def test_scenario_figures_two_policies(tmp_path, small, episodes):
    two = {"tour": episodes["tour"], "bcd": episodes["heuristic"]}
    names = figures.scenario_figures(tmp_path, "paper", small, two, ["bcd", "sac"])
    assert names == ["paper_trajectories.png", "paper_time_series.png", "paper_schedule.png"]
    _assert_pngs(tmp_path, names, "paper")


def test_scenario_figures_eight_policies(tmp_path, small, eight):
    names = figures.scenario_figures(tmp_path, "s01", small, eight, ["bcd", "sac", "ppo"])
    assert "s01_paths.png" in names and len(names) == 4  # the per-policy panels come with many policies
    _assert_pngs(tmp_path, names, "s01")


def test_scenario_figures_without_emphasised_policy(tmp_path, small, episodes):
    names = figures.scenario_figures(tmp_path, "x", small, episodes, ["bcd"])
    _assert_pngs(tmp_path, names, "x")


def test_styles_put_bcd_on_top_in_black_and_others_light():
    styles = figures.policy_styles(list(EIGHT), ["bcd", "sac", "ppo"])
    bcd = styles["bcd"]
    assert bcd.color == "black" != SCENE_COLORS["gd"]
    assert bcd.zorder > max(s.zorder for n, s in styles.items() if n != "bcd")
    assert {n for n, s in styles.items() if s.emphasised} == {"bcd", "sac", "ppo"}
    assert min(styles[n].linewidth for n in ("sac", "ppo")) > max(styles[n].linewidth for n in EIGHT[3:])
    colors = [s.color for s in styles.values()]
    assert len(set(colors)) == len(colors)
    assert not set(colors) & set(SCENE_COLORS.values())
    assert figures.highlighted(["tour", "random"], ["bcd"]) == ["tour", "random"]  # none emphasised: all are


def test_range_follows_emphasised_policies_and_reports_clipping():
    styles = figures.policy_styles(["bcd", "random"], ["bcd"])
    (low, high), clipped = figures.emphasised_range({"bcd": np.array([1.0, 2.0]), "random": np.array([0.0, 50.0])},
                                                    styles)
    assert low < 1.0 < 2.0 < high < 50.0 and clipped
    (low, high), clipped = figures.emphasised_range({"bcd": np.array([1.0, 2.0]), "random": np.array([1.5])}, styles,
                                                    extra=(0.0,))
    assert low < 0.0 and not clipped


def test_schedule_matrix_matches_the_plans(small, episodes):
    idle = _with_idle_slots(small, episodes["tour"].plan, [0, 3, 7])
    chosen = {"idle": idle, **episodes}
    matrix = figures.schedule_matrix(chosen)
    assert matrix.shape == (len(chosen), small.n_slots)
    for row, ep in zip(matrix, chosen.values()):
        served = ep.plan.schedule >= 0
        np.testing.assert_array_equal(row[served], ep.plan.schedule[served])
        assert np.all(np.isnan(row[~served]))
    assert np.all(np.isnan(matrix[0, [0, 3, 7]]))


def test_cumulative_asse_ends_at_the_asse(small, episodes):
    idle = _with_idle_slots(small, episodes["tour"].plan, [2, 5])
    for ep in [idle, *episodes.values()]:
        sse = ep.score.slots["sse"]
        assert ep.score.asse == pytest.approx(np.mean(sse), rel=1e-12)  # the paper's ASSE: the mean per-slot SSE
        running = figures.cumulative_asse(ep)
        assert running.shape == (small.n_slots,)
        assert running[0] == pytest.approx(sse[0])
        assert running[-1] == pytest.approx(ep.score.asse, rel=1e-9, abs=1e-15)
        np.testing.assert_allclose(running * np.arange(1, small.n_slots + 1), np.cumsum(sse), rtol=1e-12)


def test_interference_in_dbw_has_a_floor(small, episodes):
    ep = episodes["tour"]
    levels = figures.interference_dbw(ep, -200.0)
    watts = ep.score.slots["interference_w"]
    positive = watts > 0
    np.testing.assert_allclose(levels[positive], np.maximum(10 * np.log10(watts[positive]), -200.0))
    assert np.all(levels >= -200.0) and np.all(np.isfinite(levels))


def test_e_band_is_r_e_from_the_track(small):
    e = small.e_track[:, :2]
    outline = e_band_polygon(e, small.r_e_m)
    start, end = e[0], e[-1]
    direction = (end - start) / np.linalg.norm(end - start)
    along = np.clip((outline - start) @ direction, 0.0, np.linalg.norm(end - start))
    distance = np.linalg.norm(outline - (start + along[:, None] * direction), axis=1)
    np.testing.assert_allclose(distance, small.r_e_m, rtol=1e-9)


def test_suite_figure(tmp_path):
    rng = np.random.default_rng(0)
    ratios = {p: {f"s{i}": (None if i == 3 else float(rng.uniform(0.6, 1.1))) for i in range(20)}
              for p in ("sac", "ppo", "tour")}
    feasible = {"sac": {f"s{i}": i % 7 != 0 for i in range(20)}, "ppo": {f"s{i}": True for i in range(20)},
                "tour": {f"s{i}": False for i in range(20)}}  # a policy with no graded plan at all
    name = figures.suite_figure(tmp_path, ratios, feasible)
    assert name == "suite_ratios.png"
    _assert_pngs(tmp_path, [name], "suite")
    assert figures.suite_figure(tmp_path, ratios, feasible, "other.png") == "other.png"
    assert (tmp_path / "other.png").is_file()


def test_animation_has_one_distinct_frame_per_slot(tmp_path, small, episodes):
    import imageio.v3 as iio

    path = animate(tmp_path / "tour.gif", small, episodes["tour"], "tour")
    assert path == tmp_path / "tour.gif" and sorted(p.name for p in tmp_path.iterdir()) == ["tour.gif"]
    assert path.stat().st_size < 2_000_000
    frames = iio.imread(path, index=None)
    assert frames.shape[0] == small.n_slots
    assert all(not np.array_equal(a, b) for a, b in zip(frames[:-1], frames[1:]))
    assert frame_caption("tour", 3, 16, 1.23456) == "tour: slot 3 / 16, ASSE so far 1.235 bps/Hz"


def test_animation_as_mp4(tmp_path, small, episodes):
    path = animate(tmp_path / "tour.mp4", small, episodes["tour"], "tour", fps=8)
    assert path.stat().st_size > 1000 and sorted(p.name for p in tmp_path.iterdir()) == ["tour.mp4"]


def test_env_frames_show_the_slot(small):
    assert frame_title(small, 12) == f"slot 12 / {small.n_slots}"
    plan = tour_plan(small)
    policy = PlanPolicy(small, plan)
    env = gym.make("DualUAVSecure-v0", scenario=small, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    first = env.render()
    for _ in range(3):
        obs, *_ = env.step(policy.predict(obs)[0])
    frame = env.render()
    env.close()
    assert frame.dtype == np.uint8 and frame.shape == first.shape and frame.shape[2] == 3
    assert not np.array_equal(frame, first)
    # the same drawing from the plan's first 3 slots and the position in the 4th: titled with the slots played
    image, figure = draw_episode(small, plan.u[:4], plan.j[:4], plan.schedule[:3])
    assert figure.get_suptitle() == "slot 3 / 16"
    assert np.mean(image != frame) < 1e-3


def test_record_video_writes_an_mp4(tmp_path, small):
    from gymnasium.wrappers import RecordVideo

    folder = tmp_path / "videos"
    env = RecordVideo(gym.make("DualUAVSecure-v0", scenario=small, render_mode="rgb_array"), str(folder),
                      name_prefix="small")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert [v.name for v in videos] == ["small-episode-0.mp4"] and videos[0].stat().st_size > 1000
