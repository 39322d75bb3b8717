"""The line every benchmark prints first (CPU model, cores, load average and library versions), and the one call
timer the benchmarks share."""

from __future__ import annotations

import os
import platform
import time

from uav_secure_env.provenance import cpu_model, usable_cores


def describe(*modules) -> str:
    """``machine: <CPU>; <n> logical CPUs (<m> usable); load average ...`` plus the versions of ``modules``."""
    model = cpu_model()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    versions = ", ".join(f"{m.__name__} {getattr(m, '__version__', '?')}" for m in modules)
    return (f"machine: {model}; {os.cpu_count()} logical CPUs ({usable_cores()} usable); load average {load}\n"
            f"python {platform.python_version()}, {versions}, {platform.system()} {platform.release()}")


def timed(f, *args) -> tuple:
    """``f(*args)`` and the wall seconds it took (``time.perf_counter``)."""
    start = time.perf_counter()
    out = f(*args)
    return out, time.perf_counter() - start
