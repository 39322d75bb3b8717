"""Shared command-line helpers: load inputs, report user mistakes as one line and exit non-zero."""

from __future__ import annotations

import argparse
import atexit
import json
import os
import signal
import sys
import zipfile
from pathlib import Path
from typing import Any, Callable, NoReturn

from .plan import PlanError
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "run_cli", "print_json", "ArgumentParser", "USER_ERRORS", "path_arg", "seed_arg",
           "positive_int_arg"]

#: Exceptions that mean "bad input" (a malformed file or argument, a path that is missing, a folder, unreadable):
#: run_cli reports them as one line. Anything else is a bug and keeps its traceback. JSON and UTF-8 decoding
#: errors are ValueErrors; OSError covers FileNotFoundError, IsADirectoryError, NotADirectoryError,
#: PermissionError and FileExistsError.
USER_ERRORS = (ScenarioError, PlanError, ValueError, OSError, zipfile.BadZipFile)
#: Set to 1 to keep the traceback of every error (a developer's switch; the one-line messages stay the default).
TRACEBACK_ENV = "UAV_SECURE_ENV_TRACEBACK"
#: The project's own code: a plain ValueError raised anywhere else (inside numpy's, cvxpy's or torch's Python code)
#: is a bug reaching a library, not a message written for the user, and keeps its traceback.
_PROJECT = tuple(str(Path(__file__).resolve().parents[1] / d) for d in ("uav_secure_env", "agents", "solvers",
                                                                        "examples", "scripts", "benchmarks",
                                                                        "evaluate.py", "train.py"))


def _is_user_error(exc: BaseException) -> bool:
    """Whether ``exc`` is bad input (one line) rather than a bug (traceback): every USER_ERRORS type, except a plain
    ValueError (not a subclass such as JSON's or UTF-8's decoding errors) raised outside the project's own code."""
    if os.environ.get(TRACEBACK_ENV) == "1" or not isinstance(exc, USER_ERRORS):
        return False
    if type(exc) is not ValueError:
        return True
    tb = exc.__traceback__
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_code.co_filename.startswith(_PROJECT)


def load_scenario(path: str | None) -> Scenario:
    """The scenario in ``path``, or the paper's default when ``path`` is None."""
    return Scenario.paper_default() if path is None else Scenario.load(path)


def path_arg(text: str) -> str:
    """An argparse ``type`` for path flags: an empty string (an unset shell variable, say) is an error, never
    "not given"."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a path, got an empty string")
    return text


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
    return value


def seed_arg(text: str) -> int:
    """An argparse ``type`` for seeds: an integer >= 0 (what ``reset(seed=...)`` accepts)."""
    return _int_at_least(text, 0)


def positive_int_arg(text: str) -> int:
    """An argparse ``type`` for counts (jobs, iterations, draws): an integer >= 1."""
    return _int_at_least(text, 1)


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

    A plain ValueError raised outside the project's code (in a library's Python code: a bug that reached it) keeps
    its traceback, as does every error with ``UAV_SECURE_ENV_TRACEBACK=1``.

    Ctrl-C (KeyboardInterrupt) ends with ``interrupted`` and exit code 130 instead of a traceback. Once ``main``
    has returned (its outputs written), Ctrl-C is ignored while the interpreter exits, so an interrupt there
    cannot print "Exception ignored in atexit callback" over a finished run.
    """
    try:
        code = main()
    except BrokenPipeError:  # output piped into a pager or `head` that closed early
        sys.stderr.close()
        raise SystemExit(0) from None
    except USER_ERRORS as exc:
        if not _is_user_error(exc):  # a bug (or UAV_SECURE_ENV_TRACEBACK=1): the traceback, exit code 1
            raise
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        raise SystemExit(130) from None
    finally:
        global _exit_guarded
        if not _exit_guarded:  # registered last, so the first of the exit handlers to run
            atexit.register(_ignore_interrupts)
            _exit_guarded = True
    raise SystemExit(code or 0)


_exit_guarded = False


def _ignore_interrupts() -> None:
    """At interpreter exit: Ctrl-C can no longer interrupt the other exit handlers."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: its signals are not ours to change
        pass
