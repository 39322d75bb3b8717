"""Where a result was made: date, code commit, library versions and machine (for report and benchmark headers).

Floats through torch, BLAS or a solver differ in their last digits between CPUs and builds, so a
report says which it came from; bit-exact reproduction is a same-machine, same-build promise only.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["cpu_model", "code_commit", "library_versions", "provenance"]

#: the distributions whose versions a report records
LIBRARIES = ("uav-secure-env", "numpy", "torch", "stable-baselines3", "gymnasium", "cvxpy", "clarabel")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else what ``platform`` says)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            return next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity where the OS tells it, else the machine's count)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def code_commit(root: str | os.PathLike | None = None) -> str:
    """The git commit of the code (with ``+dirty`` for uncommitted changes), or ``unknown`` outside a checkout."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    try:
        run = lambda *cmd: subprocess.run(["git", *cmd], cwd=root, capture_output=True, text=True,  # noqa: E731
                                          timeout=10, check=True).stdout.strip()
        commit = run("rev-parse", "--short=12", "HEAD")
        return commit + ("+dirty" if run("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def library_versions() -> dict[str, str]:
    """Installed versions of :data:`LIBRARIES` (``not installed`` for a missing one) and of Python."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def provenance() -> dict[str, Any]:
    """Date (UTC), commit, versions and machine, as a JSON-ready dict."""
    return {"date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "commit": code_commit(), "versions": library_versions(),
            "machine": {"cpu": cpu_model(), "logical_cpus": os.cpu_count(),
                        "system": f"{platform.system()} {platform.release()}"}}
