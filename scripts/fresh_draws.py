"""Grade agents on fresh draws of the scenario distribution, each solved by BCD here: a held-out check of one's own.

Run: ``python scripts/fresh_draws.py models/ppo-general models/ppo-general/seed0 [--n 100] [--seed 20261216]
[--wide] [--jobs 2] [--no-cache] [--suite-out DIR] [--out REPORT]``.

The shipped ``test`` suite is one sample of 64 scenarios; this draws ``--n`` more from ``ScenarioRandomizer()``
around the paper's default with a generator seeded ``--seed`` (a stream of its own, not training's ``seed + rank``
streams; a draw that coincides with a ``test`` or ``test-wide`` scenario is redrawn) and grades the agents and the
heuristics (:data:`HEURISTICS`) on them against BCD, in three steps that are the project's own commands.
``--wide`` draws from ``ScenarioRandomizer.wide()`` instead (K from 2 to 8 and the numbers the paper sweeps), stratified
by K as ``test-wide`` is (draw i has the (i mod 7)-th K), for ``models/ppo-wide``: the report then breaks its tables
down by K and by Γ bin. The three steps:

1. draw: write the draws as a suite folder, ``--suite-out`` (default ``runs/fresh-draws/seed<S>-n<N>``), laid out as
   the shipped suites are (``suite.json``, ``scenarios/draw_<i>.json``); ``--draw-only`` stops here and prints the
   two commands that follow;
2. solve: ``python -m solvers suite DIR --out DIR/bcd --jobs J`` (BCD with its default settings on ``--jobs``
   processes, ``solvers.solve_many``; results the solver's cache holds from a previous run of the same ``--seed``
   are reused);
3. grade: ``python evaluate.py AGENT ... tour tour-climb --suite DIR --out REPORT --figures none`` (default REPORT
   ``DIR-report``), which takes BCD's plans from the solver's cache that step 2 filled, and prints and writes the
   grade table of every evaluation (``agents.grade_table``): per policy the feasible plans, the mean, median,
   IQM with its bootstrap 95 % interval and worst ratio to BCD over the feasible ones (the paper's metric), and the
   score (0 for an infeasible plan); this script prints that table last.

``--no-cache`` solves every draw again: steps 2 and 3 use a new, empty solver cache (``UAV_SECURE_ENV_CACHE``, a
temporary folder, deleted at the end), so the user's cache is neither read nor written. The script prints the
commands it runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uav_secure_env import Scenario, ScenarioRandomizer  # noqa: E402
from uav_secure_env.cli import ArgumentParser, path_arg, positive_int_arg, run_cli, seed_arg  # noqa: E402
from uav_secure_env.suites import (Suite, held_out_fingerprints, load_suite, stratified_by_k,  # noqa: E402
                                   write_suite_files)

#: the heuristics graded beside the agents (no solver), on the narrow and on the wide distribution
HEURISTICS = {False: ("tour", "tour-climb"), True: ("tour-search", "tour-fair")}
CACHE_VARIABLE = "UAV_SECURE_ENV_CACHE"


def randomizer_of(wide: bool) -> ScenarioRandomizer:
    """The distribution of the draws: ``ScenarioRandomizer.wide()`` or ``ScenarioRandomizer()``."""
    return ScenarioRandomizer.wide() if wide else ScenarioRandomizer()


def draw(n: int, seed: int, wide: bool = False) -> list[Scenario]:
    """The ``n`` fresh draws of ``--seed``: :func:`randomizer_of` around the paper's default, from one generator
    seeded ``seed``, a draw that coincides with a shipped held-out scenario redrawn; wide draws stratified by K (draw
    i has the (i mod 7)-th K of 2..8)."""
    rng = np.random.default_rng(seed)
    randomizer = dataclasses.replace(randomizer_of(wide), exclude=held_out_fingerprints())
    base = Scenario.paper_default()
    return [stratified_by_k(randomizer, base, i).sample(base, rng) for i in range(n)]


def write_draws(folder: str | os.PathLike, n: int, seed: int, wide: bool = False) -> Suite:
    """Write the draws as a suite folder (``suite.json`` and ``scenarios/draw_<i>.json``, as the shipped suites),
    whole (:func:`uav_secure_env.outputs.written_whole`: an earlier folder of fresh draws there is replaced, its
    ``bcd/`` with it); returns it as loaded by :func:`uav_secure_env.suites.load_suite`."""
    from uav_secure_env.outputs import written_whole

    scenarios = draw(n, seed, wide)
    randomizer = randomizer_of(wide)
    what = "ScenarioRandomizer.wide(), stratified by K," if wide else "ScenarioRandomizer()"
    flag = " --wide" if wide else ""
    with written_whole(folder, "suite", flag="--suite-out") as tmp:
        write_suite_files(tmp, f"fresh-draws{'-wide' if wide else ''}-seed{seed}-n{n}", 1,
                          f"{n} fresh draws of {what} from Scenario.paper_default() "
                          f"(scripts/fresh_draws.py --seed {seed}{flag}); a draw that coincides with a held-out "
                          "scenario is redrawn",
                          [(f"draw_{i:03d}", scenario, {"draw": i, "k": scenario.n_gds} if wide else {"draw": i})
                           for i, scenario in enumerate(scenarios)],
                          {"randomizer": {k: v for k, v in vars(randomizer).items() if k != "exclude"},
                           "seeds": f"np.random.default_rng({seed}), the draws one after the other"})
    return load_suite(Path(folder).resolve())  # a path, never a shipped suite's name


def commands(agents: list[str], folder: str, report: Path, jobs: int, wide: bool = False) -> list[list[str]]:
    """Steps 2 and 3 as command lines."""
    return [["python", "-m", "solvers", "suite", folder, "--out", f"{folder}/bcd", "--jobs", str(jobs)],
            ["python", "evaluate.py", *agents, *HEURISTICS[wide], "--suite", folder, "--out", str(report),
             "--figures", "none"]]


def solved_line(n: int, seed: int, bcd_dir: Path, wall: float, jobs: int) -> str:
    """What step 2 did, from its ``index.json`` and result files: BCD's feasible draws, the median solve time (of
    the solve that made a reused result) and how many were solved in this run."""
    rows = json.loads((bcd_dir / "index.json").read_text())["scenarios"]
    feasible = sum(bool(r["status"] == "ok" and r["feasible"]) for r in rows.values())
    solved = sum(r.get("source") == "solved" for r in rows.values())
    times = []
    for sid, r in rows.items():
        if r["status"] == "ok":
            times.append(float(json.loads((bcd_dir / f"{sid}.json").read_text())["timings"]["total_s"]))
    median = f"{np.median(times):.2f} s" if times else "n/a"
    return (f"{n} fresh draws (seed {seed}); BCD feasible on {feasible}, median solve {median} ({solved} solved in "
            f"this run, the rest from the solver's cache), {wall:.0f} s on {jobs} process(es)")


def main() -> int:
    parser = ArgumentParser(prog="python scripts/fresh_draws.py", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("agents", nargs="*", help="agent or ensemble folders (none with --draw-only)")
    parser.add_argument("--n", type=positive_int_arg, default=100, help="fresh draws (default: 100)")
    parser.add_argument("--seed", type=seed_arg, default=20261216, help="the draws' generator seed (default: 20261216)")
    parser.add_argument("--wide", action="store_true",
                        help="draw from ScenarioRandomizer.wide(), stratified by K (default: ScenarioRandomizer())")
    parser.add_argument("--jobs", type=positive_int_arg, default=2, help="BCD processes (default: 2)")
    parser.add_argument("--no-cache", action="store_true",
                        help="solve every draw again, in a new, empty solver cache (default: reuse BCD results in "
                             "the solver's cache, which a previous run with the same --seed left there)")
    parser.add_argument("--suite-out", type=path_arg, default=None, metavar="DIR",
                        help="the suite folder of the draws (default: runs/fresh-draws/seed<S>-n<N>)")
    parser.add_argument("--out", type=path_arg, default=None, metavar="REPORT",
                        help="evaluate.py's report folder (default: the suite folder's name with -report)")
    parser.add_argument("--draw-only", action="store_true",
                        help="only write the suite folder, and print the commands that solve and grade it")
    args = parser.parse_args()
    if args.n < 2 or args.jobs < 1 or args.seed < 0:
        parser.error("--n must be >= 2, --jobs >= 1 and --seed >= 0")
    if not args.agents and not args.draw_only:
        parser.error("give at least one agent folder (or --draw-only)")
    suite_dir = Path(args.suite_out or f"runs/fresh-draws/{'wide-' if args.wide else ''}seed{args.seed}-n{args.n}")
    folder = str(suite_dir) if "/" in str(suite_dir) else f"./{suite_dir}"  # a folder, never a shipped suite's name
    report = Path(args.out or suite_dir.with_name(suite_dir.name + "-report"))
    if args.agents:
        from agents.report import resolve_policy

        for name in args.agents:  # bad folders fail before the solves
            resolve_policy(name)
    suite = write_draws(suite_dir, args.n, args.seed, args.wide)
    print(f"{args.n} fresh draws (seed {args.seed}) -> suite folder {suite.folder}", flush=True)
    solve_cmd, grade_cmd = commands(args.agents or ["AGENT"], folder, report, args.jobs, args.wide)
    if args.draw_only:
        fresh = (f"  export {CACHE_VARIABLE}=$(mktemp -d)  # --no-cache: one new, empty cache for both\n"
                 if args.no_cache else "")
        print(f"then solve and grade it:\n{fresh}  {shlex.join(solve_cmd)}\n  {shlex.join(grade_cmd)}")
        return 0
    cache = tempfile.mkdtemp(prefix="fresh-draws-cache-") if args.no_cache else None
    previous = os.environ.get(CACHE_VARIABLE)
    if cache:  # steps 2 and 3 (a subprocess, and evaluate.py here) see the new cache
        os.environ[CACHE_VARIABLE] = cache
    try:
        env = f"{CACHE_VARIABLE}={cache} " if cache else ""
        print(f"$ {env}{shlex.join(solve_cmd)}", flush=True)
        start = time.perf_counter()
        code = subprocess.run([sys.executable, "-m", "solvers", "suite", str(suite_dir.resolve()), "--out",
                               str((suite_dir / "bcd").resolve()), "--jobs", str(args.jobs)], cwd=ROOT).returncode
        if code not in (0, 1):  # 1: some draw has no feasible BCD plan, which the report says
            raise ValueError(f"python -m solvers suite {suite_dir}: exit code {code} (its error is above)")
        print(solved_line(args.n, args.seed, suite_dir / "bcd", time.perf_counter() - start, args.jobs), flush=True)
        print(f"$ {env}{shlex.join(grade_cmd)}", flush=True)
        import evaluate

        code = evaluate.report_main(grade_cmd[2:])
        from agents.grade_table import markdown_table

        print("\n" + markdown_table(json.loads((report / "summary.json").read_text())))  # report.md's grade table
        return code
    finally:
        if cache:
            if previous is None:
                os.environ.pop(CACHE_VARIABLE, None)
            else:
                os.environ[CACHE_VARIABLE] = previous
            shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    run_cli(main)
