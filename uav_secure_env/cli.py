"""Shared command-line helpers: load inputs, report user mistakes as one line and exit non-zero."""

from __future__ import annotations

import argparse
import atexit
import contextlib
import dataclasses
import difflib
import importlib
import itertools
import json
import os
import shlex
import signal
import sys
import types
import typing
import zipfile
from pathlib import Path
from typing import Any, Callable, Literal, NoReturn, Sequence

from .plan import PlanError
from .scenario import Scenario, ScenarioError

__all__ = ["load_scenario", "run_cli", "print_json", "ArgumentParser", "USER_ERRORS", "path_arg", "seed_arg",
           "positive_int_arg", "tyro_cli"]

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


def tyro_cli(cls: type, argv: Sequence[str], *, prog: str, default: Any = None,
             description: str | None = None) -> tuple[Any, set[str]]:
    """``tyro.cli(cls, args=argv)`` whose usage errors are one line, ``error: ... (see PROG --help)`` and exit code 2
    as :class:`ArgumentParser`'s, and the field paths ``argv`` names (``seed``, ``ppo.learning_rate``).

    Nothing here reads what tyro prints. A flag that names no field is refused before tyro runs, with the closest
    fields' flags (difflib over the dataclass's fields); a switch given a value (``--quick=1``) too. tyro then
    parses with its console output off, and a value it rejects is described from tyro's parse-error event (tyro's
    experimental hook ``tyro._errors.on_parse_error``): the flag, what it takes, the value, the choices, the field's
    own message (a section's ``ValueError``, its ``name.field`` head replaced by the flag). Where that hook or one
    of its events is missing (another tyro release) the line still comes, naming the command line instead. ``-h``
    and ``--help`` print tyro's help as ever.

    The field paths are read from ``argv``'s flag names (``--name``, ``--name=value``, ``--sec.no-name``, dashes or
    underscores, as tyro reads them): tyro has no public record of which fields the command line set, and comparing
    the result with the defaults would miss a flag given at its default value (which must still win over a
    ``--config`` file or a resumed run's settings).
    """
    argv = list(argv)
    flags = _flag_table(cls)
    try:
        given = _named_paths(argv, flags)
        return _tyro_parse(cls, argv, prog, default, description, flags, given), given
    except _UsageError as exc:
        sys.stderr.write(f"error: {exc} (see {prog} --help)\n")
        raise SystemExit(2) from None


class _UsageError(Exception):
    """A command line tyro_cli refuses: its one line."""


def _flag_table(cls: type, prefix: str = "") -> dict[str, tuple[str, Any]]:
    """Every flag of the dataclass ``cls`` with dashes (``ppo.learning-rate``) -> (field path, annotation); the
    fields of a nested dataclass under its name; a switch also as ``no-name``."""
    hints = typing.get_type_hints(cls)
    table: dict[str, tuple[str, Any]] = {}
    for field in dataclasses.fields(cls):
        path, hint = prefix + field.name, hints[field.name]
        if dataclasses.is_dataclass(hint):
            table.update(_flag_table(hint, path + "."))
            continue
        table[path.replace("_", "-")] = (path, hint)
        if hint is bool:
            table[_negation(path)] = (path, hint)
    return table


def _named_paths(argv: list[str], flags: dict[str, tuple[str, Any]]) -> set[str]:
    """The field paths of ``argv``'s flags. A flag that names no field (listed with the values after it, and the
    closest fields' flags for the first) or a switch given a value is a :class:`_UsageError`."""
    if argv and argv[0].startswith("--tyro-"):  # tyro's completion-script flags: tyro's business
        return set()
    given, unknown, first = set(), [], None
    for token in argv:
        if not token.startswith("--") or token in ("--", "--help"):
            if unknown and unknown[-1] is not None:
                unknown.append(token)  # a value of the unknown flag before it
            continue
        name, has_value, _ = token[2:].partition("=")
        key = name.replace("_", "-")
        if key not in flags:
            unknown.append(token)
            first = first or key
            continue
        if unknown:
            unknown.append(None)  # the unknown flag's values end here
        path, hint = flags[key]
        if hint is bool and has_value:
            raise _UsageError(f"--{key}: a switch takes no value (--{key} turns it on, --{_negation(path)} off)")
        given.add(path)
    if first is not None:
        raise _UsageError(f"Unrecognized options: {', '.join(t for t in unknown if t is not None)}"
                          f"{_did_you_mean(first, flags)}")
    return given


def _negation(path: str) -> str:
    """The flag that turns the switch at ``path`` off: ``env.enforce_budgets`` -> ``env.no-enforce-budgets``."""
    head, dot, leaf = path.rpartition(".")
    return f"{head}{dot}no-{leaf}".replace("_", "-")


def _did_you_mean(key: str, flags: dict[str, tuple[str, Any]]) -> str:
    """``"; did you mean --a or --b?"``: the flags of the same name in any section, else the closest one."""
    leaf = key.rpartition(".")[2]
    close = [f for f in flags if f.rpartition(".")[2] == leaf] or difflib.get_close_matches(key, list(flags), n=1)
    return f"; did you mean {' or '.join('--' + f for f in close[:3])}?" if close else ""


def _tyro_parse(cls: type, argv: list[str], prog: str, default: Any, description: str | None,
                flags: dict[str, tuple[str, Any]], given: set[str]) -> Any:
    """tyro's parse of ``argv``; a rejected command line is a :class:`_UsageError` (see :func:`tyro_cli`)."""
    import tyro

    try:
        hooks = importlib.import_module("tyro._errors")
    except ImportError:
        hooks = None
    on_parse_error = getattr(hooks, "on_parse_error", None)
    lines: list[str] = []

    def rejected(event: Any) -> None:
        lines.append(_describe_rejection(event, argv, flags, given))
        raise _UsageError(lines[-1])

    kwargs = {} if default is None else {"default": default}
    watch = on_parse_error(rejected) if callable(on_parse_error) else contextlib.nullcontext()
    try:
        with watch:
            return tyro.cli(cls, args=argv, prog=prog, description=description,
                            console_outputs=any(t in ("-h", "--help") for t in argv), **kwargs)
    except SystemExit as exc:
        if exc.code in (0, None):  # --help
            raise
        raise _UsageError(lines[-1] if lines else f"cannot read the command line {shlex.join(argv)!r}") from None


def _describe_rejection(event: Any, argv: list[str], flags: dict[str, tuple[str, Any]], given: set[str]) -> str:
    """One line for a tyro parse-error event, from its fields (whichever this tyro release has)."""
    kind = type(event).__name__
    argument = getattr(event, "argument", None)
    names = getattr(getattr(argument, "lowered", None), "name_or_flags", None) or ()
    flag = names[0] if names and str(names[0]).startswith("--") else None
    hint = flags.get(flag[2:].replace("_", "-"), (None, None))[1] if flag else None
    if kind == "UnrecognizedArgs" and getattr(event, "tokens", None):
        return f"Unrecognized options: {', '.join(map(str, event.tokens))}"
    if kind == "InvalidChoice" and flag:
        choices = ", ".join(map(str, getattr(event, "choices", ()) or ()))
        return f"invalid choice {getattr(event, 'value', '?')!r} for argument {flag!r}; expected one of {choices}"
    if kind == "BadValue" and flag and getattr(event, "reason", None) == "fixed":
        return f"argument {flag!r} is fixed and takes no value, got {getattr(event, 'offending_value', '?')!r}"
    if kind == "BadValue" and flag:
        return f"missing value for argument {flag!r}" + (f": it takes {_takes(hint)}" if hint is not None else "")
    if kind == "InstantiationFailure":
        message = str(getattr(event, "message", "") or "")
        if flag:  # tyro's message (its first paragraph), what the flag takes
            text = " ".join(message.split("\n\n")[0].split()).rstrip(".") or \
                f"cannot read {' '.join(_values_of(argv, flag)) or 'its value'}"
            return f"error parsing {flag}: {text}" + (f" ({flag} takes {_takes(hint)})" if hint is not None else "")
        if message.strip():
            return _flag_in_message(" ".join(message.split()), given)
    if kind == "MissingArgs":
        missing = [getattr(getattr(a, "arg", None), "lowered", None) for a in getattr(event, "missing_arguments", [])]
        names = [n.name_or_flags[0] for n in missing if getattr(n, "name_or_flags", None)]
        if names:
            return f"missing {', '.join(names)}"
    return f"cannot read the command line {shlex.join(argv)!r}"


def _values_of(argv: list[str], flag: str) -> list[str]:
    """The values after the last ``flag`` in ``argv`` (``--flag=value`` or the tokens up to the next flag)."""
    values: list[str] = []
    for i, token in enumerate(argv):
        name, eq, value = token.partition("=")
        if name.replace("_", "-") == flag:
            values = [value] if eq else list(itertools.takewhile(lambda t: not t.startswith("--"), argv[i + 1:]))
    return values


def _flag_in_message(message: str, given: set[str]) -> str:
    """A section's message ``name.field: ...`` (``config.residual_to: must be ...``) headed by the flag of that field
    (``--env.residual-to: must be ...``) where one given field path ends with it; else the message."""
    head, colon, rest = message.partition(":")
    leaf = head.rpartition(".")[2]
    if not colon or not leaf.isidentifier():
        return message
    paths = sorted(p for p in given if p.rpartition(".")[2] == leaf)
    exact = [p for p in paths if p == head]
    if exact or len(paths) == 1:
        return f"--{(exact or paths)[0].replace('_', '-')}:{rest}"
    return message


def _takes(hint: Any) -> str:
    """What a flag of annotation ``hint`` takes, in words (``an integer``, ``one of ppo, sac``, ``integers``)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        members = typing.get_args(hint)
        words = [_takes(m) for m in members if m is not type(None)]
        return " or ".join(words) + (" or None" if type(None) in members else "")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Literal:
        return f"one of {', '.join(map(str, args))}"
    if origin in (list, tuple):
        return {int: "integers", float: "numbers"}.get(args[0] if args else None, "values")
    return {bool: "no value", int: "an integer", float: "a number", str: "a string"}.get(hint, "a value")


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
