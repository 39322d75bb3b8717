"""RLlib (the ``rllib`` extra, ``ray[rllib]``) in a virtual environment of its own, built by this test.

``ray[rllib]`` pins Gymnasium (2.61: ``gymnasium==1.2.2``) below the main venv's, so it cannot share
the ``dev`` venv. Once per pytest run, the ``rllib_venv`` fixture builds a fresh venv the way the
README installs the project (``pip install torch==2.13.0``, then ``pip install -e ".[rllib]"``,
plus pytest and hypothesis for the environment's tests) and deletes it afterwards. Inside it:

* the install kept torch 2.13.0 and took exactly the Gymnasium that ray[rllib] pins;
* ``examples/rllib_ppo.py`` trains PPO for 30 iterations of 512 steps on the tests' small
  scenario with one Ray env runner (so the env creator runs in a Ray worker) and must learn:
  the mean return of the last iterations above the first ones, and a deterministic episode with
  a positive ASSE that beats the first iteration's mean return;
* ``tests/test_env.py`` and ``tests/test_vector_env.py`` pass on that Gymnasium.

The whole module takes about 2 to 3 minutes on 2 cores, the install (about 1 minute with a warm pip
cache) included; ``pip --no-compile`` halves the install (byte-code is then written on first import).

``UAV_SKIP_RLLIB=1`` skips it (offline machines: the install needs the package index).
``UAV_RLLIB_VENV=/some/path`` keeps the venv there and reuses it while pyproject.toml is unchanged
(to iterate locally, or to share it between steps of one CI run); it is never needed in CI.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TORCH = "2.13.0"  # the CPU build the README installs first; the rllib install must keep it
ITERATIONS = 30

pytestmark = pytest.mark.skipif(os.environ.get("UAV_SKIP_RLLIB", "") not in ("", "0"),
                                reason="UAV_SKIP_RLLIB is set: the RLlib venv is not built")


def _has_rllib_extra() -> bool:
    text = (REPO / "pyproject.toml").read_text()
    try:
        import tomllib
    except ImportError:  # Python 3.10
        return re.search(r"^\s*rllib\s*=", text, re.M) is not None
    return "rllib" in tomllib.loads(text).get("project", {}).get("optional-dependencies", {})


def _install_steps() -> list[list[str]]:
    pip = ["-m", "pip", "install", "--no-compile", "--progress-bar", "off", "--disable-pip-version-check"]
    return [pip + [f"torch=={TORCH}"], pip + ["-e", f"{REPO}[rllib]", "pytest", "hypothesis"]]


def _env(venv: Path) -> dict[str, str]:
    """The environment of a process in the RLlib venv: none of the outer venv's or pytest's settings."""
    drop = ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTEST_CURRENT_TEST", "PYTHONDONTWRITEBYTECODE")
    env = {k: v for k, v in os.environ.items() if k not in drop}  # byte-code is written on first import
    env["VIRTUAL_ENV"] = str(venv)
    env["PATH"] = f"{_bin(venv)}{os.pathsep}{env.get('PATH', '')}"
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    return env


def _bin(venv: Path) -> Path:
    return venv / ("Scripts" if os.name == "nt" else "bin")


def _run(cmd: list[str], venv: Path, timeout: float, cwd: Path = REPO) -> subprocess.CompletedProcess:
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=_env(venv), capture_output=True, text=True, timeout=timeout)
    print(f"[{time.perf_counter() - start:6.1f} s] {' '.join(map(str, cmd))}")
    if proc.returncode != 0:
        pytest.fail(f"exit {proc.returncode}: {' '.join(map(str, cmd))}\n--- stdout\n{proc.stdout[-4000:]}\n"
                    f"--- stderr\n{proc.stderr[-4000:]}")
    return proc


@pytest.fixture(scope="session")
def rllib_venv(tmp_path_factory):
    """Path of the venv with torch 2.13.0 and the project's rllib extra; built once per run."""
    if not _has_rllib_extra():
        pytest.fail('pyproject.toml has no "rllib" extra: add rllib = ["ray[rllib]>=2.40"] to '
                    '[project.optional-dependencies]')
    kept = os.environ.get("UAV_RLLIB_VENV")
    venv = Path(kept).resolve() if kept else tmp_path_factory.mktemp("rllib") / "venv"
    stamp = hashlib.sha256((REPO / "pyproject.toml").read_bytes() + repr(_install_steps()).encode()).hexdigest()
    marker = venv / ".uav-secure-env-installed"
    python = _bin(venv) / "python"
    if not (marker.is_file() and marker.read_text() == stamp):
        shutil.rmtree(venv, ignore_errors=True)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
        for step in _install_steps():
            _run([str(python), *step], venv, timeout=1800)
        marker.write_text(stamp)
        print(f"RLlib venv built in {time.perf_counter() - start:.1f} s at {venv}")
    yield venv
    if not kept:
        shutil.rmtree(venv, ignore_errors=True)  # about 2 GB; pytest would keep three runs' worth


_VERSIONS = """
import json, re
from importlib.metadata import requires, version
import gymnasium, torch, uav_secure_env
pins = [r for r in requires("ray") if r.startswith("gymnasium") and "rllib" in r]
print(json.dumps({"gymnasium": gymnasium.__version__, "torch": torch.__version__, "ray": version("ray"),
                  "pin": pins, "package": uav_secure_env.__file__}))
"""


def test_rllib_venv_keeps_torch_and_takes_rllibs_gymnasium_pin(rllib_venv):
    out = json.loads(_run([str(_bin(rllib_venv) / "python"), "-c", _VERSIONS], rllib_venv, 300).stdout)
    print(out)
    assert out["torch"].split("+")[0] == TORCH, "installing ray[rllib] replaced torch"
    pinned = [re.match(r"gymnasium\s*==\s*([\w.]+)", p) for p in out["pin"]]
    assert pinned and all(pinned), f"ray[rllib] no longer pins gymnasium exactly: {out['pin']}"
    assert out["gymnasium"] == pinned[0].group(1)
    assert Path(out["package"]).resolve().is_relative_to(REPO), "uav_secure_env is not this checkout"


_ITER = re.compile(r"^iter\s+(\d+)\s+episode_return_mean\s+(\S+)\s+env_steps_sampled\s+(\d+)\s+total\s+(\d+)", re.M)
_EVAL = re.compile(r"^deterministic episode: return (\S+)\s+ASSE (\S+) bit/s/Hz\s+penalties (\S+)\s+slots (\d+)", re.M)


def test_rllib_ppo_example_learns_on_the_small_scenario(rllib_venv, small, tmp_path):
    path = tmp_path / "small.json"
    small.save(path)
    cmd = [str(_bin(rllib_venv) / "python"), str(REPO / "examples" / "rllib_ppo.py"), "--scenario", str(path),
           "--iterations", str(ITERATIONS), "--num-env-runners", "1", "--grade-on", "scenario", "val",
           "--save-agent", str(tmp_path / "agent")]
    out = _run(cmd, rllib_venv, timeout=900, cwd=tmp_path).stdout
    print(out)
    rows = [(int(i), float(r), int(s), int(t)) for i, r, s, t in _ITER.findall(out)]
    assert [row[0] for row in rows] == list(range(1, ITERATIONS + 1))
    returns = [row[1] for row in rows]
    assert all(math.isfinite(r) and r != 0.0 for r in returns), returns
    assert all(row[2] > 0 for row in rows) and [row[3] for row in rows] == sorted({row[3] for row in rows})
    # seen: about -33 in the first iterations, -15 to -11 in the last (15,360 steps in all)
    first, last = sum(returns[:3]) / 3, sum(returns[-3:]) / 3
    assert last > first + 5.0, f"no learning visible: first iterations {returns[:3]}, last {returns[-3:]}"

    match = _EVAL.search(out)
    assert match, out
    ret, asse, penalties, slots = float(match[1]), float(match[2]), float(match[3]), int(match[4])
    assert slots == small.n_slots
    assert math.isfinite(ret) and math.isfinite(asse) and asse > 0.0 and penalties >= 0.0
    assert ret == pytest.approx(asse - penalties, abs=1e-3)  # the return is the ASSE less the penalties
    assert ret > returns[0], f"the trained policy's deterministic return {ret} is not above the first iteration's"
    # the benchmark's grade on the training scenario (val has another K), and a saved folder that acts as the module
    assert "grade: rllib-ppo on one scenario: feasible " in out and "grade on val: skipped" in out, out
    assert "saved the agent to " in out and (tmp_path / "agent" / "policy.safetensors").is_file()


def test_environment_tests_pass_on_rllibs_gymnasium(rllib_venv, tmp_path):
    """The package's own environment tests, run by the RLlib venv's interpreter and Gymnasium."""
    cmd = [str(_bin(rllib_venv) / "python"), "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
           f"--basetemp={tmp_path / 'inner'}", "tests/test_env.py", "tests/test_vector_env.py"]
    out = _run(cmd, rllib_venv, timeout=900).stdout
    print(out[-2000:])
    assert re.search(r"\d+ passed", out) and " failed" not in out
