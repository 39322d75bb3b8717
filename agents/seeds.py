"""Several seeds of ``python train.py`` and their aggregate: ``python train.py --seeds 0 1 2 3 4 [FLAGS]``.

An RL result is a distribution over seeds, so it is reported as one (Agarwal et al., "Deep RL at
the edge of the statistical precipice", NeurIPS 2021). :func:`train_seeds` runs
``python train.py --seed S --out OUT/<run>-seedS FLAGS`` for every seed (``<run>`` is ``ppo``,
``ppo-general`` with ``--randomize``, ...; each run's output goes to ``OUT/<run>-seedS.log``), one
after the other, or as Ray tasks of one CPU each with ``--ray [ADDRESS]`` (a local Ray instance, or
the cluster at ADDRESS, whose nodes must see OUT at the same path: the aggregate reads the run
folders). A seed whose run folder already holds a finished ``summary.json`` is read, not retrained
(``--force`` retrains); one trained with other settings is an error, not silently mixed in. A seed
that fails is reported and the others are still aggregated.

:func:`aggregate` then writes ``OUT/seeds.md`` and ``OUT/seeds.json`` (naming the machine) and
``OUT/learning_curves.png`` (every seed's curve and the median with the interquartile band):

* on one scenario (the paper's by default), per seed the ASSE of ``best/`` (the best evaluation that
  met every constraint) as a share of BCD's, whether it is feasible and what it violates, the same
  for ``final/``, the training minutes and steps; then the seeds' ``best/`` as one row of the grade
  table (:mod:`agents.grade_table`, the seeds in the place of scenarios): feasible seeds, the mean,
  median and interquartile mean (IQM) of the feasible seeds' shares with its bootstrap 95 % interval over
  seeds, the worst seed and the score. The shares are against the present solver's BCD result on the
  runs' scenario (the shipped one where a suite has it), so a table of earlier runs is re-graded when
  the solver improves; the agents' ASSE does not change. The curve is the evaluations' ASSE as a
  share of that BCD result.
* over the scenario distribution (``--randomize``), per seed ``best/``'s row of the grade table on the
  ``val`` suite (:mod:`agents.grade_table`: feasible count, mean, median, IQM with its CI and worst ratio
  to each scenario's BCD over the feasible plans, score with 0 for an infeasible plan), ``final/``'s
  feasible count and score, the minutes and steps; then the
  mean, min and max of the seeds' feasible counts and scores, and the IQM of all (seed, scenario)
  scores with its stratified bootstrap 95 % interval (:func:`agents.stats.summarize_tasks`). These
  ratios are the runs' own, against the val suite's shipped BCD results (a summary keeps the ratios,
  not the ASSE). The curve is the evaluations' val score. Then the held-out grade: each seed's
  ``best/`` played on the ``test`` suite, which training never draws (:func:`held_out_grades`).

The same seed on the same machine and library build reproduces a run bit for bit; on another CPU
torch and BLAS round differently in the last digits and PPO amplifies that into another policy,
so across machines the seed-to-seed spread is what to expect, not a seed's number. Seeds trained at
once on Ray give the same results; their training minutes are not comparable with a serial run's.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
import os
import platform
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from uav_secure_env.cluster import start_ray
from uav_secure_env.outputs import claim_folder
from uav_secure_env.scenario import atomic_write_text, read_json, read_text

from .evaluation import SuiteGrade
from .grade_table import TABLE_NOTE, grade_row, markdown_table, over_seeds, over_seeds_line, row_of_grade

__all__ = ["REPORT_MD", "REPORT_JSON", "FIGURE", "TRAIN_SCRIPT", "aggregate", "default_out", "describe_machine",
           "present_bcd_asse", "run_name", "train_flags", "train_seeds"]

ROOT = Path(__file__).resolve().parents[1]
#: the training command each seed runs (``python train.py``), found next to this package
TRAIN_SCRIPT = ROOT / "train.py"
REPORT_MD, REPORT_JSON, FIGURE = "seeds.md", "seeds.json", "learning_curves.png"
SUMMARY = "summary.json"

#: settings a finished run need not share with the command to be read instead of retrained (every other must)
_NOT_COMPARED = ("out", "resume", "quick", "checkpoint_freq", "torch_threads", "seeds", "ray", "force", "config")
#: the environment's settings a run's summary.json held at its top level before the ``--env.*`` flags
_OLD_ENV_FLAGS = ("enforce_budgets", "gd_order", "residual_to")
#: train.py's flags that belong to the several-seed command, not to each seed's run
_NOT_PASSED = ("seed", "seeds", "out", "ray", "force", "resume")
_ONE_THREAD = dict.fromkeys(("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"), "1")
#: seconds a training interrupted with this process is given to save its checkpoint before it is signalled itself
_GRACE_S = 5.0


def run_name(algo: str, randomize: bool) -> str:
    """The run folders' name before ``-seedS``: train.py's default (``ppo``, ``ppo-general``, ...)."""
    return f"{algo}-general" if randomize else algo


def default_out(algo: str, randomize: bool) -> str:
    """The parent folder of the runs when ``--out`` is not given: ``runs/<algo>[-general]-seeds``."""
    return f"runs/{run_name(algo, randomize)}-seeds"


def train_flags(args, given: Iterable[str]) -> list[str]:
    """The flags of each seed's run: train.py's settings ``args`` at the field paths ``given`` (on the command line
    or in its ``--config`` file, which is spelled out as flags), but those of the several-seed command."""
    flags: list[str] = []
    for path in sorted(given, key=lambda p: _flag_order(args, p)):
        if path in _NOT_PASSED or path == "config":
            continue
        section, _, name = path.rpartition(".")
        value = getattr(getattr(args, section) if section else args, name)
        if value is None:
            continue
        prefix = f"--{section}." if section else "--"
        name = name.replace("_", "-")
        if isinstance(value, bool):
            flags.append(f"{prefix}{name}" if value else f"{prefix}no-{name}")
        elif isinstance(value, (list, tuple)):
            flags += [f"{prefix}{name}", *map(str, value)]
        else:
            flags += [f"{prefix}{name}", str(value)]
    return flags


def _flag_order(args, path: str) -> tuple[int, int]:
    """train.py's settings in the order its ``Args`` declares them (a section's fields in the section's place)."""
    section, _, name = path.rpartition(".")
    top = [f.name for f in dataclasses.fields(args)]
    inner = [f.name for f in dataclasses.fields(getattr(args, section))] if section else []
    return top.index(section or name), inner.index(name) if section else 0


def train_seeds(seeds: Sequence[int], flags: Sequence[str], out: Path, settings: Mapping[str, object],
                defaults: Mapping[str, object] | None = None, *, force: bool = False, use_ray: bool = False,
                ray_address: str | None = None,
                in_process: Callable[[dict[int, Path]], dict[int, str]] | None = None) -> int:
    """Train every seed (see the module docstring), aggregate them; the exit code (0: every seed finished).

    ``flags`` go to each seed's ``python train.py``. ``settings`` are the resolved settings of one run
    (train.py's ``Args`` as a dict, ``seed`` aside), ``defaults`` the flags' defaults: a finished run in
    the way is read only if it was trained with the same settings (a setting it predates counts as its
    default; those of ``_NOT_COMPARED`` do not count), else it is an error (ValueError). ``in_process`` trains
    the seeds to do in this process instead (train.py's JAX backend: all of them in one ``vmap``), given their run
    folders, and returns the failed ones.
    """
    out = Path(out)
    inputs = {"--config": settings.get("config"), "--scenario": settings.get("scenario")}
    claim_folder(out, "set of seeds", inputs=inputs, replace=False)
    name = run_name(str(settings["algo"]), bool(settings["randomize"]))
    runs = {s: out / f"{name}-seed{s}" for s in seeds}
    todo = []
    for seed, run in runs.items():
        done = _finished(run)
        if done is not None and not force:
            wrong = _mismatch(done.get("args", {}), {**settings, "seed": seed}, defaults or {})
            if wrong:
                raise ValueError(f"--seeds: {run} holds a finished run with other settings ({wrong}); use another "
                                 "--out, or --force to retrain it")
            print(f"seed {seed}: finished run in {run} (read, not retrained; --force retrains)", flush=True)
        else:
            claim_folder(run, "training run", inputs=inputs)  # retrained whole: never over an input
            todo.append(seed)
    started = start_ray(ray_address) if use_ray and todo else False  # before anything is written: one line, no hang
    out.mkdir(parents=True, exist_ok=True)
    # a seed trained anew replaces its folder's unfinished or --force'd run whole (train.py --force)
    jobs = {s: ([sys.executable, str(TRAIN_SCRIPT), "--seed", str(s), "--out", str(runs[s]), *flags,
                 *(["--force"] if runs[s].exists() else [])], out / f"{runs[s].name}.log") for s in todo}
    if todo:
        where = ("on Ray" + (f" at {ray_address}" if ray_address else " (a local instance)")) if use_ray else \
            "in one process" if in_process else "one after the other"
        print(f"training seed(s) {', '.join(map(str, todo))} {where}: python train.py {' '.join(flags)} "
              f"-> {out}/{name}-seedS" + ("" if in_process else f" (logs {out}/{name}-seedS.log)"), flush=True)
    failed: dict[int, str] = {}
    try:
        if in_process is not None:
            failed = in_process({s: runs[s] for s in todo}) if todo else {}
        else:
            failed = _run_ray(jobs, started) if use_ray else _run_serial(jobs)
    except KeyboardInterrupt:
        print(f"\ninterrupted: an unfinished seed saved its checkpoint in {out}/{name}-seedS/checkpoints/latest; "
              "finish it with `python train.py --resume THAT_FOLDER`, then rerun this command to aggregate (finished "
              "seeds are read; an unfinished one is trained anew)", file=sys.stderr, flush=True)
        return 130
    finished = {s: run for s, run in runs.items() if s not in failed}
    if finished:
        command = " ".join(["python train.py", "--seeds", *map(str, seeds), "--out", str(out), *flags])
        text = aggregate(out, finished, command=command, flags=list(flags), failed=failed,
                         held_out=(settings.get("test_suite") or "test") if settings["randomize"] else None)
        print(text)
        print(f"wrote {out / REPORT_MD}, {out / REPORT_JSON} and {out / FIGURE}", flush=True)
    for seed, why in failed.items():
        print(f"seed {seed} failed: {why}", file=sys.stderr)
    return 1 if failed else 0


def _finished(run: Path) -> dict | None:
    """The run's summary.json if it is a finished one (written at the end of a training), else None (no summary.json:
    an unfinished run). A summary.json that is damaged (unreadable, or without a field the aggregate reads) is an
    error naming the file and the field, never a run retrained over."""
    path = run / SUMMARY
    if not path.exists():
        return None
    data = read_json(path, "run summary")
    missing = _summary_gap(data)
    if missing:
        raise ValueError(f"--seeds: run summary file {path}: damaged ({missing}); remove it to train the seed anew, "
                         "or pass --force to retrain every seed")
    return data


_NUMBER, _OPTIONAL_NUMBER, _FLAG = (int, float), (int, float, type(None)), (bool, int)
#: The fields of a finished run's summary.json that :func:`aggregate` reads, by the kind of run, and their types.
_SUMMARY_FIELDS = {
    "scenario": {"best": {"asse": _NUMBER, "feasible": _FLAG, "violations": dict},
                 "final": {"asse": _NUMBER, "feasible": _FLAG, "violations": dict}, "bcd": {"asse": _NUMBER}},
    "suite": {"best": {"feasible": _FLAG, "score": _OPTIONAL_NUMBER, "mean_ratio_feasible": _OPTIONAL_NUMBER,
                       "ratios": dict, "feasible_by_scenario": dict},
              "final": {"feasible": _FLAG, "score": _OPTIONAL_NUMBER, "mean_ratio_feasible": _OPTIONAL_NUMBER}},
}


def _summary_gap(data) -> str | None:
    """The first field :func:`aggregate` reads that a run's summary.json lacks or holds with the wrong type, or None."""
    if not isinstance(data, dict):
        return f"expected a JSON object, got {type(data).__name__}"
    top = {"args": dict, "train_s": _NUMBER, "policies": dict}
    for key, kind in top.items():
        if not isinstance(data.get(key), kind):
            return f"{key} missing or of the wrong type"
    if not isinstance(data["args"].get("total_timesteps"), int):
        return "args.total_timesteps missing or not an integer"
    for policy, fields in _SUMMARY_FIELDS["suite" if "suite" in data else "scenario"].items():
        values = data["policies"].get(policy)
        if not isinstance(values, dict):
            return f"policies.{policy} missing"
        for key, kind in fields.items():
            if key not in values or not isinstance(values[key], kind):
                return f"policies.{policy}.{key} missing or of the wrong type"
    return None


def _mismatch(there: Mapping, here: Mapping, defaults: Mapping) -> str | None:
    """The settings in which a finished run (``there``) differs from ``here``, as text, or None."""
    wrong = []
    for key, value in here.items():
        if key in _NOT_COMPARED:
            continue
        theirs = there[key] if key in there else defaults.get(key)  # a run older than the flag: its default
        if key == "env" and "env" not in there:  # before train.py's --env.* flags: three of them at the top level
            theirs = {**defaults["env"], **{k: there[k] for k in _OLD_ENV_FLAGS if k in there}}
        if isinstance(value, Mapping) and isinstance(theirs, Mapping):  # a section (ppo, sac, env): field by field
            theirs = {**(defaults.get(key) or {}), **theirs}  # a field the run predates: its default
            wrong += [f"{key}.{k} {theirs.get(k)!r} there, {v!r} here" for k, v in value.items() if theirs.get(k) != v]
        elif theirs != value:
            wrong.append(f"{key} {theirs!r} there, {value!r} here")
    return "; ".join(wrong) or None


def _run_serial(jobs: Mapping[int, tuple[list[str], Path]]) -> dict[int, str]:
    """Run each seed's training in turn in a subprocess; the failed seeds and why. SIGTERM ends it as Ctrl-C does."""
    failed = {}
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if _main_thread() else None
    try:
        for i, (seed, (cmd, log)) in enumerate(jobs.items(), 1):
            start = time.perf_counter()
            try:
                code = _run_logged(cmd, log)
            except KeyboardInterrupt:
                print(f"\nseed {seed}: interrupted", file=sys.stderr, flush=True)
                raise
            if code != 0:
                failed[seed] = f"exit code {code}; see {log}"
            print(f"[{i}/{len(jobs)}] seed {seed}: {'finished' if code == 0 else 'FAILED'} in "
                  f"{(time.perf_counter() - start) / 60:.1f} min", flush=True)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return failed


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _run_logged(cmd: list[str], log: Path) -> int:
    """Run ``cmd`` with its output in ``log``; its exit code. Interrupted (KeyboardInterrupt), the child saves first.

    A Ctrl-C reaches the child as well (one process group) and train.py saves its checkpoint before
    exiting: this waits for that; an interruption of this process alone is passed on as SIGINT.
    """
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        try:
            return proc.wait()
        except KeyboardInterrupt:
            try:
                proc.wait(timeout=_GRACE_S)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGINT)
                proc.wait()
            raise


def _ray_job(cmd: list[str], log: str, cwd: str) -> int:
    """One seed's training in a Ray worker (in ``cwd``, the driver's folder); its exit code."""
    os.chdir(cwd)
    return _run_logged(cmd, Path(log))


def _run_ray(jobs: Mapping[int, tuple[list[str], Path]], started: bool) -> dict[int, str]:
    """Run each seed's training as a Ray task of one CPU on the session :func:`train_seeds` connected (``started``:
    this command started it and shuts it down); the failed seeds and why (as solvers.sweep does)."""
    import ray

    failed: dict[int, str] = {}
    try:
        remote = ray.remote(num_cpus=1, max_retries=0, runtime_env={"env_vars": _ONE_THREAD})(_ray_job)
        pending = {remote.remote(cmd, str(log.resolve()), os.getcwd()): seed for seed, (cmd, log) in jobs.items()}
        start, done = time.perf_counter(), 0
        try:
            while pending:
                (ref,), _ = ray.wait(list(pending), num_returns=1)
                seed = pending.pop(ref)
                try:
                    code = ray.get(ref)
                    why = None if code == 0 else f"exit code {code}; see {jobs[seed][1]}"
                except Exception as exc:  # noqa: BLE001 -- a worker that died (RayTaskError, WorkerCrashedError)
                    why = f"worker failed: {type(exc).__name__}: {exc}"
                done += 1
                if why:
                    failed[seed] = why
                print(f"[{done}/{len(jobs)}] seed {seed}: {'FAILED' if why else 'finished'} after "
                      f"{(time.perf_counter() - start) / 60:.1f} min", flush=True)
        except KeyboardInterrupt:
            for ref in pending:  # KeyboardInterrupt in each task: its training saves its checkpoint
                ray.cancel(ref)
            ray.wait(list(pending), num_returns=len(pending), timeout=60)
            raise
    finally:
        if started:
            ray.shutdown()
    return failed


def present_bcd_asse(scenario_path: str | None) -> float:
    """The present solver's ASSE on a run's scenario (a suite's shipped result, the cache, or a solve)."""
    from solvers import solve
    from uav_secure_env.cli import load_scenario

    return solve(load_scenario(scenario_path)).asse


def describe_machine() -> str:
    """``benchmarks/machine.py``'s description of this machine, with the torch and SB3 versions."""
    import stable_baselines3
    import torch

    path = ROOT / "benchmarks" / "machine.py"
    if path.is_file():
        spec = importlib.util.spec_from_file_location("_benchmarks_machine", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.describe(torch, stable_baselines3)
    return (f"machine: {platform.processor() or platform.machine()}; {os.cpu_count()} logical CPUs\n"
            f"python {platform.python_version()}, torch {torch.__version__}, "
            f"stable_baselines3 {stable_baselines3.__version__}")


def aggregate(out: Path, runs: Mapping[int, Path], *, command: str = "python train.py --seeds",
              flags: Sequence[str] = (), failed: Mapping[int, str] | None = None, machine: str | None = None,
              bcd_of: Callable[[str | None], float] | None = None, held_out: str | None = None) -> str:
    """Write ``out/seeds.md``, ``out/seeds.json`` and ``out/learning_curves.png`` for the finished ``runs``.

    ``runs`` maps each seed to its run folder (with ``summary.json`` and ``learning_curve.csv``), all of
    one kind: trained on one scenario, or over the distribution and graded on a suite. ``bcd_of`` gives
    the BCD ASSE to grade a scenario path's runs against (None: the paper's; default
    :func:`present_bcd_asse`); ``machine`` defaults to :func:`describe_machine`. With ``held_out`` (a suite
    name, ``"test"`` for ``train.py --seeds --randomize``), the distribution runs' ``best/`` agents are also
    played on that suite and graded against its shipped BCD results (:func:`held_out_grades`): the
    held-out grade, next to the val scores the runs were selected on. Returns the markdown.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    failed = dict(failed or {})
    summaries = {s: _finished(Path(run)) for s, run in sorted(runs.items())}
    unfinished = sorted(s for s, d in summaries.items() if d is None)
    if unfinished:
        raise ValueError(f"aggregate: no {SUMMARY} in the run folders of seed(s) {unfinished}")
    if not summaries:
        raise ValueError("aggregate: no finished run")
    kinds = {"suite" in d for d in summaries.values()}
    if len(kinds) != 1:
        raise ValueError("aggregate: the runs mix training on one scenario with training over the distribution")
    machine = describe_machine() if machine is None else machine
    seeds = list(summaries)
    head = [f"# `{' '.join(['python train.py', *flags])}` over seeds {', '.join(map(str, seeds))}", "", machine, ""]
    if kinds == {True}:
        text, report, y = _suite_report(summaries, runs, head)
        if held_out is not None:
            lines, report["held_out"] = held_out_grades(runs, held_out)
            text += [""] + lines
        ylabel = f"{report['suite']} score (% of BCD, 0 if infeasible)"
        curves = {s: _curve(Path(runs[s]), lambda row: float(row["score"])) for s in seeds}
    else:
        text, report, bcd = _paper_report(summaries, runs, head, bcd_of or present_bcd_asse)
        ylabel = f"ASSE, % of BCD's {bcd:.4f} bps/Hz"
        curves = {s: _curve(Path(runs[s]), lambda row: _paper_point(row, bcd)) for s in seeds}
    for seed, why in failed.items():
        text.append(f"seed {seed}: failed ({why}), not in the table")
    text += ["", f"![learning curves over seeds]({FIGURE})"]
    md = "\n".join(text) + "\n"
    _plot(out / FIGURE, curves, ylabel, head[0][2:])
    atomic_write_text(out / REPORT_MD, md)
    atomic_write_text(out / REPORT_JSON, json.dumps(
        {"machine": machine, "command": command, "train_flags": list(flags), **report,
         "failed": {str(s): why for s, why in failed.items()}}, indent=2) + "\n")
    return md


def _pct(r: float | None) -> str:
    return "n/a" if r is None else f"{100 * r:.1f}"


def _steps(run: Path, summary: dict) -> int:
    """The steps the run's final/ learnt from (its settings), else the run's step budget."""
    try:
        return int(json.loads((run / "final" / "settings.json").read_text())["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError):
        return int(summary["args"]["total_timesteps"])


def _paper_report(summaries: dict, runs: Mapping[int, Path], head: list[str], bcd_of) -> tuple[list, dict, float]:
    scenarios = {d["args"].get("scenario") for d in summaries.values()}
    if len(scenarios) != 1:
        raise ValueError(f"aggregate: the runs were trained on different scenarios ({sorted(map(str, scenarios))})")
    scenario = scenarios.pop()
    bcd = float(bcd_of(scenario))
    # a grade is only given to a feasible plan: an infeasible one is reported with its violations
    ratio = lambda p: p["asse"] / bcd if bcd > 0 and p["feasible"] else None  # noqa: E731
    rows = []
    for seed, d in summaries.items():
        best, final = d["policies"]["best"], d["policies"]["final"]
        rows.append({"seed": seed, "run": str(runs[seed]), "best_asse": best["asse"], "best_ratio": ratio(best),
                     "best_feasible": bool(best["feasible"]), "best_violations": best["violations"],
                     "final_asse": final["asse"], "final_ratio": ratio(final),
                     "final_feasible": bool(final["feasible"]), "final_violations": final["violations"],
                     "scenario": scenario, "bcd_asse": bcd, "bcd_asse_at_training": d["policies"]["bcd"]["asse"],
                     "train_min": d["train_s"] / 60, "steps": _steps(Path(runs[seed]), d)})
    at_training = sorted({round(r["bcd_asse_at_training"], 4) for r in rows})
    then = "" if at_training == [round(bcd, 4)] else \
        f"; the runs trained against {', '.join(f'{b:.4f}' for b in at_training)}"
    lines = head + [f"Graded against BCD's {bcd:.4f} bps/Hz on {scenario or 'the paper scenario'} (the present "
                    f"solver{then}).", "",
                    "| seed | best/ % of BCD | best/ feasible | final % of BCD | final feasible | training (min) "
                    "| steps |",
                    "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {_pct(r['best_ratio'])} | {r['best_feasible']} | {_pct(r['final_ratio'])} | "
                     f"{r['final_feasible']} | {r['train_min']:.1f} | {r['steps']:,} |")
    # the seeds' best/ as one row of the grade table, the seeds in the place of scenarios
    keys = {r["seed"]: f"seed {r['seed']}" for r in rows}
    grade = grade_row({keys[r["seed"]]: r["best_ratio"] for r in rows},
                      {keys[r["seed"]]: r["best_feasible"] for r in rows})
    graded = [r["best_ratio"] for r in rows if r["best_feasible"] and r["best_ratio"] is not None]
    summary = None
    if grade["graded"] >= 2:
        summary = {"n": grade["graded"], "mean": grade["mean_ratio"], "min": grade["worst"]["ratio"],
                   "max": max(graded), "iqm": grade["iqm_ratio"], "iqm_ci_low": grade["iqm_ci"][0],
                   "iqm_ci_high": grade["iqm_ci"][1]}
    lines += ["", f"best/ over the {len(rows)} seeds (a seed's % of BCD only where its best/ is feasible):", "",
              *markdown_table({"best/": grade}, label="agent", over="seed").split("\n")]
    if summary is None:
        lines += ["", f"best/ feasible in {len(graded)} seed(s) of {len(rows)}: too few for statistics over seeds"]
    lines.append("")
    for r in rows:
        if not r["best_feasible"]:
            lines.append(f"seed {r['seed']}: no feasible evaluation; best/ violates {r['best_violations']}")
    report = {"kind": "scenario", "scenario": scenario, "bcd_asse": bcd, "seeds": rows,
              "summary_of": "best_ratio of the seeds whose best/ is feasible",
              "summary": summary, "grade": grade}
    return lines, report, bcd


def _paper_point(row: dict, bcd: float) -> float:
    """A paper-scenario evaluation's ASSE over the present BCD's (the curve's own ratio without an asse column)."""
    if row.get("asse") not in (None, "") and bcd > 0:
        return float(row["asse"]) / bcd
    return float(row["ratio_to_bcd"])


def _suite_report(summaries: dict, runs: Mapping[int, Path], head: list[str]) -> tuple[list, dict, None]:
    suites = {d["suite"] for d in summaries.values()}
    ids = {tuple(sorted(d["policies"]["best"]["ratios"])) for d in summaries.values()}
    if len(suites) != 1 or len(ids) != 1:
        raise ValueError(f"aggregate: the runs were graded on different suites ({sorted(suites)})")
    suite, ids = suites.pop(), list(ids.pop())
    rows = []
    for seed, d in summaries.items():
        best, final = d["policies"]["best"], d["policies"]["final"]
        grade = SuiteGrade(best["ratios"], best["feasible_by_scenario"])
        rows.append({"seed": seed, "run": str(runs[seed]), "suite": suite, "scenarios": len(ids),
                     "best_feasible": int(best["feasible"]), "best_score": best["score"],
                     "best_mean_ratio_feasible": best["mean_ratio_feasible"], "final_feasible": int(final["feasible"]),
                     "final_score": final["score"], "final_mean_ratio_feasible": final["mean_ratio_feasible"],
                     "train_min": d["train_s"] / 60, "steps": _steps(Path(runs[seed]), d), "best_scores": grade.scores,
                     "best_grade": row_of_grade(grade)})
    n = len(ids)
    table = {str(r["seed"]): r["best_grade"] for r in rows}
    extra = {"final/ feasible": {str(r["seed"]): f"{r['final_feasible']}/{n}" for r in rows},
             "final/ score (%)": {str(r["seed"]): _pct(r["final_score"]) for r in rows},
             "training (min)": {str(r["seed"]): f"{r['train_min']:.1f}" for r in rows},
             "steps": {str(r["seed"]): f"{r['steps']:,}" for r in rows}}
    lines = head + [f"Graded on suite {suite} ({n} scenarios) against its BCD results: per seed, best/'s row of the "
                    "grade table, then final/'s feasible plans and score. " + TABLE_NOTE, "",
                    *markdown_table(table, label="seed", order=list(table), extra=extra).split("\n"), ""]
    summary = feasible = None
    if len(rows) >= 2:
        summary = over_seeds([r["best_scores"] for r in rows])
        counts = [r["best_feasible"] for r in rows]
        feasible = {"mean": float(np.mean(counts)), "min": min(counts), "max": max(counts)}
        lines.append(over_seeds_line(f"best/ over {len(rows)} seeds", summary, n) + f"; feasible on "
                     f"{feasible['mean']:.1f} of {n} scenarios on average (min {feasible['min']}, max {feasible['max']})")
    else:
        lines.append("one seed: too few for statistics over seeds")
    report = {"kind": "suite", "suite": suite, "scenario_ids": ids, "seeds": rows,
              "summary_of": "best/ scores per (seed, scenario): the ratio to BCD, 0 for an infeasible plan; mean, "
                            "min and max over the seeds' mean scores, IQM over all, stratified bootstrap CI",
              "summary": summary.to_dict() if summary else None, "feasible": feasible}
    return lines, report, None


def held_out_grades(runs: Mapping[int, Path], suite_name: str | Path) -> tuple[list[str], dict]:
    """Each run's ``best/`` played on every scenario of ``suite_name`` (a shipped suite's name or a suite folder)
    against its BCD results (a shipped suite's shipped ones; a folder's from the solver's cache or solved): per seed the
    feasible count, the mean ratio over the feasible plans, the worst, the score (0 for an infeasible plan) and
    the decision time; then the IQM of the (seed, scenario) scores with its stratified bootstrap 95 % CI."""
    from uav_secure_env.suites import load_suite

    from .agent import TrainedAgent
    from .evaluation import bcd_references, grade_on_suite, left_out_line

    suite = load_suite(suite_name)  # a shipped name or a folder: train.py --test-suite
    bcd, failed = bcd_references(suite.scenarios)  # shipped, cached or solved
    scenarios = {sid: suite.scenarios[sid] for sid in bcd}
    ids = sorted(bcd)
    n = len(ids)
    rows, table = [], {}
    for seed, run in sorted(runs.items()):
        grade = grade_on_suite(TrainedAgent.load(Path(run) / "best"), scenarios, bcd)
        table[str(seed)] = row_of_grade(grade)
        rows.append({"seed": seed, "feasible": grade.n_feasible, "score": grade.score,
                     "mean_ratio_feasible": grade.mean_graded, "worst": list(grade.worst) if grade.worst else None,
                     "scores": grade.scores, "grade": table[str(seed)]})
    lines = [f"Held out: `best/` of each seed on suite {suite.name} ({n} scenarios, never drawn in training), against "
             "its shipped BCD results." + (" " + left_out_line(failed, suite.name) if failed else ""), "",
             *markdown_table(table, label="seed", order=list(table)).split("\n")]
    summary = None
    if len(rows) >= 2:
        summary = over_seeds([r["scores"] for r in rows])
        lines += ["", over_seeds_line(f"{suite.name} over {len(rows)} seeds", summary, n)]
    return lines, {"suite": suite.name, "scenario_ids": ids, "seeds": rows, "bcd_failed": failed,
                   "summary": summary.to_dict() if summary else None}


def _curve(run: Path, value: Callable[[dict], float]) -> tuple[np.ndarray, np.ndarray]:
    """The run's learning curve (steps, value); of several rows at one step count the last (a resumed run's)."""
    points: dict[int, float] = {}
    path = run / "learning_curve.csv"
    text = read_text(path, "learning curve") if path.exists() else ""
    for row in csv.DictReader(io.StringIO(text, newline="")):
        try:
            points[int(row["timesteps"])] = value(row)
        except (KeyError, TypeError, ValueError):
            continue
    steps = np.array(sorted(points), dtype=float)
    return steps, np.array([points[int(s)] for s in steps], dtype=float)


def _band(curves: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray] | None:
    """Steps and the [25, 50, 75] percentiles over seeds, on the steps of every curve within the common range."""
    usable = [(x, y) for x, y in curves.values() if x.size and np.all(np.isfinite(y))]
    if len(usable) < 2:
        return None
    lo, hi = max(x[0] for x, _ in usable), min(x[-1] for x, _ in usable)
    grid = np.unique(np.concatenate([x for x, _ in usable]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    if grid.size == 0:
        return None
    ys = np.array([np.interp(grid, x, y) for x, y in usable])
    return grid, np.percentile(ys, [25, 50, 75], axis=0)


def _plot(path: Path, curves: Mapping[int, tuple[np.ndarray, np.ndarray]], ylabel: str, title: str) -> None:
    """Every seed's curve (thin) and the median with the interquartile band over seeds, written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    try:
        for seed, (x, y) in curves.items():
            if x.size:
                ax.plot(x, 100 * y, lw=0.8, alpha=0.55, label=f"seed {seed}")
        band = _band(curves)
        if band is not None:
            grid, (q1, med, q3) = band
            ax.fill_between(grid, 100 * q1, 100 * q3, color="k", alpha=0.15, lw=0, label="interquartile range")
            ax.plot(grid, 100 * med, color="k", lw=2.0, label="median over seeds")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.set_title(title if len(title) <= 70 else title[:67] + "...", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2 if len(curves) > 6 else 1, loc="best")
        fig.tight_layout()
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fig.savefig(tmp, format="png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
