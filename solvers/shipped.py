"""The BCD results shipped with the suites (``uav_secure_env/suites/<name>/bcd/<id>.json``), found by cache key.

``python -m solvers suite NAME --out uav_secure_env/suites/NAME/bcd`` writes them: a
:class:`~solvers.result.SolveResult` JSON per solved scenario, a failure record (``status``,
``message``, ``scenario``, ``settings``, ``cache_key``) per scenario the solver refused. A file whose
recorded cache key is not the one this solver revision computes (an older revision's) answers
nothing, and so does one that cannot be read; :func:`shipped_index` reports both on stderr.
:func:`shipped_result` answers a ``(scenario, settings)`` pair from them when the cache key
matches (same scenario, same settings, same ``SOLVER_REVISION``), so evaluating on a suite does not
re-solve.

A shipped plan is re-scored before it is trusted: its ASSE must come back to :data:`RESCORE_REL`
(it was recorded on another machine, whose numpy may round exp and log differently in the last
bit) and it must be feasible; a result that fails either check is ignored (the caller solves).
"""

from __future__ import annotations

import json
import logging
from functools import lru_cache
from pathlib import Path

from uav_secure_env import Scenario, score_plan
from uav_secure_env.suites import SUITES_DIR

from .bcd import SolverError, SolverSettings
from .result import SolveResult, cache_key

__all__ = ["RESCORE_REL", "shipped_result", "shipped_index", "rescore_matches"]

_log = logging.getLogger(__name__)

#: Relative tolerance of a shipped result's re-scored ASSE against the recorded one (across machines).
RESCORE_REL = 1e-9


@lru_cache(maxsize=4)
def shipped_index(root: Path = SUITES_DIR) -> dict[str, Path]:
    """Every shipped result file under ``root`` (``<suite>/bcd/*.json``) by its cache key.

    A file that cannot be read (damaged, not a result, settings this revision does not know) answers nothing and is
    reported in one line naming it and why on this module's logger; results recorded under other cache keys (by
    another solver revision) answer nothing either and are reported in one line for all of them.
    """
    index: dict[str, Path] = {}
    stale: list[Path] = []
    for path in sorted(root.glob("*/bcd/*.json")):
        if path.name == "index.json":
            continue
        try:
            data = json.loads(path.read_text())
            scenario = Scenario.from_dict(data["scenario"], source=path)
            settings = {**data["settings"], "solvers": tuple(data["settings"]["solvers"]),
                        "starts": tuple(data["settings"]["starts"])}
            key = cache_key(scenario, SolverSettings(**settings))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            _log.warning("shipped result %s: cannot be read (%s); it answers nothing", path,
                         f"no key {exc}" if isinstance(exc, KeyError) else f"{type(exc).__name__}: {exc}")
            continue
        if data.get("cache_key") == key:  # recorded by this solver revision
            index[key] = path
        else:
            stale.append(path)
    if stale:
        _log.warning("%d shipped results (the first: %s) were recorded under other cache keys (another solver "
                     "revision); they answer nothing until re-solved with `python -m solvers suite NAME --out "
                     "uav_secure_env/suites/NAME/bcd`", len(stale), stale[0])
    return index


def rescore_matches(result: SolveResult) -> bool:
    """Whether ``result``'s plan re-scores, here, to its recorded ASSE (to RESCORE_REL) and is feasible."""
    score = score_plan(result.scenario, result.plan)
    return bool(score.feasible == result.feasible
                and abs(score.asse - result.asse) <= RESCORE_REL * max(1.0, abs(result.asse)))


def shipped_result(scenario: Scenario, settings: SolverSettings | None = None) -> SolveResult | None:
    """The shipped result of ``(scenario, settings)``, or None when there is none (or it does not re-score).

    Raises :class:`~solvers.bcd.SolverError` with the recorded message when the shipped record says the
    solver refused this scenario.
    """
    settings = settings or SolverSettings()
    path = shipped_index().get(cache_key(scenario, settings))
    if path is None:
        return None
    data = json.loads(path.read_text())
    if data.get("status", "ok") != "ok" and "plan" not in data:
        raise SolverError(f"{data.get('message', 'the solver failed')} (shipped result {path.name})")
    result = SolveResult.from_dict(data)
    return result if rescore_matches(result) else None
