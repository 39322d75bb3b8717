"""``train.py --backend jax`` (issue #23): a run writes the SB3 path's folders, a resumed run continues exactly, the
seeds of ``--seeds`` train in one process. Small runs: the small scenario (16 slots, 2 GDs), a few updates."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("jax")
pytest.importorskip("gymnax")

import train  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True, scope="module")
def _compilation_cache(tmp_path_factory):
    """One compilation of each training step for the module: the runs of one configuration share it."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(tmp_path_factory.mktemp("jax-cache")))
    yield
    jax.config.update("jax_compilation_cache_dir", None)


def _common(small, tmp_path):
    scen = tmp_path / "scenario.json"
    small.save(scen)
    return ["--backend", "jax", "--scenario", str(scen), "--n-envs", "8", "--eval-freq", "256",
            "--checkpoint-freq", "256", "--ppo.rollout-size", "128", "--ppo.batch-size", "64", "--ppo.n-epochs", "2"]


def _weights(folder):
    from agents import TrainedAgent

    return {k: v.numpy().copy() for k, v in TrainedAgent.load(folder).model.policy.state_dict().items()}


def test_a_run_writes_sb3_folders_and_a_resumed_run_continues_exactly(small, tmp_path):
    common = _common(small, tmp_path)
    whole, half = tmp_path / "whole", tmp_path / "half"
    assert train.main([*common, "--out", str(whole), "--total-timesteps", "512", "--ppo.net-arch", "16"]) == 0
    settings = json.loads((whole / "final" / "settings.json").read_text())
    assert settings["backend"] == "jax" and settings["num_timesteps"] == 512 and settings["config"]["net_arch"] == [16]
    assert (whole / "best" / "model.zip").is_file() and (whole / "checkpoints" / "latest" / "jax_state.npz").is_file()
    rows = (whole / "learning_curve.csv").read_text().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [256, 512]  # graded every 256 steps: every 2 updates of 128
    summary = json.loads((whole / "summary.json").read_text())
    assert set(summary["policies"]) == {"best", "final", "bcd"}

    # the same run cut after 256 steps and resumed: the same networks at 512, bit for bit (same machine and build)
    assert train.main([*common, "--out", str(half), "--total-timesteps", "256", "--ppo.net-arch", "16"]) == 0
    assert train.main(["--resume", str(half / "checkpoints" / "latest"), "--total-timesteps", "512"]) == 0
    a, b = _weights(whole / "final"), _weights(half / "final")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_the_jax_backend_refuses_sac_and_ray(tmp_path):
    with pytest.raises(ValueError, match="--backend jax: trains PPO only"):
        train.parse_args(["--backend", "jax", "--algo", "sac"])
    with pytest.raises(ValueError, match="--ray: the JAX backend trains the seeds in one process"):
        train.main(["--backend", "jax", "--seeds", "0", "1", "--ray", "--out", str(tmp_path / "s")])


def test_seeds_train_in_one_process_and_are_aggregated(small, tmp_path):
    out = tmp_path / "seeds"
    code = train.main([*_common(small, tmp_path), "--seeds", "3", "4", "--out", str(out), "--total-timesteps", "256"])
    assert code == 0
    report = json.loads((out / "seeds.json").read_text())
    assert [row["seed"] for row in report["seeds"]] == [3, 4]
    a, b = _weights(out / "ppo-seed3" / "final"), _weights(out / "ppo-seed4" / "final")
    assert not np.array_equal(a["action_net.weight"], b["action_net.weight"])  # two seeds, two policies
    assert json.loads((out / "ppo-seed4" / "final" / "settings.json").read_text())["seed"] == 4


def test_train_py_spreads_the_seeds_before_jax_starts(small, tmp_path):
    """In a process of its own (this one's JAX has started): the seeds go to as many CPU devices as cores share them."""
    cores = len(os.sched_getaffinity(0))
    cmd = [sys.executable, "train.py", *_common(small, tmp_path), "--seeds", "0", "1", "--out", str(tmp_path / "s"),
           "--total-timesteps", "256"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert ("2 seeds over 2 devices (1 on each)" in out.stdout) == (cores >= 2), out.stdout[-2000:]


def test_seeds_spread_over_the_cores_as_many_on_each():
    from agents.jax_run import _devices_for

    assert _devices_for(8, ["a", "b"]) == ["a", "b"] and _devices_for(5, ["a", "b"]) == ["a"]
    assert _devices_for(6, list("abcd")) == list("abc") and _devices_for(1, list("abcd")) == ["a"]
    code = ("import jax; from agents.jax_run import spread_over_cores; spread_over_cores(8); "
            "print(len(jax.devices()))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    cores = len(os.sched_getaffinity(0))
    assert int(out.stdout.split()[-1]) == max(d for d in range(1, min(cores, 8) + 1) if 8 % d == 0)
