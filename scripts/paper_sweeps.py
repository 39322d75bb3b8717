"""The paper's sweeps, zero-shot (issue #24): policies and BCD on the paper's layout along Gamma, each budget and T.

Run: ``python scripts/paper_sweeps.py POLICY [POLICY ...] --out DIR [--points 7] [--jobs 2]``

POLICY is an agent folder (``models/ppo-wide``, a run's ``best``) or a baseline of the registry (``tour-climb``);
BCD is always played. Each sweep moves one number of ``Scenario.paper_default()`` (Table III's layout) over the
wide distribution's range (``ScenarioRandomizer.wide()``, :data:`SWEEPS`), the others at Table III's values, as the
paper's Fig. 2 sweeps Gamma, U's budgets and T for BCD alone:

* Gamma from -120 to -90 dB;
* each of the four propulsion budgets from 0.85 to 1.15 times Table III's (never below 2 % over the least any flight
  needs, as the wide distribution draws them: J's horizontal budget starts at its floor, 128.5 W);
* T from 30 to 50 s, with N = 40 slots of T / 40 (the wide distribution's convention; the paper's Fig. 2a keeps the
  slot and changes N), each budget raised to its floor for that T where Table III's is below it (J's horizontal
  budget below T = 32 s).

BCD solves every point (``solvers.sweep.solve_many``, ``--jobs`` workers, the solver's cache); every policy plays one
deterministic episode per point, re-scored by ``score_plan``. ``DIR`` gets ``sweeps.csv`` (one row per sweep, point
and policy: value, ASSE, feasible, ratio to BCD), ``sweeps.json`` and ``sweeps.png`` (one panel per sweep: ASSE
against the swept number, a curve per policy, an open marker where a plan is infeasible); the script prints, per
policy, the lowest ratio to BCD over the points of each sweep. An agent plays a point only if it plays its K (the
paper's K = 4: a K = 4 agent or one padded to k_max >= 4).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.evaluation import play  # noqa: E402
from agents.report import resolve_policy  # noqa: E402
from solvers import SolverSettings  # noqa: E402
from solvers.sweep import solve_many  # noqa: E402
from uav_secure_env import Scenario  # noqa: E402
from uav_secure_env.outputs import written_whole  # noqa: E402
from uav_secure_env.randomizer import WIDE, ScenarioRandomizer, budget_floor, with_duration  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402


def _budget(name: str):
    """The paper's scenario with budget ``name`` scaled by a factor, never below the wide distribution's floor."""
    margin = ScenarioRandomizer.wide().budget_floor_margin

    def at(base: Scenario, factor: float) -> Scenario:
        return base.replace(**{name: max(getattr(base, name) * factor, budget_floor(base, name, margin))})
    return at


#: sweep name -> (axis label, the range swept, the scenario at a point, the swept number of a scenario)
SWEEPS = {
    "gamma": ("Gamma (dB)", WIDE["gamma_db_range"], lambda base, g: base.replace(gamma_db=g), lambda s: 10 * np.log10(
        s.gamma_w)),
    "u_hor_budget": ("U's horizontal budget (W)", WIDE["budget_scale_range"], _budget("u_hor_budget_w"),
                     lambda s: s.u_hor_budget_w),
    "u_ver_budget": ("U's vertical budget (W)", WIDE["budget_scale_range"], _budget("u_ver_budget_w"),
                     lambda s: s.u_ver_budget_w),
    "j_hor_budget": ("J's horizontal budget (W)", WIDE["budget_scale_range"], _budget("j_hor_budget_w"),
                     lambda s: s.j_hor_budget_w),
    "j_ver_budget": ("J's vertical budget (W)", WIDE["budget_scale_range"], _budget("j_ver_budget_w"),
                     lambda s: s.j_ver_budget_w),
    "duration": ("T (s)", WIDE["duration_s_range"],
                 lambda base, t: with_duration(base, t, ScenarioRandomizer.wide().budget_floor_margin),
                 lambda s: s.duration_s),
}


def points(n: int) -> dict[str, list[tuple[float, Scenario]]]:
    """Each sweep's ``n`` points on the paper's layout: ``(the swept number's value, the scenario)``."""
    base = Scenario.paper_default()
    out = {}
    for name, (_, (low, high), at, value) in SWEEPS.items():
        scenarios = [at(base, float(x)) for x in np.linspace(low, high, n)]
        unique = {}
        for s in scenarios:  # (a budget held at its floor gives one point, not several)
            unique.setdefault(round(float(value(s)), 9), s)
        out[name] = sorted(unique.items())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policies", nargs="+", metavar="POLICY", help="agent folders or baseline names")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--points", type=int, default=7, help="points per sweep (default: 7)")
    parser.add_argument("--jobs", type=int, default=2, help="BCD worker processes (default: 2)")
    args = parser.parse_args()
    if args.points < 2:
        parser.error(f"--points: must be at least 2, got {args.points}")
    specs = [resolve_policy(p) for p in args.policies]
    sweeps = points(args.points)
    tasks = [(f"{name}_{i}", s, SolverSettings()) for name, pts in sweeps.items() for i, (_, s) in enumerate(pts)]
    print(f"BCD on {len(tasks)} points ({', '.join(SWEEPS)}), {args.jobs} worker(s) ...", flush=True)
    outcomes = solve_many(tasks, jobs=args.jobs)
    rows = []
    bcd = resolve_policy("bcd")
    for name, pts in sweeps.items():
        for i, (value, s) in enumerate(pts):
            failed = outcomes[f"{name}_{i}"]["status"] != "ok"
            bcd_ep = None if failed else play(bcd.build(s)[0], s)
            ref = None if bcd_ep is None else bcd_ep.score.asse
            rows.append({"sweep": name, "value": value, "policy": "bcd", "asse": ref,
                         "feasible": None if bcd_ep is None else bool(bcd_ep.score.feasible), "ratio_to_bcd": 1.0})
            for spec in specs:
                policy = spec.build(s)[0]
                score = play(policy, s).score
                rows.append({"sweep": name, "value": value, "policy": spec.name, "asse": score.asse,
                             "feasible": bool(score.feasible),
                             "ratio_to_bcd": score.asse / ref if ref and score.feasible else None})
    with written_whole(args.out, "sweeps") as out:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(out / "sweeps.csv", buf.getvalue())
        atomic_write_text(out / "sweeps.json", json.dumps({"rows": rows, "points": args.points}, indent=1) + "\n")
        _figure(out / "sweeps.png", rows, [s.name for s in specs])
    print("\nlowest % of BCD over each sweep's points (feasible plans; n/f: an infeasible plan there)")
    names = [s.name for s in specs]
    print("| sweep | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for sweep in SWEEPS:
        cells = []
        for n in names:
            mine = [r for r in rows if r["sweep"] == sweep and r["policy"] == n]
            bad = sum(not r["feasible"] for r in mine)
            ratios = [r["ratio_to_bcd"] for r in mine if r["ratio_to_bcd"] is not None]
            cells.append((f"{100 * min(ratios):.1f}" if ratios else "n/a") + (f" ({bad} n/f)" if bad else ""))
        print(f"| {sweep} | " + " | ".join(cells) + " |")
    print(f"\nwrote {Path(args.out) / 'sweeps.png'}, sweeps.csv, sweeps.json")


def _figure(path: Path, rows: list[dict], names: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (sweep, (label, *_)) in zip(axes.ravel(), SWEEPS.items()):
        for n in ["bcd", *names]:
            mine = [r for r in rows if r["sweep"] == sweep and r["policy"] == n and r["asse"] is not None]
            x = [r["value"] for r in mine]
            y = [r["asse"] for r in mine]
            line, = ax.plot(x, y, marker="o", label=n, lw=2.2 if n == "bcd" else 1.4)
            bad = [(r["value"], r["asse"]) for r in mine if not r["feasible"]]
            if bad:
                ax.scatter(*zip(*bad), s=70, facecolors="white", edgecolors=line.get_color(), zorder=3)
        ax.set_xlabel(label)
        ax.set_ylabel("ASSE (bps/Hz)")
        ax.grid(alpha=0.3)
    axes.ravel()[0].legend(fontsize=8)
    fig.suptitle("The paper's layout along each swept number (open marker: infeasible plan)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
