"""train.py's command line (tyro): nested --ppo.* / --sac.* / --env.* flags, --config files, settings.json, --resume.

The end-to-end test trains one PPO update (2,560 steps on the small scenario, ~10 s) with non-default
hyperparameters and environment settings, checks that the model and the saved settings carry them, and
resumes it: the checkpoint's settings carry on, an --env.* flag given with --resume wins, a --ppo.* one is refused.
"""

import dataclasses
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import train
from agents import training
from agents.config import PPOConfig, SACConfig
from uav_secure_env import EnvConfig

ROOT = Path(__file__).resolve().parents[1]


def test_help_lists_every_section_with_its_defaults():
    res = subprocess.run([sys.executable, "train.py", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    for flag, default in (("--ppo.learning-rate", "0.0003"), ("--ppo.net-arch", "64 64"), ("--sac.gradient-steps", "1"),
                          ("--env.it-penalty", "10.0"), ("--env.gd-order", "scenario"), ("--seed", "0")):
        options = res.stdout[res.stdout.index("show this help message"):]  # the flags' table, after the docstring
        found = re.search(r"^\W*" + re.escape(flag) + r"(?![\w-])", options, re.M)  # its row, not a mention
        assert found, flag
        tail = options[found.start():]
        assert f"(default: {default})" in tail[:tail.index("(default:") + 40], (flag, default)


def test_nested_flags_set_the_configurations_and_settings_record_them():
    args, given = train.parse(["--ppo.learning-rate", "1e-4", "--ppo.net-arch", "128", "128", "--ppo.no-fused-adam",
                               "--env.energy-penalty", "20", "--env.gd-order", "x", "--env.enforce-budgets"])
    assert args.ppo == PPOConfig(learning_rate=1e-4, net_arch=(128, 128), fused_adam=False)
    assert args.env == EnvConfig(energy_penalty=20.0, gd_order="x", enforce_budgets=True)
    assert given == {"ppo.learning_rate", "ppo.net_arch", "ppo.fused_adam", "env.energy_penalty", "env.gd_order",
                     "env.enforce_budgets"}
    settings = train.run_settings(args)
    assert settings["config"] == dataclasses.asdict(args.ppo) and settings["config"]["learning_rate"] == 1e-4
    assert settings["env_config"]["energy_penalty"] == 20.0 and settings["env_config"]["gd_order"] == "x"
    assert PPOConfig().sb3_kwargs(64)["policy_kwargs"]["net_arch"] == [64, 64]
    assert args.ppo.sb3_kwargs(64)["learning_rate"] == 1e-4
    sac = train.parse_args(["--algo", "sac", "--sac.gradient-steps", "4"])
    assert sac.algo_config() == SACConfig(gradient_steps=4) and train.run_settings(sac)["config"]["gradient_steps"] == 4


@pytest.mark.parametrize("argv, message", [
    (["--sac.tau", "0.5"], r"^--sac\.\*: settings of SAC, but --algo is ppo$"),
    (["--algo", "sac", "--ppo.n-epochs", "3"], r"^--ppo\.\*: settings of PPO, but --algo is sac$"),
])
def test_the_other_algorithms_flags_are_refused(argv, message):
    with pytest.raises(ValueError, match=message):
        train.parse_args(argv)


def test_a_bank_built_by_no_process_is_refused():
    with pytest.raises(ValueError, match=r"^--jax-bank-jobs: must be an integer >= 1 \(or left out: one per core\), "
                                         r"got 0$"):
        train.parse_args(["--jax-bank-jobs", "0"])


@pytest.mark.parametrize("argv, words", [
    (["--ppo.learning-rate", "-1"], ["--ppo.learning-rate: must be > 0, got -1.0"]),
    (["--ppo.gamma", "1.5"], ["--ppo.gamma: must be in (0, 1], got 1.5"]),
    (["--ppo.net-arch"], ["--ppo.net-arch: must be a non-empty list"]),
    (["--env.it-penalty", "-2"], ["--env.it-penalty: must be >= 0"]),
    (["--env.residual-to", "plan"], ["'plan'", "--env.residual-to: must be one of",
                                     "['none', 'tour', 'tour-climb', 'tour-fair', 'tour-search']"]),
    (["--algo", "dqn"], ["invalid choice 'dqn' for argument '--algo'; expected one of ppo, sac"]),
    (["--env.gd-order", "y"], ["'--env.gd-order'; expected one of scenario, x"]),
    (["--n-envs", "zero"], ["error parsing --n-envs:", "(--n-envs takes an integer or None)"]),
    (["--seed"], ["missing value for argument '--seed': it takes an integer"]),
    (["--seed", "--quick"], ["missing value for argument '--seed'"]),
    (["--quick=1"], ["--quick: a switch takes no value (--quick turns it on, --no-quick off)"]),
    (["--quick", "yes"], ["Unrecognized options: yes"]),
])
def test_bad_values_are_one_line_errors_naming_the_flag(argv, words, capsys):
    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    for word in words:
        assert word in err, (word, err)


def test_config_files_in_json_and_yaml_and_flags_given_win(tmp_path):
    data = {"algo": "ppo", "seed": 4, "quick": True, "ppo": {"learning_rate": 5e-4, "net_arch": [32]},
            "env": {"rmin_penalty": 3}}
    path = tmp_path / "run.json"
    path.write_text(json.dumps(data))
    yaml_path = tmp_path / "run.yaml"
    yaml_path.write_text("algo: ppo\nseed: 4\nquick: true\nppo:\n  learning_rate: 5.0e-4\n  net_arch: [32]\n"
                         "env:\n  rmin_penalty: 3\n")
    for file in (path, yaml_path):
        args, given = train.parse(["--config", str(file), "--seed", "7", "--ppo.net-arch", "16", "16"])
        assert (args.seed, args.quick, args.total_timesteps) == (7, True, 20_000)  # --quick's budget (not given)
        assert args.ppo == PPOConfig(learning_rate=5e-4, net_arch=(16, 16)) and args.env == EnvConfig(rmin_penalty=3)
        assert {"seed", "quick", "ppo.learning_rate", "ppo.net_arch", "env.rmin_penalty", "config"} <= given
        assert train.run_settings(args)["config_file"] == str(file)


def test_a_runs_settings_json_as_config_reproduces_its_settings():
    shipped = json.loads((ROOT / "models" / "ppo-general" / "seed0" / "settings.json").read_text())
    args = train.parse_args(["--config", str(ROOT / "models" / "ppo-general" / "seed0" / "settings.json")])
    again = json.loads(json.dumps(train.run_settings(args)))
    defaults = json.loads(json.dumps(train.run_settings(train.parse_args([]))))
    for key, value in shipped.items():
        if key not in training._RECORDED_ONLY and isinstance(value, dict):  # a section: the fields added since the
            assert {k: again[key][k] for k in value} == value, key  # file was written are at their defaults
            assert all(again[key][k] == defaults[key][k] for k in set(again[key]) - set(value)), key
        elif key not in training._RECORDED_ONLY:
            assert again[key] == value, key
    assert again["env_config"]["residual_to"] == "tour-climb" and args.randomize and args.total_timesteps == 4_000_000
    assert args.ppo.anneal_lr and again["env_config"]["distance_penalty"] == 100.0


@pytest.mark.parametrize("text, message", [
    ('{"algo": "ppo", "lerning_rate": 1}', r"unknown settings \['lerning_rate'\]"),
    ('{"ppo": {"lr": 1}}', r"unknown ppo settings \['lr'\]"),
    ('{"env": 3}', "env must be an object of settings, got int"),
    ("[1, 2]", "expected an object of settings, got list"),
    ("{", "not valid JSON"),
    ('{"ppo": {"learning_rate": -1}}', r"ppo.learning_rate: must be > 0"),
])
def test_bad_config_files_are_one_line_errors(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        train.parse_args(["--config", str(path)])
    with pytest.raises(ValueError, match=r"missing.json: cannot read \(No such file"):
        train.parse_args(["--config", str(tmp_path / "missing.json")])


def test_flags_reach_the_model_and_a_resumed_run_keeps_them(small, tmp_path):
    scen = tmp_path / "scenario.json"
    small.save(scen)
    out = tmp_path / "run"
    common = ["--scenario", str(scen), "--n-envs", "16", "--eval-freq", "2560", "--checkpoint-freq", "2560"]
    code = train.main([*common, "--out", str(out), "--total-timesteps", "2560", "--ppo.learning-rate", "1e-4",
                       "--ppo.net-arch", "32", "--ppo.n-epochs", "2", "--env.energy-penalty", "20"])
    assert code == 0
    settings = json.loads((out / "final" / "settings.json").read_text())
    assert settings["config"]["learning_rate"] == 1e-4 and settings["config"]["net_arch"] == [32]
    assert settings["env_config"]["energy_penalty"] == 20.0 and settings["config_file"] is None
    from agents import TrainedAgent

    model = TrainedAgent.load(out / "final", trust_pickle=True).model  # the whole SB3 model, hyperparameters too
    assert model.learning_rate == 1e-4 and model.n_epochs == 2
    assert [m.out_features for m in model.policy.mlp_extractor.policy_net if hasattr(m, "out_features")] == [32]

    latest = out / "checkpoints" / "latest"
    resumed = tmp_path / "resumed"
    code = train.main(["--resume", str(latest), "--out", str(resumed), "--total-timesteps", "5120",
                       "--env.distance-penalty", "30"])
    assert code == 0
    again = json.loads((resumed / "final" / "settings.json").read_text())
    assert again["num_timesteps"] == 5120 and again["config"] == settings["config"]
    assert again["env_config"] == {**settings["env_config"], "distance_penalty": 30.0}
    assert (again["n_envs"], again["eval_freq"]) == (16, 2560)
    with pytest.raises(ValueError, match="keeps its checkpoint's hyperparameters"):
        train.parse_args(["--resume", str(latest), "--ppo.learning-rate", "1"])
