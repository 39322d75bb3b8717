"""Shared command-line helpers: load inputs, report user mistakes as one line and exit non-zero."""

from __future__ import annotations

import argparse
import atexit
import json
import signal
import sys
import zipfile
from pathlib import Path
from typing import Any, Callable, NoReturn

from .plan import PlanError
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "run_cli", "print_json", "ArgumentParser", "USER_ERRORS", "path_arg", "seed_arg",
           "check_outputs"]

#: Exceptions that mean "bad input" (a malformed file or argument, a path that is missing, a folder, unreadable):
#: run_cli reports them as one line. Anything else is a bug and keeps its traceback. JSON and UTF-8 decoding
#: errors are ValueErrors; OSError covers FileNotFoundError, IsADirectoryError, NotADirectoryError,
#: PermissionError and FileExistsError.
USER_ERRORS = (ScenarioError, PlanError, ValueError, OSError, zipfile.BadZipFile)


def load_scenario(path: str | None) -> Scenario:
    """The scenario in ``path``, or the paper's default when ``path`` is None."""
    return Scenario.paper_default() if path is None else Scenario.load(path)


def path_arg(text: str) -> str:
    """An argparse ``type`` for path flags: an empty string (an unset shell variable, say) is an error, never
    "not given"."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must be a path, got an empty string")
    return text


def seed_arg(text: str) -> int:
    """An argparse ``type`` for seeds: an integer >= 0 (what ``reset(seed=...)`` accepts)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def check_outputs(outputs: dict[str, str | None], inputs: dict[str, str | None]) -> None:
    """Refuse an output path that is also an input's: ``outputs`` maps each output flag to the path it writes (for
    a folder, also each file it writes there, as ``"--out (report.md)"``), ``inputs`` each input flag to its path;
    None is not given."""
    sources = {Path(p).resolve(): flag for flag, p in inputs.items() if p is not None}
    for out_flag, out in outputs.items():
        if out is not None and Path(out).resolve() in sources:
            raise ValueError(f"{out_flag} {out}: is also {sources[Path(out).resolve()]}; writing it would overwrite "
                             "that input")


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
