"""train.py as a thin command line over agents.training (issue #25): its one-line usage errors without reading what tyro
prints, a bug's traceback kept, and --randomize around another base scenario with named val and test suites.

Cheap: nothing here trains; a run is stopped where the model would be built."""

from __future__ import annotations

import fractions
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

import train
from agents import training
from agents.config import SACConfig
from uav_secure_env import Scenario
from uav_secure_env.cli import run_cli
from uav_secure_env.randomizer import fingerprint
from uav_secure_env.suites import shipped_suite

ROOT = Path(__file__).resolve().parents[1]


def _usage_error(argv, capsys) -> str:
    """The one line ``train.parse_args(argv)`` writes, checked to be one line with exit code 2."""
    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert err.endswith(" (see python train.py --help)\n"), err
    return err


def _cli_error(argv, capsys) -> str:
    """The one line ``python train.py ARGV`` ends with when the mistake is found after parsing (run_cli's)."""
    with pytest.raises(SystemExit) as exc:
        run_cli(lambda: train.main(argv))
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize("argv, words", [
    (["--bogus"], ["Unrecognized options: --bogus"]),
    (["--ppo.lerning-rate", "1"], ["Unrecognized options: --ppo.lerning-rate, 1; did you mean --ppo.learning-rate?"]),
    (["--learning-rate", "1"], ["did you mean --ppo.learning-rate or --sac.learning-rate?"]),
    (["--quick", "--val_suit", "x", "--seed", "1"], ["Unrecognized options: --val_suit, x; did you mean --val-suite?"]),
])
def test_an_unknown_flag_is_one_line_with_the_closest_flags(argv, words, capsys):
    err = _usage_error(argv, capsys)
    for word in words:
        assert word in err, (word, err)


def test_the_one_line_does_not_need_tyros_error_hook(monkeypatch, capsys):
    """Without tyro's (experimental) parse-error hook, as another tyro release may be, a bad value is still one line,
    and tyro prints nothing of its own."""
    import importlib

    import uav_secure_env.cli as cli

    real = importlib.import_module

    def without_hook(name, *a, **k):
        if name == "tyro._errors":
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(cli.importlib, "import_module", without_hook)
    err = _usage_error(["--algo", "dqn", "--seed", "2"], capsys)
    assert "cannot read the command line '--algo dqn --seed 2'" in err
    assert "did you mean --ppo.learning-rate?" in _usage_error(["--ppo.lerning-rate", "1"], capsys)  # tyro-free
    assert train.parse_args(["--seed", "3"]).seed == 3


def test_given_flags_are_the_ones_named_even_at_their_defaults():
    _, given = train.parse(["--n-envs", "64", "--ppo.no-fused-adam", "--env.gd_order", "scenario", "--seed=0"])
    assert given == {"n_envs", "ppo.fused_adam", "env.gd_order", "seed"}


def test_train_py_bogus_is_exactly_one_line(monkeypatch, capsys):
    """``python train.py --bogus`` as run_cli runs it (in this process: torch is loaded already)."""
    monkeypatch.setattr(sys, "argv", ["train.py", "--bogus"])
    with pytest.raises(SystemExit) as exc:
        run_cli(train.main)
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and out == ""
    assert err == "error: Unrecognized options: --bogus (see python train.py --help)\n", err


# --------------------------------------------------------------------------- a bug keeps its traceback


def test_an_internal_error_keeps_its_traceback_and_a_mistake_stays_one_line(monkeypatch, tmp_path, capsys):
    def bug(args):
        return {}["scenario"]  # a bug in the training code: KeyError

    monkeypatch.setattr(training, "scenarios_of", bug)
    with pytest.raises(KeyError):
        run_cli(lambda: train.main(["--quick", "--out", str(tmp_path / "a")]))

    def library(args):
        return fractions.Fraction("not a number")  # a plain ValueError raised inside a library: a bug too

    monkeypatch.setattr(training, "scenarios_of", library)
    with pytest.raises(ValueError, match="Invalid literal for Fraction"):
        run_cli(lambda: train.main(["--quick", "--out", str(tmp_path / "b")]))
    monkeypatch.undo()
    err = _cli_error(["--quick", "--randomize", "--val-suite", "nowhere", "--out", str(tmp_path / "c")], capsys)
    assert err.startswith("error: --val-suite: 'nowhere' is neither a shipped suite (paper, test, test-wide, val, val-wide) nor a folder")
    assert not (tmp_path / "c").exists()


# --------------------------------------------------------------------------- --randomize's base and suites


def test_bad_randomize_flags_are_one_line_naming_the_flag(small, tmp_path, capsys):
    missing = tmp_path / "missing.json"
    err = _cli_error(["--randomize", "--base-scenario", str(missing), "--out", str(tmp_path / "r")], capsys)
    assert err.startswith(f"error: --base-scenario: scenario file {missing}: cannot read")
    scen = tmp_path / "small.json"
    small.save(scen)
    err = _cli_error(["--randomize", "--base-scenario", str(scen), "--out", str(tmp_path / "r")], capsys)
    assert err.startswith("error: --val-suite val: 16 of its 16 scenarios") and "but the run trains for K = 2" in err
    err = _cli_error(["--randomize", "--val-suite", "test", "--out", str(tmp_path / "r")], capsys)
    assert "error: --val-suite test: 64 of its scenarios" in err and "held-out --test-suite test" in err
    err = _cli_error(["--randomize", "--scenario", str(scen), "--out", str(tmp_path / "r")], capsys)
    assert err.startswith("error: --randomize: trains over draws around --base-scenario")
    assert not (tmp_path / "r").exists()
    for argv, flag in ((["--base-scenario", str(scen)], "--base-scenario"),
                       (["--test-suite", "paper"], "--test-suite")):
        with pytest.raises(ValueError, match=f"^{flag}: only with --randomize"):
            train.parse_args(argv)
    with pytest.raises(ValueError, match="^--val-suite: must be a suite's name or a folder, got ''"):
        train.parse_args(["--randomize", "--val-suite", ""])


def test_randomize_draws_around_the_base_scenario_and_never_the_held_out_suite(tmp_path, monkeypatch):
    base = Scenario.paper_default().replace(u_start_m=(-190.0, 10.0, 30.0), u_hor_budget_w=180.0)
    path = tmp_path / "base.json"
    base.save(path)
    test = tmp_path / "test"  # a held-out suite of two scenarios, as a folder
    test.mkdir()
    held = shipped_suite("test").entries[:2]
    for entry in held:
        shutil.copy(entry.path, test / entry.path.name)
    args = training.resolve(training.Args(randomize=True, base_scenario=str(path), val_suite="paper",
                                          test_suite=str(test)))
    scenario, dist = training.scenarios_of(args)
    assert scenario == dist.base == base and dist.val.name == "paper" and len(dist.test.entries) == 2
    assert dist.randomizer.exclude == {fingerprint(e.scenario) for e in held}
    rng = np.random.default_rng(0)
    for _ in range(3):
        drawn = dist.randomizer.sample(dist.base, rng)
        assert np.allclose(drawn.u_start_m, base.u_start_m) and drawn.u_hor_budget_w == 180.0 and drawn.n_gds == 4
        assert not np.allclose(drawn.gd_xy, base.gd_xy)

    built = {}

    class Built(Exception):
        pass

    def build_model(args, scenario, run_dir, randomizer=None, env_config=None):  # the run stops where it would train
        built.update(scenario=scenario, randomizer=randomizer)
        raise Built

    monkeypatch.setattr(training, "build_model", build_model)
    with pytest.raises(Built):
        training.train(training.Args(randomize=True, base_scenario=str(path), val_suite="paper",
                                     test_suite=str(test), quick=True, out=str(tmp_path / "run")))
    assert built["scenario"] == base and built["randomizer"].exclude == dist.randomizer.exclude
    settings = training.run_settings(args)
    assert (settings["base_scenario"], settings["val_suite"], settings["test_suite"]) == (str(path), "paper", str(test))


def test_the_report_grades_best_on_the_held_out_suite(tmp_path):
    shutil.copytree(ROOT / "models" / "ppo-general" / "seed0", tmp_path / "best")
    line, data = training._held_out_grade(tmp_path, shipped_suite("paper"))
    assert line.startswith("Held out: `best/` on suite paper (5 scenarios, never drawn in training) against BCD")
    assert data["suite"] == "paper" and data["scenarios"] == 5
    assert set(data["ratios"]) == set(data["feasible_by_scenario"])
    assert 0 <= data["feasible"] <= 5 and 0.0 <= data["score"] <= 1.5


# --------------------------------------------------------------------------- the module's API


def test_the_api_counts_settings_that_differ_from_the_defaults_as_given():
    assert training.resolve(training.Args(quick=True)).total_timesteps == 20_000
    assert training.resolve(training.Args(quick=True, total_timesteps=3000)).total_timesteps == 3000
    args = training.Args(algo="sac")
    resolved = training.resolve(args)
    assert (resolved.total_timesteps, resolved.n_envs) == (300_000, 4) and args.total_timesteps is None  # a copy
    assert training.resolve(resolved) == resolved
    with pytest.raises(ValueError, match=r"^--sac\.\*: settings of SAC, but --algo is ppo$"):
        training.resolve(training.Args(sac=SACConfig(tau=0.5)))
    assert train.Args is training.Args and train.parse_args(["--quick"]) == training.resolve(training.Args(quick=True))
