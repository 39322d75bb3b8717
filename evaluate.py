"""Evaluate policies on scenarios, or score one plan.

    python evaluate.py [POLICY ...] [--policy MODULE:NAME ...] [--scenario S.json ...] [--suite NAME|DIR] [--out DIR]
                       [--seed N] [--animate] [--trust-pickle] [--search-backend numpy|jax]
    python evaluate.py score --plan P.json [--scenario S.json]

A POLICY is a saved agent folder (from ``train.py``, an ensemble folder with ``ensemble.json`` such as
``models/ppo-general``, or one written by ``agents.weights``) or one of ``bcd``, ``fuoj``, ``ujnp``, ``uj2d``
(the solver's schemes), ``heuristic`` (the straight-line baseline), ``tour``, ``tour-climb``, ``tour-fair`` and
``tour-search`` (the loitering GD tours, no solver; ``tour-search`` the best of several, J chasing E, water-filled
powers), ``random``, or any baseline registered since (``uav_secure_env.baselines``). ``--policy MODULE:NAME`` (or
``FILE.py:NAME``) grades your own policy: NAME is a callable from an observation to an action, an object with SB3's
``predict``, or a function with no arguments that returns one (see ``uav_secure_env.benchmark``; importing the module
runs it). An agent folder is read from its
weights-only files (``policy.safetensors`` + JSON), never unpickled; a folder with only SB3's ``model.zip`` needs
``--trust-pickle`` (loading it runs any code it holds) or a one-off ``python -m agents.weights FOLDER
--trust-pickle``. With no POLICY it evaluates every shipped agent folder under ``models/`` (ensembles included)
and ``bcd``; each is graded on the scenarios given, whatever it was trained on (the report's Policies section
says what each was trained on). ``--suite`` adds every
scenario of a suite (``paper``, ``test``, ``val`` or a folder of scenario JSONs; see
``uav_secure_env.suites``): BCD's plans come from the suite's shipped results, not from new solves. The
report folder (default ``runs/eval``) gets ``metrics.json`` (per scenario and policy: ``asse``,
``asse_exact``, ``ratio_to_bcd``, violations, energy, decision time), ``summary.json`` (per policy over
the scenarios: the grade table of ``agents.grade_table``, a % of BCD only for a feasible plan), both also as CSV (``metrics.csv``, ``summary.csv``), ``report.md``, PNG figures and every
played episode as a plan JSON. A scenario that BCD
cannot solve is reported in its rows and never ends the report. ``--search-backend jax`` plans ``tour-search``, and
the base of the agents that correct it (``models/ppo-wide``), with its JAX compilation
(``uav_secure_env.compiled_search``: the same plans to float rounding, a few ms a scenario after compiling once per
K, untimed), which is what their decision times then count.

``score`` prints score_plan's JSON for a plan, on the scenario saved in the plan file (every plan this
project writes has it; ``--scenario`` that differs from it is an error), else on ``--scenario`` or the
paper's default: the ASSE under "asse" (the paper's objective,
p01a), "asse_exact" (full PLoS expected SE), each GD's average SSE, every constraint of P1 with
its value, limit and slack, and the per-slot values.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uav_secure_env import Plan, baselines, score_plan
from uav_secure_env.cli import ArgumentParser, load_scenario, path_arg, print_json, run_cli, seed_arg
from uav_secure_env.tour_search import SEARCH_BACKENDS, set_search_backend

SHIPPED_MODELS = Path(__file__).resolve().parent / "models"


def shipped_agents() -> list[str]:
    """Every agent and ensemble folder under ``models/`` (not the temporary folders of an unfinished save)."""
    from agents.agent import MODEL_FILE, has_weights, is_partial_folder
    from agents.ensemble import is_ensemble

    return sorted(str(p) for p in SHIPPED_MODELS.glob("*") if p.is_dir() and not is_partial_folder(p)
                  and (is_ensemble(p) or has_weights(p) or (p / MODEL_FILE).is_file()))


def score_main(argv: list[str]) -> int:
    parser = ArgumentParser(prog="python evaluate.py score", description="score a plan JSON with score_plan")
    parser.add_argument("--plan", type=path_arg, required=True,
                        help="plan JSON with keys u, j, p_gd, p_j, schedule (and the scenario it was made for under "
                        "'scenario', as the plans this project writes have)")
    parser.add_argument("--scenario", type=path_arg,
                        help="scenario JSON (default: the plan's own, else the paper's Table III); one that differs "
                        "from the plan's own is an error")
    args = parser.parse_args(argv)
    plan, own = Plan.load_with_scenario(args.plan)
    scenario = own
    if args.scenario is not None:
        scenario = load_scenario(args.scenario)
        if own is not None and scenario != own:
            given = scenario.to_dict()
            differ = [k for k, v in own.to_dict().items() if given[k] != v]
            raise ValueError(f"--scenario {args.scenario}: differs from the scenario saved in {args.plan} (in "
                             f"{', '.join(differ)}); leave --scenario out to score the plan on its own scenario")
    elif own is None:
        print(f"note: {args.plan} holds no scenario; scored on the paper's default (Table III)", file=sys.stderr)
        scenario = load_scenario(None)
    print_json(score_plan(scenario, plan).to_dict())
    return 0


def report_main(argv: list[str]) -> int:
    parser = ArgumentParser(prog="python evaluate.py", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policies", nargs="*", metavar="POLICY",
                        help="agent or ensemble folder, or a named policy: " + ", ".join(baselines.names()))
    parser.add_argument("--policy", dest="references", action="append", default=[], metavar="MODULE:NAME",
                        help="your own policy: MODULE:NAME or FILE.py:NAME, a callable observation -> action, an "
                        "object with predict(), or a function with no arguments returning one; repeat for several")
    parser.add_argument("--trust-pickle", action="store_true",
                        help="load agent folders that have only SB3's model.zip (unpickling it runs any code it "
                        "holds: only for folders you trust)")
    parser.add_argument("--scenario", type=path_arg, action="append", default=None,
                        help="scenario JSON; repeat for several (default: the paper's Table III)")
    parser.add_argument("--suite", type=path_arg, help="a suite name (paper, test, val) or a folder of scenario JSONs")
    parser.add_argument("--out", type=path_arg, default="runs/eval", help="report folder (default: runs/eval)")
    parser.add_argument("--figures", choices=("auto", "all", "none"), default="auto",
                        help="per-scenario figures: all, none, or auto (all up to 8 scenarios; default)")
    parser.add_argument("--seed", type=seed_arg, default=0, help="reset seed of every episode (default: 0)")
    parser.add_argument("--animate", action="store_true",
                        help="write a GIF per policy and scenario into OUT/animations (U, J, E, GDs, P slot by slot)")
    parser.add_argument("--search-backend", choices=SEARCH_BACKENDS, default="numpy",
                        help="how tour-search plans, as a policy and as the base of the agents that correct it: "
                        "numpy (default), or jax (the same plans to float rounding, compiled once per K and N, 10-20 s "
                        "each, untimed; then a few ms a scenario; needs the jax extra)")
    args, unknown = parser.parse_known_args(argv)
    if "score" in args.policies:
        parser.error("`score` is a subcommand and comes first (python evaluate.py score --plan P.json); a folder "
                     "named score is ./score")
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    set_search_backend(args.search_backend)  # at once: no JAX is one line before the agents load
    from agents.report import distinct_names, ranked, resolve_policy, slug, worst_violation_text, write_report

    names = args.policies
    if not names and not args.references:  # every shipped agent and ensemble folder, and BCD
        names = shipped_agents() + ["bcd"]
    from uav_secure_env.benchmark import reference_spec

    specs = distinct_names([resolve_policy(name, args.trust_pickle) for name in names]
                           + [reference_spec(ref) for ref in args.references])
    tags = [Path(p).stem for p in args.scenario or []]
    if len({slug(t) for t in tags}) != len(tags):  # the output folders and figures are named by the slug
        raise ValueError(f"--scenario: the report names each scenario's outputs by its file name (spaces and "
                         f"punctuation as _), so those must differ; got {args.scenario}")
    inputs = {f"--scenario {p}": p for p in args.scenario or []}
    scenarios = {Path(p).stem: load_scenario(p) for p in args.scenario or []}
    if args.suite is not None:
        from uav_secure_env.suites import load_suite

        suite = load_suite(args.suite)
        clash = sorted({slug(t) for t in scenarios} & {slug(t) for t in suite.scenarios})
        if clash:
            raise ValueError(f"--scenario: {clash} also name scenarios of suite {suite.name}; rename the files")
        scenarios.update(suite.scenarios)
        inputs.update(suite.inputs())
    if not scenarios:
        scenarios = {"default": load_scenario(None)}
    figures = args.figures == "all" or (args.figures == "auto" and len(scenarios) <= 8)
    metrics = write_report(args.out, scenarios, specs, seed=args.seed, figures=figures, animate=args.animate,
                           inputs=inputs)
    if len(metrics) <= 8:
        for tag, data in metrics.items():
            bcd = "failed" if data["bcd_asse"] is None else f"{data['bcd_asse']:.4f} bps/Hz"
            print(f"scenario {tag} (BCD ASSE {bcd})")
            for name in ranked(data["policies"]):
                m = data["policies"][name]
                if m["status"] != "ok":
                    print(f"  {name:<16} failed: {m['message']}")
                elif not m["feasible"]:
                    print(f"  {name:<16} ASSE {m['asse']:.4f}  INFEASIBLE: {worst_violation_text(m)}")
                else:
                    pct = "  n/a" if m["ratio_to_bcd"] is None else f"{100 * m['ratio_to_bcd']:5.1f}"
                    print(f"  {name:<16} ASSE {m['asse']:.4f}  {pct} % of BCD")
    from agents import grade_table

    print(f"over {len(metrics)} scenario(s):")  # the grade table's rows, as report.md's summary and summary.json
    rows = grade_table.rows_of_metrics(metrics)
    for name in grade_table.ranked(rows):
        print("  " + grade_table.row_line(name, rows[name]))
    print(f"wrote {Path(args.out) / 'report.md'} and {Path(args.out) / 'metrics.json'}")
    return 0


def main() -> int:
    argv = sys.argv[1:]
    if argv[:1] == ["score"]:
        return score_main(argv[1:])
    return report_main(argv)


if __name__ == "__main__":
    run_cli(main)
