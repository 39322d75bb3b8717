"""Solve jobs for tests of ``solvers.sweep``'s process pool, in a module of their own so that a spawned worker
unpickling one imports nothing heavy."""

import math
import os


def die_on_the_third(scenario, settings, use_cache, cache_dir):
    """A job that kills its own worker on the third scenario (Gamma = -103 dB: a solve that runs out of memory, say)
    and, without solving, reports the others as solved."""
    if abs(10 * math.log10(scenario.gamma_w) + 103.0) < 1e-9:
        os._exit(9)
    return {"status": "ok", "result": {}, "wall_s": 0.0, "cached": False}
