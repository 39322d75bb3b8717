"""Shared command-line helpers: load inputs, report user mistakes as one line and exit non-zero."""

from __future__ import annotations

import argparse
import json
import sys
import zipfile
from typing import Any, Callable, NoReturn

from .plan import PlanError
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "run_cli", "print_json", "ArgumentParser", "USER_ERRORS"]

#: Exceptions that mean "bad input" (a malformed file or argument, a path that is missing, a folder, unreadable):
#: run_cli reports them as one line. Anything else is a bug and keeps its traceback. JSON and UTF-8 decoding
#: errors are ValueErrors; OSError covers FileNotFoundError, IsADirectoryError, NotADirectoryError,
#: PermissionError and FileExistsError.
USER_ERRORS = (ScenarioError, PlanError, ValueError, OSError, zipfile.BadZipFile)


def load_scenario(path: str | None) -> Scenario:
    """The scenario in ``path``, or the paper's default when ``path`` is None."""
    return Scenario.paper_default() if path is None else Scenario.load(path)


def print_json(data: Any) -> None:
    json.dump(data, sys.stdout, indent=2)
    sys.stdout.write("\n")


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line ``error: ...`` (exit code 2), like run_cli's."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        where = f": {exc.filename}" if exc.filename is not None else ""
        what = f"{exc.strerror} (and is not a folder)" if isinstance(exc, FileExistsError) else exc.strerror
        text = f"{what}{where}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def run_cli(main: Callable[[], int | None]) -> None:
    """Run ``main``; a scenario, plan or input error becomes ``error: ...`` on stderr and exit code 2.

    Ctrl-C (KeyboardInterrupt) ends with ``interrupted`` and exit code 130 instead of a traceback.
    """
    try:
        code = main()
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stderr.close()
        raise SystemExit(0) from None
    except USER_ERRORS as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        raise SystemExit(130) from None
    raise SystemExit(code or 0)
