"""agents.leaderboard: the shipped board is what grading the shipped agents gives, and `add` adds one entry."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from agents import leaderboard

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    torch.set_num_threads(1)
    path = tmp_path_factory.mktemp("board") / "leaderboard.json"
    assert leaderboard.main(["--json", str(path)]) == 0
    return path


def test_the_shipped_board_is_current(built):
    """docs/leaderboard.json holds every shipped agent and baseline, with the numbers a fresh grading gives (to 1e-4:
    it was graded on another machine, whose torch and BLAS round differently)."""
    import evaluate

    shipped = json.loads(leaderboard.LEADERBOARD_JSON.read_text())
    fresh = json.loads(built.read_text())
    names = {Path(p).name for p in evaluate.shipped_agents()} | set(leaderboard.board_baselines())
    assert set(fresh["entries"]) == names and set(shipped["entries"]) == names
    assert shipped["suite_version"] == fresh["suite_version"] and shipped["scenarios"] == 64
    for name, entry in fresh["entries"].items():
        a, b = entry["summary"], shipped["entries"][name]["summary"]
        assert a["feasible"] == b["feasible"], name
        for key in ("mean_ratio", "iqm_ratio"):
            assert (a[key] is None) == (b[key] is None), (name, key)
            if a[key] is not None:
                assert a[key] == pytest.approx(b[key], rel=1e-4), (name, key)
    assert "ppo-general" in leaderboard.LEADERBOARD_MD.read_text()
    assert leaderboard.LEADERBOARD_MD.read_text() == leaderboard.render(shipped)  # the table is made from the JSON


def test_add_grades_one_entry_and_keeps_the_others(built, tmp_path, capsys):
    path = tmp_path / "leaderboard.json"
    shutil.copy(built, path)
    before = json.loads(path.read_text())
    (tmp_path / "mine.py").write_text("from uav_secure_env.policies import tour_plan\n"
                                      "import numpy as np\n"
                                      "def make_policy():\n    return lambda obs: np.zeros(13)\n")
    assert leaderboard.main(["add", "--policy", f"{tmp_path / 'mine.py'}:make_policy", "--name", "zeros",
                             "--training", "none", "--json", str(path)]) == 0
    after = json.loads(path.read_text())
    assert set(after["entries"]) == set(before["entries"]) | {"zeros"}
    assert all(after["entries"][n] == e for n, e in before["entries"].items())
    assert after["entries"]["zeros"]["summary"]["feasible"] == 0
    assert "| zeros | 0/64 (0 %) |" in path.with_suffix(".md").read_text()
    assert "zeros on test: feasible 0/64" in capsys.readouterr().out


def test_bad_leaderboard_commands_are_one_line(tmp_path):
    with pytest.raises(SystemExit):
        leaderboard.main(["add", "--json", str(tmp_path / "none.json"), "tour"])
    with pytest.raises(SystemExit):
        leaderboard.main(["build", "tour"])
