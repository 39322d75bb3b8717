"""The leaderboard: every shipped agent and baseline on the held-out ``test`` suite, in one generated table.

    python -m agents.leaderboard                          # re-grade every shipped agent and baseline, rewrite both
    python -m agents.leaderboard add runs/mine/best       # add (or re-grade) one entry: a folder or a named policy
    python -m agents.leaderboard add --policy my_module:make_policy --name mine --training "1M steps, CleanRL"

writes ``docs/leaderboard.json`` (the entries, each with its summary) and ``docs/leaderboard.md`` (the table made
from it). An entry is graded exactly as ``evaluate.py --suite test`` grades (the same report writer, one
deterministic episode per scenario against its shipped BCD result): feasible plans, mean, IQM with its 95 %
bootstrap interval over the scenarios, and worst % of BCD over the feasible plans (a grade only for a feasible plan),
the median decision time per scenario (planning and every ``predict`` of the episode; BCD's is the time of the solve
that made its shipped plan), and the training cost (environment steps; the wall time its training report gives,
on the machine that trained it). ``add`` grades only the new entry and keeps the others as they are (the suite's
version must match). Agent folders are read weights-only (``agents.weights``), so an entry's files never run code.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path
from typing import Any

from agents.grade_table import markdown_table
from uav_secure_env.cli import ArgumentParser, path_arg
from uav_secure_env.scenario import atomic_write_text

__all__ = ["LEADERBOARD_JSON", "LEADERBOARD_MD", "board_baselines", "grade_entries", "render", "main"]

ROOT = Path(__file__).resolve().parents[1]
LEADERBOARD_JSON = ROOT / "docs" / "leaderboard.json"
LEADERBOARD_MD = ROOT / "docs" / "leaderboard.md"


def board_baselines() -> list[str]:
    """The baselines on the board beside the agents: BCD (the reference: 100 % by definition, shown for its time) and
    every registered baseline that plans without a solver (``uav_secure_env.baselines``; the solver's benchmarks
    have no shipped results on ``test``)."""
    from uav_secure_env import baselines

    return ["bcd"] + [n for n in baselines.names() if not baselines.get(n).solver]
SUITE = "test"


def _training_cost(folder: Path | None, settings: dict | None) -> dict[str, Any]:
    """Steps and wall time of an agent folder (an ensemble: its members together), from its settings and reports."""
    if folder is None:
        return {"steps": None, "wall_s": None, "text": "none (no training)"}
    reports = sorted(folder.glob("training_report.md")) + sorted(folder.glob("*/training_report.md"))
    wall = 0.0
    for report in reports:
        m = re.search(r"(\d+(?:\.\d+)?) (min|s) of training", report.read_text(encoding="utf-8"))
        if m:
            wall += float(m[1]) * (60 if m[2] == "min" else 1)
    steps = (settings or {}).get("num_timesteps")
    text = (f"{steps:,} steps" if isinstance(steps, int) else "steps unknown") + (
        f", {wall / 60:.1f} min" if wall else "")
    return {"steps": steps if isinstance(steps, int) else None, "wall_s": wall or None, "text": text}


def grade_entries(specs, training: dict[str, dict], out: Path | None = None) -> dict[str, dict]:
    """Grade policy specs on the test suite; each entry's summary, decision time and training cost."""
    import tempfile

    from uav_secure_env.suites import load_suite

    from .report import summarize_policies, write_report

    suite = load_suite(SUITE)
    with tempfile.TemporaryDirectory() as tmp:
        metrics = write_report(out or Path(tmp) / "report", suite.scenarios, specs, figures=False,
                               inputs=suite.inputs())
    summary = summarize_policies(metrics)
    entries = {}
    for spec in specs:
        times = [d["policies"][spec.name]["decision_s"] for d in metrics.values()
                 if d["policies"][spec.name]["status"] == "ok"]
        entries[spec.name] = {"summary": summary[spec.name], "description": spec.description.replace(f"{ROOT}/", ""),
                              "decision_s_median": statistics.median(times) if times else None,
                              "training": training[spec.name], "suite": suite.name, "suite_version": suite.version}
    return entries


def _specs(names: list[str], references: list[str], trust_pickle: bool = False, label: str | None = None):
    import dataclasses

    from uav_secure_env.benchmark import reference_spec

    from .report import distinct_names, resolve_policy

    specs = [resolve_policy(name, trust_pickle) for name in names]
    if label:
        specs = [dataclasses.replace(spec, name=label) for spec in specs]
    specs = distinct_names(specs + [reference_spec(ref, label) for ref in references])
    return specs, {spec.name: _training_cost(spec.folder, spec.settings) for spec in specs}


def render(board: dict[str, Any]) -> str:
    """The Markdown page of a leaderboard JSON: the grade table (:mod:`agents.grade_table`, more feasible plans
    first, then the higher score) with each entry's decision time, training cost and description."""
    entries = board["entries"]
    rows = {name: e["summary"] for name, e in entries.items()}
    extra = {"decision time (s)": {n: "n/a" if e["decision_s_median"] is None else f"{e['decision_s_median']:.3g}"
                                   for n, e in entries.items()},
             "training": {n: e["training"]["text"] for n, e in entries.items()},
             "what it is": {n: e["description"].replace("|", "/") for n, e in entries.items()}}
    lines = ["# Leaderboard: the held-out `test` suite", "",
             f"Generated by `python -m agents.leaderboard` from `leaderboard.json` (suite `{board['suite']}` version "
             f"{board['suite_version']}, {board['scenarios']} scenarios; do not edit by hand). One deterministic "
             "episode per scenario, graded by `score_plan` against the scenario's shipped BCD plan; a % of BCD only "
             "for a feasible plan (mean, median, IQM with its 95 % percentile-bootstrap interval over the scenarios, "
             "worst); the score counts an infeasible plan as 0. Decision time: the median per scenario of planning "
             "plus every `predict` of the episode (BCD: its solve). Training: environment steps and the wall time its "
             "training report gives (on the machine that trained it). Add an entry with `python -m agents.leaderboard "
             "add FOLDER` or `add --policy MODULE:NAME --name NAME`.", "",
             markdown_table(rows, label="entry", extra=extra)]
    info = board["provenance"]
    lines += ["", f"Graded {info['date_utc']} from commit {info['commit']} on {info['machine']['cpu']} "
              f"({info['machine']['logical_cpus']} logical CPUs); floats through torch or BLAS differ in their last "
              "digits between machines."]
    return "\n".join(lines) + "\n"


def _write(board: dict[str, Any], json_path: Path, md_path: Path) -> None:
    json_path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json_path, json.dumps(board, indent=2) + "\n")
    atomic_write_text(md_path, render(board))


def main(argv: list[str] | None = None) -> int:
    from uav_secure_env.provenance import provenance
    from uav_secure_env.suites import load_suite

    parser = ArgumentParser(prog="python -m agents.leaderboard", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", nargs="?", choices=("build", "add"), default="build",
                        help="build: re-grade every shipped agent and baseline; add: one more entry")
    parser.add_argument("policies", nargs="*", metavar="POLICY", help="add: agent folders or named policies")
    parser.add_argument("--policy", dest="references", action="append", default=[], metavar="MODULE:NAME",
                        help="add: your own policy (as evaluate.py --policy)")
    parser.add_argument("--name", help="add: the entry's name (one policy only)")
    parser.add_argument("--training", help="add: the training cost in words (e.g. '1M steps, 2 min, CleanRL')")
    parser.add_argument("--trust-pickle", action="store_true", help="load folders with only SB3's model.zip")
    parser.add_argument("--json", type=path_arg, default=str(LEADERBOARD_JSON), help="the leaderboard JSON")
    args = parser.parse_args(argv)
    json_path = Path(args.json)
    md_path = json_path.with_suffix(".md")
    suite = load_suite(SUITE)
    if args.command == "build":
        if args.policies or args.references or args.name or args.training:
            parser.error("build takes no policies: it grades the shipped agents and baselines (use add for more)")
        import evaluate

        specs, training = _specs(evaluate.shipped_agents() + board_baselines(), [], args.trust_pickle)
        board = {"suite": suite.name, "suite_version": suite.version, "scenarios": len(suite.entries),
                 "entries": grade_entries(specs, training), "provenance": provenance()}
    else:
        given = len(args.policies) + len(args.references)
        if given == 0:
            parser.error("add: give an agent folder, a named policy or --policy MODULE:NAME")
        if args.name and given != 1:
            parser.error("--name: names one entry; give one policy")
        if not json_path.is_file():
            parser.error(f"--json {json_path}: no leaderboard yet; run `python -m agents.leaderboard` first")
        board = json.loads(json_path.read_text(encoding="utf-8"))
        if board.get("suite_version") != suite.version:
            parser.error(f"{json_path}: graded on {SUITE} version {board.get('suite_version')}, the suite is now "
                         f"version {suite.version}; rebuild it with `python -m agents.leaderboard`")
        specs, training = _specs(args.policies, args.references, args.trust_pickle, args.name)
        if args.training:
            for name in training:
                training[name] = {**training[name], "text": args.training}
        board["entries"].update(grade_entries(specs, training))
        board["provenance"] = provenance()
    _write(board, json_path, md_path)
    for name, e in board["entries"].items():
        if any(s.name == name for s in specs):
            from .report import summary_line

            print(summary_line(name, e["summary"], SUITE))
    print(f"wrote {json_path} and {md_path}")
    return 0


if __name__ == "__main__":
    from uav_secure_env.cli import run_cli

    run_cli(lambda: main(sys.argv[1:]))
