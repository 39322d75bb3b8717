"""``python train.py`` over several seeds: each seed's best feasible ratio to BCD, the mean, min, max and IQM.

Run: ``python scripts/seed_table.py [--seeds 0 1 2 3 4] [--out runs/seeds] [--jobs 1] [-- TRAIN FLAGS]``.

Each seed is one ``python train.py --seed S --out OUT/ppo-seedS`` (flags after ``--`` are passed on,
e.g. ``-- --algo sac``); a seed whose run folder already holds a ``summary.json`` is read, not
retrained (``--force`` retrains). The table (``OUT/seed_table.md`` and ``.json``) gives per seed the
ASSE of ``best/`` (the best evaluation that met every constraint) as a share of BCD's, whether it is
feasible, the final agent's share and the training time, then the mean, min, max and the
interquartile mean with its bootstrap 95 % interval over seeds (:mod:`agents.stats`). The shares are
against the present solver's BCD result on the run's scenario (the shipped one where a suite has
it), so a table of earlier runs is re-graded when the solver improves; the agents' ASSE does not
change.

The same seed on the same machine and library build reproduces a run bit for bit; on another CPU
torch and BLAS round differently in the last digits and PPO amplifies that into another policy,
so across machines the seed-to-seed spread of this table is what to expect. The machine is named
in the table. With ``--jobs 2`` two seeds train at once (each on one torch thread): results are
the same, training minutes are not comparable with a serial run.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.stats import summarize  # noqa: E402
from benchmarks.machine import describe  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402


def bcd_asse(scenario_path: str | None) -> float:
    """The present solver's ASSE on the runs' scenario (a suite's shipped result, the cache, or a solve)."""
    from solvers import solve
    from uav_secure_env.cli import load_scenario

    return solve(load_scenario(scenario_path)).asse


def train(seed: int, out: Path, extra: list[str], force: bool) -> dict:
    algo = extra[extra.index("--algo") + 1] if "--algo" in extra[:-1] else "ppo"
    run = out / f"{algo}-seed{seed}"
    summary = run / "summary.json"
    if force or not summary.is_file():
        with open(out / f"{run.name}.log", "w") as log:
            subprocess.run([sys.executable, "train.py", "--seed", str(seed), "--out", str(run), *extra],
                           stdout=log, stderr=subprocess.STDOUT, check=True)
    data = json.loads(summary.read_text())
    best, final = data["policies"]["best"], data["policies"]["final"]
    return {"seed": seed, "best_asse": best["asse"], "best_feasible": best["feasible"],
            "best_violations": best["violations"], "final_asse": final["asse"], "final_feasible": final["feasible"],
            "scenario": data["args"]["scenario"], "bcd_asse_at_training": data["policies"]["bcd"]["asse"],
            "train_min": data["train_s"] / 60}


def main() -> None:
    argv = sys.argv[1:]
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="seeds (default: 0 1 2 3 4)")
    parser.add_argument("--out", default="runs/seeds", help="folder of the runs and the table (default: runs/seeds)")
    parser.add_argument("--jobs", type=int, default=1, help="seeds trained at once (default: 1)")
    parser.add_argument("--force", action="store_true", help="retrain seeds that already have a summary.json")
    args = parser.parse_args(argv[: argv.index("--")] if "--" in argv else argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import stable_baselines3
    import torch

    machine = describe(torch, stable_baselines3)
    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        rows = list(pool.map(lambda s: train(s, out, extra, args.force), args.seeds))
    scenarios = {r["scenario"] for r in rows}
    if len(scenarios) != 1:
        raise SystemExit(f"error: the runs were trained on different scenarios ({sorted(map(str, scenarios))})")
    bcd = bcd_asse(rows[0]["scenario"])
    for r in rows:
        r["bcd_asse"] = bcd
        r["best_ratio"], r["final_ratio"] = (r["best_asse"] / bcd, r["final_asse"] / bcd) if bcd > 0 else (None, None)
    pct = lambda r: "n/a" if r is None else f"{100 * r:.1f}"  # noqa: E731
    command = " ".join(["python train.py", *extra])
    lines = [f"# `{command}` over seeds {', '.join(map(str, args.seeds))}", "", machine, "",
             f"Graded against BCD's {bcd:.4f} bps/Hz (the present solver).", "",
             "| seed | best/ % of BCD | best/ feasible | final % of BCD | final feasible | training (min) |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {pct(r['best_ratio'])} | {r['best_feasible']} | {pct(r['final_ratio'])} | "
                     f"{r['final_feasible']} | {r['train_min']:.1f} |")
    graded = [r["best_ratio"] for r in rows if r["best_feasible"] and r["best_ratio"] is not None]
    summary = None
    if len(graded) >= 2:
        summary = summarize(graded)
        lines += ["", f"best/ over {summary.n} feasible seeds of {len(rows)}: mean {pct(summary.mean)} %, "
                      f"min {pct(summary.min)} %, max {pct(summary.max)} %, IQM {pct(summary.iqm)} % "
                      f"(bootstrap 95 % CI {pct(summary.iqm_ci_low)}-{pct(summary.iqm_ci_high)} %)"]
    infeasible = [r for r in rows if not r["best_feasible"]]
    for r in infeasible:
        lines.append(f"seed {r['seed']}: no feasible evaluation; best/ violates {r['best_violations']}")
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "seed_table.md", text)
    atomic_write_text(out / "seed_table.json", json.dumps(
        {"machine": machine, "train_flags": extra, "seeds": rows,
         "summary": summary.to_dict() if summary else None}, indent=2) + "\n")
    print(text)


if __name__ == "__main__":
    main()
