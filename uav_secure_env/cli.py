"""Shared command-line helpers: load inputs, report user mistakes as one line and exit non-zero."""

from __future__ import annotations

import json
import sys
from typing import Any, Callable

from .plan import PlanError
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "run_cli", "print_json"]


def load_scenario(path: str | None) -> Scenario:
    """The scenario in ``path``, or the paper's default when ``path`` is None."""
    return Scenario.paper_default() if path is None else Scenario.load(path)


def print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2)
    sys.stdout.write("\n")


def run_cli(main: Callable[[], int | None]) -> None:
    """Run ``main``; a scenario, plan or input error becomes ``error: ...`` on stderr and exit code 2."""
    try:
        code = main()
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stderr.close()
        raise SystemExit(0) from None
    except (ScenarioError, PlanError, ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    raise SystemExit(code or 0)
