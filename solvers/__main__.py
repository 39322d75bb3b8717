"""``python -m solvers``: run Algorithm 1 (or a benchmark scheme) on one scenario or on every scenario of a suite.

``solve [--scenario S.json] --out R.json``: one scenario (default: the paper's Table III); writes the
result JSON; exit code 0 when its plan is feasible, 1 otherwise.

Where a result comes from: a scenario of a shipped suite, with these settings, is answered by the BCD result shipped
with the suite (``uav_secure_env/suites/<name>/bcd/``, re-scored here: ``solvers.shipped``); any other by the result
cache (``$UAV_SECURE_ENV_CACHE``, default ``~/.cache/uav-secure-env/bcd``; a result is stored there once solved) or,
failing both, solved now. ``--resolve`` (also spelled ``--no-cache``) solves every scenario now: it reads neither the
shipped results nor the cache, and writes nothing to the cache. ``suite`` says on each scenario's line which it was:
``shipped``, ``cache`` or ``solved``.

``suite NAME|DIR --out DIR [--jobs N] [--ray [ADDRESS]] [--resolve]``: every scenario of a shipped suite or of a
folder (see ``uav_secure_env.suites.load_suite``), serially, on N worker processes or as Ray tasks
(a local Ray instance of N CPUs, all of this machine's without ``--jobs``, or the cluster at ADDRESS; put ``--ray``
after NAME|DIR); the header line says how many solves run at once (on Ray: its CPUs). Writes
``DIR/<id>.json`` per scenario (the result JSON, or for a scenario that could not be solved a record
of status, message, scenario and settings), then ``DIR/index.json`` (the suite, backend, jobs (as
given), workers (solves at once), settings, cache (the folder, or null with ``--resolve``), total wall time and per
id: status, asse, asse_exact, feasible, iterations, wall_s, source (``shipped``, ``cache``, ``solved``, or
``earlier`` for a result kept from DIR), cached (not ``solved``), message). DIR is written whole
(``uav_secure_env.outputs``): the results go into a hidden sibling
folder as each one finishes, which replaces DIR at the end, so a sweep that is stopped part-way leaves
DIR as it was. A failed scenario never stops the others: a worker that dies is replaced and its
scenario solved again alone (see ``solvers.sweep``), and where DIR held a good result of the same
scenario and settings, that result is kept instead of a failure. Exit code 0 when every scenario was
solved to a feasible plan, 1 otherwise. Bad arguments or input: one ``error: ...`` line, exit code 2.
"""

from __future__ import annotations

import os
import signal
import sys


def _interrupted_while_loading(signum, frame):
    """Ctrl-C while numpy, gymnasium and cvxpy load: one line and exit code 130, as run_cli does later, not a
    traceback. The process ends at once (``os._exit``; nothing is written yet): an exception raised here, inside a C
    extension's import, would come out as that import's ImportError and its traceback."""
    sys.stderr.write("\ninterrupted\n")
    sys.stderr.flush()
    os._exit(130)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, _interrupted_while_loading)

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from uav_secure_env.cli import ArgumentParser, load_scenario, path_arg, positive_int_arg, run_cli  # noqa: E402
from uav_secure_env.outputs import check_output_file, written_whole  # noqa: E402
from uav_secure_env.scenario import atomic_write_text, read_json  # noqa: E402
from uav_secure_env.suites import Suite, load_suite  # noqa: E402

from .bcd import SolverSettings  # noqa: E402
from .initial import SCHEMES  # noqa: E402
from .result import SolveResult, cache_key, default_cache_dir, solve  # noqa: E402
from .sweep import Outcome, backend_name, solve_many  # noqa: E402

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # loaded: Ctrl-C is a KeyboardInterrupt again

#: The file of ``suite``'s output folder that is not a scenario's.
INDEX = "index.json"


def _add_settings(p: argparse.ArgumentParser) -> None:
    """The solver-settings flags that ``solve`` and ``suite`` share."""
    p.add_argument("--scheme", choices=SCHEMES, default="proposed", help="proposed (default), fuoj, ujnp or uj2d")
    p.add_argument("--max-iterations", type=positive_int_arg, default=SolverSettings.max_iterations, metavar="M",
                   help=f"outer iterations (default: {SolverSettings.max_iterations})")
    p.add_argument("--epsilon", type=float, default=SolverSettings.epsilon,
                   help=f"relative-gain stopping threshold (default: {SolverSettings.epsilon:g})")
    p.add_argument("--resolve", "--no-cache", dest="no_cache", action="store_true",
                   help="solve every scenario now: read neither the BCD results shipped with the suites nor the "
                        "result cache ($UAV_SECURE_ENV_CACHE, default ~/.cache/uav-secure-env/bcd), and write nothing "
                        "to the cache (without it: a shipped result, else a cached one, else solved and cached)")


def _settings(args: argparse.Namespace) -> SolverSettings:
    return SolverSettings(scheme=args.scheme, max_iterations=args.max_iterations, epsilon=args.epsilon)


def _is_result_file(path: Path) -> bool:
    """Whether ``path`` holds a result JSON (or a suite's failure record): what ``--out`` may replace."""
    try:
        data = read_json(path, "result")
    except ValueError:
        return False
    return isinstance(data, dict) and "cache_key" in data


def solve_main(args: argparse.Namespace) -> int:
    """``solve``: one scenario, one result JSON."""
    check_output_file(args.out, _is_result_file, "result JSON", inputs={"--scenario": args.scenario})
    result = solve(load_scenario(args.scenario), _settings(args), use_cache=not args.no_cache)
    result.save(args.out)
    took = f"{result.timings['total_s']:.1f} s"
    if result.source != "solved":  # the time is that of the solve that made the reused result
        took = f"{result.source} result of a {took} solve (--resolve solves again)"
    print(f"{args.scheme}: ASSE {result.asse:.4f} bps/Hz (exact expected SE {result.asse_exact:.4f}), "
          f"feasible {result.feasible}, {result.iterations} iterations, {took} -> {args.out}")
    return 0 if result.feasible else 1


def _check_output(suite: Suite, out: Path) -> None:
    """Refuse an output folder that is the suite's own, and scenario ids that are no plain file name there."""
    if out.resolve() == suite.folder.resolve():
        raise ValueError(f"--out: {out} is the suite's own folder; the results would mix with its scenarios")
    if (out.parent / "suite.json").is_file() and out.parent.resolve() != suite.folder.resolve():
        raise ValueError(f"--out: {out} is inside another suite's folder ({out.parent}); a suite's folder holds only "
                         f"its own results (as its bcd/)")
    if not suite.entries:
        raise ValueError(f"suite {suite.name}: it has no scenarios")
    for entry in suite.entries:
        if f"{entry.id}.json" == INDEX or entry.id in ("", ".", "..") or Path(entry.id).name != entry.id:
            raise ValueError(f"suite {suite.name}: scenario id {entry.id!r} cannot name a result file in --out")


def _earlier_result(folder: Path, sid: str, key: str) -> SolveResult | None:
    """The good result of scenario ``sid`` in an earlier output ``folder`` of the same inputs (cache key), or None."""
    path = folder / f"{sid}.json"
    if not path.is_file():
        return None
    try:
        result = SolveResult.load(path)
    except (ValueError, KeyError, TypeError):  # a failure record, or a damaged file
        return None
    return result if result.cache_key == key else None


def index_row(outcome: Outcome) -> dict[str, Any]:
    """One scenario's row of ``index.json``; the result fields are None for a scenario that was not solved."""
    result = outcome.get("result") or {}
    return {"status": outcome["status"], "asse": result.get("asse"), "asse_exact": result.get("asse_exact"),
            "feasible": result.get("feasible"), "iterations": result.get("iterations"),
            "wall_s": outcome.get("wall_s"), "source": outcome.get("source"),
            "cached": outcome.get("cached", False),
            "message": outcome.get("message") or None}


def _describe(outcome: Outcome) -> str:
    if outcome["status"] != "ok":
        return f"{outcome['status']}: {outcome['message']}"
    r = outcome["result"]
    source = outcome.get("source", "cache" if outcome.get("cached") else "solved")
    took = f"solved in {outcome['wall_s']:.1f} s" if source == "solved" else source  # shipped, cache, earlier
    kept = f" ({outcome['message']})" if outcome.get("message") else ""  # an earlier result kept
    return (f"ASSE {r['asse']:.4f} bps/Hz, {'feasible' if r['feasible'] else 'INFEASIBLE'}, "
            f"{r['iterations']} iterations, {took}{kept}")


def suite_main(args: argparse.Namespace) -> int:
    """``suite``: solve every scenario of a suite, write one JSON each and the index (see the module docstring)."""
    suite = load_suite(args.suite)
    out = Path(args.out)
    _check_output(suite, out)
    settings = _settings(args)
    entries = {e.id: e for e in suite.entries}
    keys = {sid: cache_key(e.scenario, settings) for sid, e in entries.items()}
    use_ray, address = args.ray is not None, args.ray or None
    backend = backend_name(args.jobs, use_ray, len(entries))
    cache = None if args.no_cache else str(default_cache_dir())
    reuse = ("--resolve: every scenario solved now, nothing cached" if cache is None
             else f"results reused from the shipped suites, then the cache {cache}")
    with written_whole(out, "suite's solver results", inputs=suite.inputs()) as tmp:
        done, used = 0, {}

        def header(workers: int) -> None:  # once the backend is up: the number of solves it runs at once
            used["workers"] = workers
            cpus = " (one per CPU of the Ray instance, at most one per scenario)" if use_ray else ""
            print(f"suite {suite.name} (version {suite.version}): {len(entries)} scenario(s), {args.scheme}, backend "
                  f"{backend}{f' at {address}' if address else ''}, {workers} solve(s) at once{cpus}; {reuse}",
                  flush=True)

        def write(sid: str, outcome: Outcome) -> None:
            nonlocal done
            done += 1
            path = tmp / f"{sid}.json"
            earlier = None if outcome["status"] == "ok" else _earlier_result(out, sid, keys[sid])
            if earlier is not None:  # never replace a good result of the same inputs with a failure
                outcome.update(status="ok", result=earlier.to_dict(), source="earlier", cached=True,
                               message=f"kept the earlier result in {out}: this run's solve failed "
                                       f"({outcome['status']}: {outcome['message']})")
            if outcome["status"] == "ok":
                SolveResult.from_dict(outcome["result"]).save(path)
            else:
                record = {"id": sid, "status": outcome["status"], "message": outcome["message"],
                          "scenario": entries[sid].scenario.to_dict(), "settings": settings.to_dict(),
                          "cache_key": keys[sid]}
                atomic_write_text(path, json.dumps(record, indent=1, allow_nan=False) + "\n")
            print(f"[{done}/{len(entries)}] {sid}: {_describe(outcome)}", flush=True)

        start = time.perf_counter()
        outcomes = solve_many([(sid, e.scenario, settings) for sid, e in entries.items()], jobs=args.jobs,
                              use_ray=use_ray, ray_address=address, use_cache=not args.no_cache, on_done=write,
                              on_start=header)
        wall = time.perf_counter() - start
        rows = {sid: index_row(outcome) for sid, outcome in outcomes.items()}
        index = {"suite": suite.name, "version": suite.version, "backend": backend, "ray_address": address,
                 "jobs": args.jobs, "workers": used.get("workers"), "settings": settings.to_dict(), "cache": cache,
                 "wall_s": wall, "scenarios": rows}
        atomic_write_text(tmp / INDEX, json.dumps(index, indent=1, allow_nan=False) + "\n")
    bad = {sid: "infeasible" if row["status"] == "ok" else row["status"]
           for sid, row in rows.items() if not (row["status"] == "ok" and row["feasible"])}
    why = "; not: " + ", ".join(f"{sid} ({what})" for sid, what in bad.items()) if bad else ""
    print(f"suite {suite.name}: {len(rows) - len(bad)}/{len(rows)} scenario(s) solved feasibly{why}; {wall:.1f} s "
          f"-> {out / INDEX}", flush=True)
    return 1 if bad else 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m solvers", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("solve", help="solve one scenario and write the result JSON")
    p.add_argument("--scenario", type=path_arg, help="scenario JSON (default: the paper's Table III)")
    p.add_argument("--out", type=path_arg, required=True,
                   help="result JSON to write (plan under 'plan', ASSE under 'asse'); not the scenario's file")
    _add_settings(p)
    p.set_defaults(run=solve_main)
    p = sub.add_parser("suite", help="solve every scenario of a suite; write one result JSON each and index.json")
    p.add_argument("suite", metavar="NAME|DIR",
                   help="a shipped suite's name, or a folder (suite.json or scenario JSONs)")
    p.add_argument("--out", type=path_arg, required=True, metavar="DIR", help="output folder (not the suite's own)")
    p.add_argument("--jobs", type=positive_int_arg, default=1, metavar="N",
                   help="worker processes (default: 1, in this process); with --ray: the CPUs of the local Ray "
                        "instance (default: all of this machine's); the header says how many solves run at once")
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the solves as Ray tasks: on a local Ray instance, or on the cluster at ADDRESS")
    _add_settings(p)
    p.set_defaults(run=suite_main)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    run_cli(main)
