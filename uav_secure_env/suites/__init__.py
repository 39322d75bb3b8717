"""Named, versioned sets of scenarios (suites), shipped with the package.

A suite is a folder holding ``suite.json`` (``name``, ``version``, ``description`` and the list of
``scenarios``, each ``{"id": ..., "file": "scenarios/<id>.json"}``) and the scenario JSONs. The
BCD result of every scenario is shipped beside them under ``bcd/<id>.json`` (a
:class:`solvers.SolveResult` JSON, or a failure record), so that evaluating on a suite does not
re-solve. :func:`load_suite` also accepts any folder of scenario JSONs (an ad-hoc suite: every
``*.json`` in it, named by file stem, version ``None``).

Shipped suites (``scripts/make_suites.py`` writes them, ``python -m solvers suite NAME`` solves them):

* ``paper``: the default scenario (Table III) and the paper's sensitivity cases that it quotes an
  ASSE for (U's vertical budget 25 W, U's horizontal budget 145 W, Gamma -115 and -95 dB), each
  with the paper's number.
* ``test``: held-out draws of ``ScenarioRandomizer()`` from ``Scenario.paper_default()``.
  No training run may use them.
* ``val``: draws for the periodic evaluation during training (model selection), disjoint from ``test``.
* ``test-wide`` and ``val-wide``: the same roles for the wide distribution (``ScenarioRandomizer.wide()``: K from 2
  to 8 and the paper's swept parameters, issue #24), stratified by K (draw i has the (i mod 7)-th K, 2 to 8).

Held-out draws. Draw i of a randomized suite comes from the generator
``np.random.default_rng(np.random.SeedSequence(SUITE_ENTROPY, spawn_key=(stream, i)))`` with the
suite's own ``stream`` (:data:`SUITE_STREAMS`). An environment's randomizer draws from the
generator Gymnasium seeds with ``reset(seed=s)``, ``SeedSequence(s)`` with an empty spawn key: a
different stream for every integer seed, so training draws and suite draws never share a
generator. A randomizer with a range of K (``n_gds_range``) is stratified: draw i has the (i mod m)-th of its m
values of K. :func:`held_out_fingerprints` gives the fingerprints of the ``test`` and ``test-wide`` scenarios, with
which a training loop can refuse a coincident draw (and a test checks that the first training
seeds give none).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..randomizer import ScenarioRandomizer, fingerprint
from ..scenario import Scenario, ScenarioError, read_json

__all__ = ["SHIPPED_PREFIX", "SUITES_DIR", "SUITE_ENTROPY", "SUITE_STREAMS", "Suite", "SuiteEntry", "available_suites",
           "load_suite", "shipped_suite", "write_suite_files", "draw_suite_scenarios", "fingerprint",
           "held_out_fingerprints", "suite_randomizer", "stratified_by_k", "HELD_OUT_SUITES", "WIDE_SUITES"]

#: Where the shipped suites live (one folder each).
SUITES_DIR = Path(__file__).resolve().parent
#: The entropy of every randomized suite's seed sequences (a fixed 128-bit number drawn once).
SUITE_ENTROPY = 0x5EC0_DA7A_0C0D_E5E7_2026_1216_4A7E_11A5
#: Each randomized suite's stream (the first spawn-key word).
SUITE_STREAMS = {"test": 1, "val": 2, "val-wide": 3, "test-wide": 4}
#: The randomized suites drawn from the wide distribution (:meth:`ScenarioRandomizer.wide`), the others from
#: ``ScenarioRandomizer()``.
WIDE_SUITES = ("val-wide", "test-wide")
#: The held-out suites: no training run may draw one of their scenarios.
HELD_OUT_SUITES = ("test", "test-wide")


@dataclass(frozen=True)
class SuiteEntry:
    """One scenario of a suite: its id (unique in the suite), the scenario and the file it came from."""

    id: str
    scenario: Scenario
    path: Path


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of scenarios (see the module docstring)."""

    name: str
    version: int | None
    description: str
    folder: Path
    entries: tuple[SuiteEntry, ...]

    @property
    def scenarios(self) -> dict[str, Scenario]:
        return {e.id: e.scenario for e in self.entries}

    def inputs(self) -> dict[str, Path]:
        """What the suite is read from, for :func:`~uav_secure_env.outputs.check_not_inputs`: its index (or, for a
        folder of scenario JSONs, the folder), each folder that holds scenario files and each scenario file."""
        index = self.folder / "suite.json"
        inputs = {f"suite {self.name}'s index": index} if index.is_file() else {f"suite {self.name}": self.folder}
        folders = {e.path.parent for e in self.entries}
        inputs.update({f"the scenario folder {p} of suite {self.name}": p for p in sorted(folders)})
        inputs.update({f"scenario {e.id} of suite {self.name}": e.path for e in self.entries})
        return inputs

    def bcd_result_path(self, scenario_id: str) -> Path:
        """Where the shipped BCD result of ``scenario_id`` lives (it may not exist for an ad-hoc suite)."""
        return self.folder / "bcd" / f"{scenario_id}.json"


def available_suites() -> list[str]:
    """Names of the shipped suites."""
    return sorted(p.parent.name for p in SUITES_DIR.glob("*/suite.json"))


#: ``--suite shipped:test`` is the shipped suite even where a folder ``./test`` exists.
SHIPPED_PREFIX = "shipped:"


def load_suite(name_or_dir: str | Path) -> Suite:
    """A shipped suite by name (or as ``shipped:NAME``), a suite folder (with ``suite.json``) or a folder of scenario
    JSONs.

    A path stays a path: text with a ``/`` (``./test``, ``runs/suite``) is always a folder. A bare name that is both a
    shipped suite and a folder here is an error that says how to write each, as a policy name is. Raises ValueError
    (one line naming what is wrong) for an unknown name, an empty folder or a scenario that does not validate.
    """
    text = str(name_or_dir)
    if text.startswith(SHIPPED_PREFIX):
        return shipped_suite(text[len(SHIPPED_PREFIX):])
    folder = Path(text)
    shipped = "/" not in text and (SUITES_DIR / text / "suite.json").is_file()
    if shipped and folder.exists():
        raise ValueError(f"suite {text!r}: names both the shipped suite {text} and the folder ./{text}; write "
                         f"./{text} for the folder or {SHIPPED_PREFIX}{text} for the shipped suite")
    if shipped:
        return shipped_suite(text)
    if not folder.is_dir():
        raise ValueError(f"suite: {text!r} is neither a shipped suite ({', '.join(available_suites())}) "
                         f"nor a folder")
    return _read_suite(folder)


def shipped_suite(name: str) -> Suite:
    """The shipped suite ``name`` (whatever folders the working directory holds)."""
    if name not in available_suites():
        raise ValueError(f"suite: {name!r} is not a shipped suite ({', '.join(available_suites())})")
    return _read_suite(SUITES_DIR / name)


def _read_suite(folder: Path) -> Suite:
    """The suite in ``folder``: its ``suite.json``, else every scenario JSON in it."""
    index = folder / "suite.json"
    if index.is_file():
        meta = read_json(index, "suite index")
        try:
            items = [(str(item["id"]), folder / item["file"]) for item in meta["scenarios"]]
            name, version, description = str(meta["name"]), meta.get("version"), str(meta.get("description", ""))
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"suite {index}: not a valid suite index ({type(exc).__name__}: {exc})") from None
    else:
        files = sorted(folder.glob("*.json"))
        if not files:
            raise ValueError(f"suite: folder {folder} has neither a suite.json nor scenario JSONs")
        items = [(p.stem, p) for p in files]
        name, version, description = folder.name, None, f"every scenario JSON in {folder}"
    ids = [i for i, _ in items]
    if len(set(ids)) != len(ids):
        raise ValueError(f"suite {name}: scenario ids must be unique, got {ids}")
    entries = []
    for sid, path in items:
        try:
            entries.append(SuiteEntry(sid, Scenario.load(path), path))
        except (OSError, ScenarioError) as exc:
            raise ValueError(f"suite {name}, scenario {sid} ({path}): {exc}") from None
    return Suite(name=name, version=version, description=description, folder=folder, entries=tuple(entries))


def write_suite_files(folder: Path, name: str, version: int, description: str,
                      entries: list[tuple[str, Scenario, dict]], extra: dict | None = None) -> None:
    """Write a suite folder as :func:`load_suite` reads it: ``scenarios/<id>.json`` per ``(id, scenario, info)`` of
    ``entries`` and ``suite.json`` (``name``, ``version``, ``description``, ``extra``'s keys, then the scenarios with
    their ``info``), each file atomically. ``folder`` must exist; files already there are left to the caller."""
    from ..scenario import atomic_write_text

    (folder / "scenarios").mkdir(exist_ok=True)
    index = []
    for sid, scenario, info in entries:
        scenario.save(folder / "scenarios" / f"{sid}.json")
        index.append({"id": sid, "file": f"scenarios/{sid}.json", **info})
    meta = {"name": name, "version": version, "description": description, **(extra or {}), "scenarios": index}
    atomic_write_text(folder / "suite.json", json.dumps(meta, indent=1) + "\n")


def draw_suite_scenarios(name: str, n: int, randomizer: ScenarioRandomizer | None = None,
                         base: Scenario | None = None) -> list[Scenario]:
    """The first ``n`` draws of randomized suite ``name`` (see "Held-out draws" in the module docstring)."""
    if name not in SUITE_STREAMS:
        raise ValueError(f"suite: {name!r} is not a randomized suite ({', '.join(SUITE_STREAMS)})")
    randomizer = randomizer or suite_randomizer(name)
    base = base or Scenario.paper_default()
    return [stratified_by_k(randomizer, base, i).sample(
        base, np.random.default_rng(np.random.SeedSequence(SUITE_ENTROPY, spawn_key=(SUITE_STREAMS[name], i))))
        for i in range(n)]


def stratified_by_k(randomizer: ScenarioRandomizer, base: Scenario, i: int) -> ScenarioRandomizer:
    """The distribution of draw ``i`` of a suite stratified by K: ``randomizer`` with its K fixed to the (i mod m)-th
    of the m it can draw (``randomizer`` itself where it draws one K)."""
    ks = randomizer.n_gds_of(base)
    k = ks[i % len(ks)]
    return randomizer if len(ks) == 1 else dataclasses.replace(randomizer, n_gds_range=(k, k))


def suite_randomizer(name: str) -> ScenarioRandomizer:
    """The distribution randomized suite ``name`` is drawn from: ``ScenarioRandomizer.wide()`` for
    :data:`WIDE_SUITES`, else ``ScenarioRandomizer()``."""
    return ScenarioRandomizer.wide() if name in WIDE_SUITES else ScenarioRandomizer()


@lru_cache(maxsize=1)
def held_out_fingerprints() -> frozenset[str]:
    """Fingerprints of the shipped held-out suites' scenarios (:data:`HELD_OUT_SUITES`; those not shipped add none)."""
    return frozenset(fingerprint(e.scenario) for name in HELD_OUT_SUITES if (SUITES_DIR / name / "suite.json").is_file()
                     for e in shipped_suite(name).entries)
