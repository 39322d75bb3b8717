"""The line every benchmark prints first: CPU model, cores, load average and library versions."""

from __future__ import annotations

import os
import platform


def describe(*modules) -> str:
    """``machine: <CPU>; <n> logical CPUs (<m> usable); load average ...`` plus the versions of ``modules``."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            model = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    versions = ", ".join(f"{m.__name__} {getattr(m, '__version__', '?')}" for m in modules)
    return (f"machine: {model}; {os.cpu_count()} logical CPUs ({usable} usable); load average {load}\n"
            f"python {platform.python_version()}, {versions}, {platform.system()} {platform.release()}")
