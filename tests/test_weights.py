"""The weights-only agent format (agents.weights): the same actions as the SB3 model, and no code from a folder runs.

The planted payloads are pickles that write a marker file when unpickled, placed where SB3 and VecNormalize unpickle
(``model.zip``'s ``data`` entry, ``vecnormalize.pkl``); grading a folder must never create the marker.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.agent import MODEL_FILE, POLICY_SPEC_FILE, POLICY_WEIGHTS_FILE, AgentError, TrainedAgent, load_model
from agents.ensemble import load_agent
from agents.evaluation import play
from agents.weights import PolicyModel
from uav_secure_env import Scenario

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


class _Payload:
    """Unpickling it writes ``marker`` (what a hostile model.zip would do, with os.system in its place)."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return exec, (f"import pathlib; pathlib.Path({self.marker!r}).write_text('ran')",)


def _plant(folder: Path, marker: Path) -> None:
    """Replace ``lr_schedule`` in model.zip's data and the whole vecnormalize.pkl by the payload."""
    import cloudpickle

    zip_path = folder / MODEL_FILE
    with zipfile.ZipFile(zip_path) as z:
        entries = {name: z.read(name) for name in z.namelist()}
    data = json.loads(entries["data"])
    data["lr_schedule"] = {":type:": "<class 'function'>",
                           ":serialized:": base64.b64encode(cloudpickle.dumps(_Payload(marker))).decode()}
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(zip_path, "w") as z:
        for name, content in entries.items():
            z.writestr(name, content)
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.mark.parametrize("name", ["ppo", "sac", "ppo-general/seed0"])
def test_weights_are_the_models_and_play_bit_for_bit(name):
    """The shipped folder's weights-only policy holds the model.zip's tensors exactly, and plays the same episode."""
    folder = MODELS / name
    agent = TrainedAgent.load(folder)
    assert isinstance(agent.model, PolicyModel)
    trusted = TrainedAgent(load_model(folder, agent.settings["algo"], agent.scenario,
                                      agent.settings.get("env_config", {}).get("residual_to", "none") != "none"),
                           agent.scenario, agent.settings, _norm(folder), folder)
    a, b = agent.model.policy.state_dict(), trusted.model.policy.state_dict()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5,) + agent.model.observation_space.shape).astype(np.float32)
    for o in obs:  # the fast path and SB3's own predict, deterministic and (seeded) stochastic
        assert np.array_equal(agent.predict(o)[0], trusted.predict(o)[0])
        torch.manual_seed(3)
        x = agent.predict(o, deterministic=False)[0]
        torch.manual_seed(3)
        assert np.array_equal(x, trusted.predict(o, deterministic=False)[0])
    scenario = agent.scenario
    p, q = play(agent, scenario).plan, play(trusted, scenario).plan
    assert np.array_equal(p.u, q.u) and np.array_equal(p.p_gd, q.p_gd)


def _norm(folder: Path):
    path = folder / "normalization.json"
    return json.loads(path.read_text()) if path.is_file() else None


def test_a_planted_pickle_is_never_run_by_grading(tmp_path):
    """A copy of models/ppo with payloads in model.zip and vecnormalize.pkl: loading and `python evaluate.py` grade
    it from the weights-only files, and the payload never runs."""
    folder, marker = tmp_path / "agent", tmp_path / "marker"
    shutil.copytree(MODELS / "ppo", folder)
    _plant(folder, marker)
    agent = load_agent(folder)
    assert play(agent, agent.scenario).score.feasible
    proc = subprocess.run([sys.executable, "evaluate.py", str(folder), "--out", str(tmp_path / "eval"),
                           "--figures", "none"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "% of BCD" in proc.stdout
    assert not marker.exists()


def test_a_pickle_only_folder_is_refused_unless_trusted(tmp_path):
    """Without the weights-only files the folder is refused in one line naming the flag; the payload does not run;
    with the explicit trust it is unpickled (the payload runs: that is what the flag trusts)."""
    folder, marker = tmp_path / "agent", tmp_path / "marker"
    shutil.copytree(MODELS / "ppo", folder)
    _plant(folder, marker)
    for name in (POLICY_WEIGHTS_FILE, POLICY_SPEC_FILE):
        (folder / name).unlink()
    with pytest.raises(AgentError, match="--trust-pickle"):
        TrainedAgent.load(folder)
    proc = subprocess.run([sys.executable, "evaluate.py", str(folder), "--out", str(tmp_path / "eval")], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and not marker.exists()
    assert proc.stderr.strip().count("\n") == 0 and "--trust-pickle" in proc.stderr, proc.stderr
    try:  # the planted lr_schedule is None once run: SB3 may or may not accept it
        TrainedAgent.load(folder, trust_pickle=True)
    except AgentError:
        pass
    assert marker.exists()


@pytest.mark.parametrize("edit, match", [
    (lambda s: {**s, "format": "other"}, "format must be"),
    (lambda s: {**s, "activation_fn": "Sigmoid"}, "activation_fn must be one of"),
    (lambda s: {**s, "net_arch": [64, -1]}, "net_arch"),
    (lambda s: {**s, "policy_class": "os.system"}, "policy_class must be"),
    (lambda s: {**s, "optimizer_class": "x"}, "unknown key 'optimizer_class'"),
    (lambda s: {**s, "log_std_init": "1"}, "log_std_init must be a float"),
    (lambda s: {**s, "net_arch": [32, 32]}, "misshapen"),
    (lambda s: {**{k: v for k, v in s.items() if k != "ortho_init"}, "algo": "sac", "policy_class": "SACPolicy"},
     "settings.json says algo"),
])
def test_bad_policy_json_is_one_clear_error(tmp_path, edit, match):
    folder = tmp_path / "agent"
    shutil.copytree(MODELS / "ppo", folder)
    spec = json.loads((folder / POLICY_SPEC_FILE).read_text())
    (folder / POLICY_SPEC_FILE).write_text(json.dumps(edit(spec)))
    with pytest.raises(AgentError, match=match):
        TrainedAgent.load(folder)


def test_damaged_or_foreign_weights_are_refused(tmp_path):
    from safetensors.torch import save

    folder = tmp_path / "agent"
    shutil.copytree(MODELS / "ppo", folder)
    data = (folder / POLICY_WEIGHTS_FILE).read_bytes()
    (folder / POLICY_WEIGHTS_FILE).write_bytes(data[: len(data) // 2])
    with pytest.raises(AgentError, match="cannot read it"):
        TrainedAgent.load(folder)
    good = TrainedAgent.load(MODELS / "ppo").model.policy.state_dict()
    bad = {**good, "log_std": torch.full_like(good["log_std"], float("nan"))}
    (folder / POLICY_WEIGHTS_FILE).write_bytes(save(dict(bad)))
    with pytest.raises(AgentError, match="NaN"):
        TrainedAgent.load(folder)
    del bad["log_std"]
    (folder / POLICY_WEIGHTS_FILE).write_bytes(save({k: v.clone() for k, v in good.items() if k != "log_std"}))
    with pytest.raises(AgentError, match="missing \\['log_std'\\]"):
        TrainedAgent.load(folder)
    (folder / POLICY_WEIGHTS_FILE).write_bytes(pickle.dumps(_Payload(tmp_path / "marker")))  # a pickle in its place
    with pytest.raises(AgentError, match="cannot read it"):
        TrainedAgent.load(folder)
    assert not (tmp_path / "marker").exists()


def test_conversion_cli_needs_the_trust_flag(tmp_path):
    folder = tmp_path / "agent"
    shutil.copytree(MODELS / "ppo", folder)
    for name in (POLICY_WEIGHTS_FILE, POLICY_SPEC_FILE):
        (folder / name).unlink()
    cmd = [sys.executable, "-m", "agents.weights", str(folder)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--trust-pickle" in proc.stderr
    proc = subprocess.run(cmd + ["--trust-pickle"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "RuntimeWarning" not in proc.stderr
    a = TrainedAgent.load(folder).model.policy.state_dict()
    b = TrainedAgent.load(MODELS / "ppo").model.policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert Scenario.load(folder / "scenario.json") == Scenario.load(MODELS / "ppo" / "scenario.json")
