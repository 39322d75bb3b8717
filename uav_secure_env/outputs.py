"""Where a command writes: outputs that are never inputs, folders of one kind, folders written whole.

Every command of the project that writes goes through this module, so that three rules hold for all of them:

1. **An output is not an input.** It is not one of the command's input files or folders, not inside an input
   folder, and not a folder that holds an input (replacing it would delete that input): :func:`check_not_inputs`.
2. **A folder holds one kind of output.** An output folder is new, empty, or already holds the kind the command
   writes; one that holds another kind (:data:`KINDS`: a training run, a set of seeds, an ensemble, an agent, a
   suite, a suite's solver results, a report, a demo, a paper reproduction) or files of no known kind is refused,
   never written into: :func:`folder_kind`, :func:`claim_folder`.
3. **A folder is written whole.** :func:`written_whole` has the command write into a hidden sibling,
   ``.<name>.partial-<pid>``, and swaps it in for the old folder at the end by two renames (the old one goes to
   ``.<name>.old-<pid>`` and is deleted). A command that fails or is killed part-way leaves the earlier folder as it
   was; the next writer deletes the partial folder of a process that is gone and finishes a swap that stopped
   between its renames. While a live process writes a folder, a second writer of it is refused.

A training run is written in place over minutes to hours (its checkpoints are what ``--resume`` reads), so
``train.py`` applies rules 1 and 2 with :func:`claim_folder` and starts a replaced run from an empty folder: a run
folder never holds the files of two runs. The marks of :data:`KINDS` are file names the writers define (``tests``
check that they agree).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

__all__ = ["CONTAINERS", "KINDS", "OutputError", "check_not_inputs", "claim_folder", "check_output_file", "folder_kind",
           "written_whole"]

#: Each kind of output folder and its marks: a folder holds that kind when it holds one of the marks: a name (of a
#: file or folder, a path below it or a glob pattern) or a tuple of names that must all be there. Checked in this
#: order: an agent may keep its run's learning curve beside it, and a training run holds a report's files too.
KINDS: dict[str, tuple[str | tuple[str, ...], ...]] = {
    "ensemble": ("ensemble.json",),
    "agent": ("model.zip",),
    "training run": ("learning_curve.csv", "checkpoints/latest"),
    "set of seeds": ("seeds.json", "seeds.md", "*-seed*.log"),
    "suite": ("suite.json",),
    "suite's solver results": ("index.json",),
    "report": (("metrics.json", "report.md"),),
    "demo": (("plan.json", "score.json"),),
    "paper reproduction": ("paper_numbers.md",),
    "sweeps": (("sweeps.csv", "sweeps.json"),),
}
#: The kind of the folders a kind of output is made of: a set of seeds is its seeds' run folders (and their logs and
#: aggregate), which a claim of it does not count as foreign files.
MEMBERS: dict[str, str] = {"set of seeds": "training run"}
#: The kinds an output folder of a kind may be written inside (``train.py`` writes its report into the run's
#: ``eval/``, ``--seeds`` its runs into the set, the shipped suites hold their BCD results in ``bcd/``); inside any
#: other kind of output, at any depth, it is refused, and an output file inside any kind of output folder.
CONTAINERS: dict[str, tuple[str, ...]] = {
    "report": ("training run", "set of seeds"),
    "training run": ("set of seeds",),
    "ensemble": ("set of seeds",),
    "suite's solver results": ("suite",),
}

_PARTIAL, _OLD = ".partial-", ".old-"


class OutputError(ValueError):
    """An output the command refuses to write (it is an input, or its folder holds something else)."""


def folder_kind(folder: str | os.PathLike) -> str | None:
    """The kind of output ``folder`` holds (a key of :data:`KINDS`), or None (no folder, or no mark in it)."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for kind, marks in KINDS.items():
        if any(all(_there(folder, name) for name in ((mark,) if isinstance(mark, str) else mark)) for mark in marks):
            return kind
    return None


def _there(folder: Path, name: str) -> bool:
    if any(ch in name for ch in "*?["):
        return next(folder.glob(name), None) is not None
    return (folder / name).exists()


def _a(kind: str) -> str:
    return f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}"


def _resolved(path: str | os.PathLike) -> Path:
    return Path(os.path.abspath(os.path.expanduser(path))).resolve()


def check_not_inputs(out: str | os.PathLike, inputs: Mapping[str, str | os.PathLike | None] | None,
                     flag: str = "--out", replace: bool = True) -> None:
    """Rule 1: ``out`` is none of ``inputs`` (a description, such as ``"--scenario"``, to a file or folder path; None:
    not given) and not inside an input folder; with ``replace`` (the folder is to be replaced whole) it holds no input
    either. Raises :class:`OutputError` naming both."""
    target = _resolved(out)
    for what, path in (inputs or {}).items():
        if path is None:
            continue
        source = _resolved(path)
        if target == source:
            raise OutputError(f"{flag} {out}: is also {what}; writing it would overwrite that input")
        if target.is_relative_to(source) and source.is_dir():
            raise OutputError(f"{flag} {out}: is inside {what} ({path}); writing there would overwrite part of "
                              "that input")
        if replace and source.is_relative_to(target):
            raise OutputError(f"{flag} {out}: holds {what} ({path}); replacing the folder would overwrite that "
                              "input")


def _entries(folder: Path) -> list[str]:
    """The names in ``folder``, less the partial and old folders of this module's swaps."""
    return sorted(p.name for p in folder.iterdir() if not _is_swap_name(p.name))


def _is_swap_name(name: str) -> bool:
    return name.startswith(".") and (_PARTIAL in name or _OLD in name)


def claim_folder(folder: str | os.PathLike, kind: str, *, flag: str = "--out",
                 inputs: Mapping[str, str | os.PathLike | None] | None = None, replace: bool = True) -> Path:
    """Rules 1 and 2 for an output folder of ``kind``: ``folder`` is no input, is not inside another kind of output
    (but :data:`CONTAINERS`) and is new, empty or of that kind.

    ``replace``: the folder is to be replaced whole, so it may hold no input and nothing of no known kind; a folder
    written in place (a training run) may also hold the command's own input files (a scenario put beside the run),
    which it does not touch. Returns ``folder`` as a Path; raises :class:`OutputError` (one line naming the flag,
    what is there and what to do) otherwise."""
    if kind not in KINDS:
        raise ValueError(f"claim_folder: kind must be one of {list(KINDS)}, got {kind!r}")
    path = Path(folder)
    check_not_inputs(path, inputs, flag, replace)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {folder}: is a file, not a folder")
    around = _enclosing(path, CONTAINERS.get(kind, ()))
    if around is not None:
        raise OutputError(f"{flag} {folder}: is inside {_a(around[1])} ({around[0]}); {_a(kind)} written there "
                          f"would mix into it (choose another {flag})")
    if path.is_dir():
        found = folder_kind(path)
        if found is not None and found != kind:
            raise OutputError(f"{flag} {folder}: holds {_a(found)}, not {_a(kind)}; writing there would mix the two "
                              f"(choose another {flag})")
        own = set() if replace else {_resolved(p) for p in (inputs or {}).values() if p is not None}
        names = [n for n in _entries(path) if (path / n).resolve() not in own
                 and not (kind in MEMBERS and folder_kind(path / n) == MEMBERS[kind])]
        if found is None and names:
            shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
            raise OutputError(f"{flag} {folder}: holds files that are not {_a(kind)} ({shown}); choose a new or "
                              "empty folder")
    return path


def check_output_file(path: str | os.PathLike, is_same_kind: Callable[[Path], bool], what: str, *,
                      flag: str = "--out", inputs: Mapping[str, str | os.PathLike | None] | None = None) -> Path:
    """Rules 1 and 2 for an output file: no input, not inside a folder of a kind in :data:`KINDS`, and where it exists
    already a file of the same kind (``is_same_kind``; ``what`` names that kind)."""
    path = Path(path)
    check_not_inputs(path, inputs, flag)
    if path.is_dir():
        raise OutputError(f"{flag} {path}: is a folder; give the {what} file to write")
    around = _enclosing(path, ())
    if around is not None:
        raise OutputError(f"{flag} {path}: is inside {_a(around[1])} ({around[0]}); writing there would mix "
                          f"{_a(what)} into it (choose another {flag})")
    if path.exists() and not is_same_kind(path):
        raise OutputError(f"{flag} {path}: exists and is not {_a(what)}; writing would replace it (choose another "
                          f"{flag})")
    return path


def _enclosing(path: Path, allowed: tuple[str, ...]) -> tuple[Path, str] | None:
    """The nearest folder above ``path`` that holds a kind of output not in ``allowed``, and that kind; None if no
    folder above it does. Above an allowed container (a run's ``eval/`` report) the search goes on (the run's own
    set of seeds)."""
    for folder in _resolved(path).parents:
        kind = folder_kind(folder)
        if kind is not None and kind not in allowed:
            return folder, kind
    return None


def _pid_of(name: str) -> int | None:
    try:
        return int(name.rsplit("-", 1)[1])
    except (IndexError, ValueError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _tidy(path: Path, flag: str) -> None:
    """Before a write of ``path``: refuse a live writer; finish a swap that stopped between its renames; delete the
    partial folders of writers that are gone."""
    parent = path.parent
    if not parent.is_dir():
        return
    prefix = f".{path.name}"
    for item in sorted(parent.iterdir()):
        if not item.name.startswith(prefix):
            continue
        rest = item.name[len(prefix):]
        pid = _pid_of(rest) if rest.startswith((_PARTIAL, _OLD)) else None
        if pid is None:
            continue
        if pid != os.getpid() and _alive(pid):
            raise OutputError(f"{flag} {path}: another run (process {pid}) is writing it; wait for it or choose "
                              f"another {flag}")
        if rest.startswith(_OLD) and not path.exists():  # stopped between the renames: the partial is complete
            partial = parent / f"{prefix}{_PARTIAL}{pid}"
            os.replace(partial if partial.is_dir() else item, path)
        if item.exists():
            shutil.rmtree(item, ignore_errors=True)


@contextlib.contextmanager
def written_whole(folder: str | os.PathLike, kind: str, *, flag: str = "--out",
                  inputs: Mapping[str, str | os.PathLike | None] | None = None) -> Iterator[Path]:
    """Rule 3: ``with written_whole(out, "report") as tmp:`` write the folder into ``tmp``; it replaces ``out`` whole
    when the block ends, and is deleted if the block raises (``out`` then stays as it was). Rules 1 and 2 are checked
    first (:func:`claim_folder`)."""
    from .scenario import fsync_dir

    path = claim_folder(folder, kind, flag=flag, inputs=inputs)
    path.parent.mkdir(parents=True, exist_ok=True)
    _tidy(path, flag)
    token = str(os.getpid())
    partial = path.parent / f".{path.name}{_PARTIAL}{token}"
    old = path.parent / f".{path.name}{_OLD}{token}"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir()
    try:
        yield partial
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    fsync_dir(partial)
    if path.exists():
        os.replace(path, old)
    os.replace(partial, path)
    fsync_dir(path.parent)
    shutil.rmtree(old, ignore_errors=True)
