"""Evaluation reports: every policy on every scenario, graded by score_plan, as JSON, Markdown and PNG.

``write_report(out, scenarios, policies)`` plays each policy for one deterministic episode per
scenario and writes, under ``out``: ``metrics.json``; ``report.md`` (a summary over the scenarios
per policy, the grade table of :mod:`agents.grade_table`: scenarios played, feasible plans, mean, median,
IQM with its 95 % CI and worst ratio to BCD over the feasible ones, score; then one table per scenario:
ASSE by the paper's metric and by the exact expected SE, percent of BCD, each GD's average SSE
against R_min, the worst violation of every constraint, energy used against each budget, decision
time); ``plans/<scenario>/<policy>.json`` (the Plan schema, re-scorable with ``evaluate.py score``);
and figures per scenario (top and 3D views, altitude, per-slot powers, per-slot SSE) plus learning
curves of agent folders that have one.

A policy that cannot be built for a scenario (BCD refusing it, say) is a row with its message, and
the other policies of that scenario are reported without a ratio to BCD; it never ends the report.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Mapping
from typing import Any, Callable

from uav_secure_env import Scenario, baselines
from uav_secure_env.provenance import provenance
from uav_secure_env.outputs import written_whole
from uav_secure_env.scenario import atomic_write_text

from .agent import TrainedAgent, is_partial_folder, plays_k
from .ensemble import EnsembleAgent, load_agent
from .callbacks import LEARNING_CURVE_FILE
from .evaluation import Episode, play
from .figures import save_figure, scenario_figures, suite_figure
from .grade_table import (SLICINGS, TABLE_NOTE, csv_table, markdown_table, row_line, rows_of_metrics, slice_rows,
                          sliced_table)

__all__ = ["PolicySpec", "resolve_policy", "distinct_names", "slug", "write_report", "summarize_policies",
           "summary_table", "ranked", "violations", "describe_violation", "NAMED_PREFIX",
           "REPORT_FILES", "SLICES_FILE",
           "worst_violation_text", "summary_line", "metrics_csv", "summary_csv"]

@dataclass(frozen=True)
class PolicySpec:
    """A policy to evaluate: its report name, how to build it for a scenario, and its agent folder."""

    name: str
    build: Callable[[Scenario], tuple[Any, float]]  # -> (policy, seconds spent planning before the episode)
    folder: Path | None = None
    n_gds: int | None = None  # the K an agent was trained for (None: any scenario)
    k_max: int | None = None  # an agent padded to k_max GDs plays any K up to it (agents.gd_set)
    description: str = ""  # what the policy is (and for an agent, what it was trained on)
    settings: dict[str, Any] | None = None  # an agent's settings (its settings.json; an ensemble's, summed steps)

    def plays(self, n_gds: int) -> bool:
        """Whether the policy plays scenarios of ``n_gds`` GDs (:func:`agents.agent.plays_k`)."""
        return plays_k(n_gds, self.n_gds, self.k_max)


#: the prefix that names a policy where a folder of the same name exists (``named:bcd`` beside ``./bcd``)
NAMED_PREFIX = "named:"


def resolve_policy(text: str, trust_pickle: bool = False) -> PolicySpec:
    """A baseline of the registry (:mod:`uav_secure_env.baselines`: ``bcd``, ``fuoj``, ``ujnp``, ``uj2d``,
    ``heuristic``, ``tour``, ``tour-climb``, ``random`` and any registered since) or a saved agent folder.

    A folder is loaded from its weights-only files (:mod:`agents.weights`), SB3's ``model.zip`` only with
    ``trust_pickle``. A path stays a path: text with a ``/`` (``./bcd``, ``runs/a/best``) is always a folder. A bare
    name that is both a baseline and a folder here is an error that says how to write each (``./bcd``,
    ``named:bcd``).
    """
    known = baselines.names()
    if text.startswith(NAMED_PREFIX):
        text = text[len(NAMED_PREFIX):]
        if text not in known:
            raise ValueError(f"policy {NAMED_PREFIX}{text}: {text!r} is not one of {list(known)}")
    elif text in known and Path(text).exists():
        raise ValueError(f"policy {text!r}: names both the policy {text} and the folder ./{text}; write ./{text} "
                         f"for the folder or {NAMED_PREFIX}{text} for the policy")
    elif text not in known:
        return _agent_spec(text, trust_pickle)
    baseline = baselines.get(text)
    return PolicySpec(text, baseline.build, description=baseline.description)


def _agent_spec(text: str, trust_pickle: bool = False) -> PolicySpec:
    """A saved agent folder as a policy, named after the folder (``ppo:best`` for a run's best/ or final/)."""
    folder = Path(text)
    if not folder.is_dir() and not is_partial_folder(folder):
        raise ValueError(f"policy {text!r}: not a folder and not one of {list(baselines.names())}")
    agent = load_agent(folder, trust_pickle)
    generic = folder.name in ("best", "final", "latest") or folder.name in baselines.names()  # never a baseline's name
    name = f"{agent.settings.get('algo', 'agent')}:{folder.name}" if generic else folder.name

    def build(scenario: Scenario, a=agent):
        if not a.plays(scenario.n_gds):
            raise ValueError(f"policy {text}: {_plays_text(a.scenario.n_gds, a.k_max)}, the scenario has K = "
                             f"{scenario.n_gds}")
        return a, 0.0

    return PolicySpec(name, build, folder, agent.scenario.n_gds, agent.k_max,
                      _training(agent, folder), agent.settings)


def _plays_text(n_gds: int, k_max: int | None) -> str:
    """What K an agent plays, for an error."""
    if k_max is not None:
        return f"padded to k_max = {k_max} GDs, it plays scenarios of 1 to {k_max} GDs"
    return f"trained for K = {n_gds} GDs; an agent plays only scenarios with its K"


def _training(agent: TrainedAgent | EnsembleAgent, folder: Path) -> str:
    """What an agent folder holds: algorithm, steps, the scenarios it was trained on and its environment settings
    (for an ensemble: how many members, their seeds and their steps together)."""
    from uav_secure_env import EnvConfig
    from uav_secure_env.randomizer import fingerprint

    s = agent.settings
    ensemble = ""
    if isinstance(agent, EnsembleAgent):
        seeds = ", ".join(str(m.get("seed", "?")) for m in s["members"])
        ensemble = f" ensemble of {len(agent.members)} (seeds {seeds}; the mean of their deterministic actions):"
    steps = s.get("num_timesteps")
    if s.get("randomize") and s.get("wide"):
        trained_on = (f"the wide scenario distribution ScenarioRandomizer.wide(), K from 2 to 8 padded to "
                      f"{s.get('k_max')} (selected on the {s.get('val_suite', 'val-wide')} suite)")
    elif s.get("randomize"):
        trained_on = "the scenario distribution ScenarioRandomizer() (selected on the val suite)"
    elif agent.scenario == Scenario.paper_default():
        trained_on = "the paper's default scenario (Table III)"
    else:
        k, layout = agent.scenario.n_gds, fingerprint(agent.scenario)
        trained_on = f"one scenario (its scenario.json: K = {k}, layout {layout})"
    config = agent.env_config or EnvConfig()
    changed = {k: v for k, v in dataclasses.asdict(config).items() if v != getattr(EnvConfig(), k)}
    env = ", ".join(f"{k}={v}" for k, v in changed.items()) or "the default"
    count = "" if not isinstance(steps, int) else f", {steps:,} steps"
    return (f"agent {folder}:{ensemble} {str(s.get('algo', '?')).upper()}{count}{' in all' if ensemble else ''}, "
            f"trained on {trained_on}; environment: {env}")


def distinct_names(specs: list[PolicySpec]) -> list[PolicySpec]:
    """The policies under names that differ: agents of one name (``runs/a/best``, ``runs/b/best``) are named by as
    many parent folders as it takes (``ppo:a/best``, ``ppo:b/best``); the same policy given twice is an error."""
    folders = [None if s.folder is None else s.folder.resolve() for s in specs]
    keys = [s.name if f is None else f for s, f in zip(specs, folders)]
    twice = next((k for k in keys if keys.count(k) > 1), None)
    if twice is not None:
        raise ValueError(f"POLICY: {twice} is given twice")
    out = list(specs)
    for depth in range(2, max((len(f.parts) for f in folders if f is not None), default=1) + 1):
        names = [s.name for s in out]
        if len(set(names)) == len(names):
            break
        for i, spec in enumerate(specs):
            if folders[i] is not None and names.count(names[i]) > 1:
                head = spec.name.rpartition(":")[0]
                tail = "/".join(folders[i].parts[-depth:])
                out[i] = dataclasses.replace(spec, name=f"{head}:{tail}" if head else tail)
    return out


def _energy(scenario: Scenario, score) -> dict[str, dict[str, float]]:
    c = score.constraints
    return {f"{d}_{u}": {"used_w": c[f"propulsion_{d}_{u}"].value, "budget_w": c[f"propulsion_{d}_{u}"].limit}
            for u in "uj" for d in ("hor", "ver")}


def _ratio(value: float, reference: float) -> float | None:
    """``value / reference``, or None (JSON null, "n/a" in the table) when BCD's ASSE is zero."""
    return value / reference if reference > 0 else None


def violations(score) -> list[dict[str, Any]]:
    """Every violated constraint of a plan, worst first: by the excess as a fraction of the limit (the start and
    end points, whose limit is 0 m, first)."""
    rows = [{"constraint": name, "equation": c.equation, "sense": c.sense, "value": c.value, "limit": c.limit,
             "unit": c.unit, "excess": c.excess, "excess_fraction": c.excess_fraction}
            for name, c in score.constraints.items() if not c.satisfied]
    return sorted(rows, key=lambda r: -(float("inf") if r["excess_fraction"] is None else r["excess_fraction"]))


def describe_violation(v: dict[str, Any]) -> str:
    """One violation in words and units: ``interference 4.47e-11 W > 3.16e-11 W (41.4 % over)``, ``r_min 0.15
    bps/Hz < 0.3 bps/Hz (48.5 % short)``."""
    past, word = (">", "over") if v["sense"] == "<=" else ("<", "short")
    share = "" if v["excess_fraction"] is None else f" ({100 * v['excess_fraction']:.1f} % {word})"
    return f"{v['constraint']} {v['value']:.4g} {v['unit']} {past} {v['limit']:.4g} {v['unit']}{share}"


def worst_violation_text(m: dict[str, Any]) -> str:
    """A played policy's worst violation in words and units, and how many more there are ("none" if feasible)."""
    if m["worst_violation"] is None:
        return "none"
    more = len(m["violations"]) - 1
    return describe_violation(m["worst_violation"]) + (f" and {more} more" if more else "")


def _metrics(scenario: Scenario, ep: Episode, planning_s: float, bcd: Episode | None,
             planning_source: str = "solved") -> dict[str, Any]:
    """One policy on one scenario. A ratio to BCD is only given to a feasible plan, against a feasible BCD plan.

    ``planning_source`` says whether a solver's plan was solved now or reused ("cache", "shipped"), in which case
    ``planning_s`` is the time of the solve that made it, not time spent in this run.
    """
    s = ep.score
    graded = bcd is not None and s.feasible and bcd.score.feasible
    found = violations(s)
    return {"status": "ok", "asse": s.asse, "asse_exact": s.asse_exact, "return": ep.episode_return,
            "feasible": s.feasible,
            "ratio_to_bcd": _ratio(s.asse, bcd.score.asse) if graded else None,
            "ratio_to_bcd_exact": _ratio(s.asse_exact, bcd.score.asse_exact) if graded else None,
            "gd_sse": s.gd_sse.tolist(), "r_min": scenario.r_min_bps_hz, "violations": found,
            "worst_violation": found[0] if found else None, "energy": _energy(scenario, s),
            "decision_s": planning_s + ep.decision_s, "planning_s": planning_s, "planning_source": planning_source,
            "base_plan_s": ep.base_plan_s, "predict_s": ep.decision_s - ep.base_plan_s}


def ranked(rows: dict[str, dict[str, Any]]) -> list[str]:
    """Policy names in report order: feasible plans by ASSE (best first), then infeasible ones (least violated
    first), then the policies that failed to plan."""
    def key(name):
        m = rows[name]
        if m["status"] != "ok":
            return (2, 0.0)
        if m["feasible"]:
            return (0, -m["asse"])
        worst = m["worst_violation"]["excess_fraction"]
        return (1, float("inf") if worst is None else worst)

    return sorted(rows, key=key)


def _table(scenario_name: str, rows: dict[str, dict[str, Any]]) -> str:
    lines = [f"## Scenario `{scenario_name}`", "",
             "Feasible plans first, by ASSE; then infeasible plans, which get no % of BCD, with their worst "
             "violation; propulsion is the average power over the flight against its budget.", "",
             "| rank | policy | ASSE (bps/Hz) | % of BCD | exact-SE ASSE | % of BCD (exact) "
             "| per-GD SSE (R_min), bps/Hz "
             "| feasible | worst violation | average propulsion power / budget (W): U hor, U ver, J hor, J ver "
             "| decision time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for rank, name in enumerate(ranked(rows), 1):
        m = rows[name]
        if m["status"] != "ok":
            lines.append(f"| - | {name} | failed: {m['message']} |" + " |" * 8)
            continue
        pct, pct_x = (("n/a" if r is None else f"{100 * r:.1f}") for r in (m["ratio_to_bcd"], m["ratio_to_bcd_exact"]))
        gds = ", ".join(f"{v:.2f}" for v in m["gd_sse"]) + f" ({m['r_min']})"
        worst = worst_violation_text(m)
        energy = ", ".join(f"{e['used_w']:.1f}/{e['budget_w']:.0f}" for e in m["energy"].values())
        source = m.get("planning_source", "solved")
        reused = "" if source == "solved" else f" ({source} result; the time of its solve)"
        decision = f"{m['decision_s']:.3f}{reused}"
        lines.append(f"| {rank} | {name} | {m['asse']:.4f} | {pct} | {m['asse_exact']:.4f} | {pct_x} | {gds} "
                     f"| {m['feasible']} | {worst} | {energy} | {decision} |")
    return "\n".join(lines)


def _curve_of(spec: PolicySpec) -> Path | None:
    """An agent folder's learning curve: inside it (a shipped agent), or next to it (a run's best/ and final/)."""
    if spec.folder is None:
        return None
    return next((c for c in (spec.folder / LEARNING_CURVE_FILE, spec.folder.parent / LEARNING_CURVE_FILE)
                 if c.is_file()), None)


def _learning_curve(out: Path, spec: PolicySpec, curve: Path) -> str | None:
    rows = _read_curve(curve)
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["timesteps"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, [r["ratio_to_bcd"] * 100 for r in rows], "-o", ms=3, label="ASSE, % of BCD")
    feasible = [r["feasible"] for r in rows]
    ax.scatter([s for s, f in zip(steps, feasible) if not f],
               [r["ratio_to_bcd"] * 100 for r, f in zip(rows, feasible) if not f], c="tab:red", zorder=3,
               label="infeasible plan")
    ax.axhline(100, c="k", lw=0.8, ls="--", label="BCD")
    ax.set(xlabel="environment steps", ylabel="ASSE (% of BCD)", title=f"Learning curve: {spec.name}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out / f"learning_curve_{slug(spec.name)}.png")


def _read_curve(curve: Path) -> list[dict[str, Any]]:
    """The learning curve's rows; rows a crash or a hand edit left malformed are skipped, not fatal."""
    rows = []
    try:
        with open(curve, newline="", encoding="utf-8") as fh:
            for r in csv.DictReader(fh):
                try:
                    rows.append({"timesteps": int(r["timesteps"]), "ratio_to_bcd": float(r["ratio_to_bcd"]),
                                 "feasible": r["feasible"] == "True"})
                except (KeyError, TypeError, ValueError):
                    continue
    except (OSError, UnicodeDecodeError, csv.Error):
        return []
    return rows


def slug(text: str) -> str:
    """A name for files and folders: letters, digits, - and _ kept, anything else as _."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def _failed(message: str) -> dict[str, Any]:
    return {"status": "failed", "message": message, "feasible": False, "ratio_to_bcd": None,
            "ratio_to_bcd_exact": None}


def summarize_policies(metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per policy over the scenarios, the grade table's row (:func:`agents.grade_table.rows_of_metrics`): played,
    failed, feasible, and the mean, median, IQM with its 95 % CI and worst ratio to BCD of the feasible plans on
    scenarios BCD solved; ``score`` is the mean over every scenario with 0 for an infeasible plan."""
    return rows_of_metrics(metrics)


def summary_line(name: str, m: dict[str, Any], over: str | None = None) -> str:
    """One policy's summary in one line (:func:`agents.grade_table.row_line`)."""
    return row_line(name, m, over)


def summary_table(summary: dict[str, dict[str, Any]]) -> str:
    """The report's summary section: the grade table (:func:`agents.grade_table.markdown_table`) of every policy."""
    return "\n".join(["## Summary over the scenarios", "", TABLE_NOTE + " Policies in order of feasible plans, then "
                      "score.", "", markdown_table(summary)])


def _slices_section(slices: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    """The report's tables by K and by Gamma bin (where the scenarios have more than one), as lines."""
    lines = []
    for name, sliced in slices.items():
        column = SLICINGS[name][0]
        lines += [f"## By {column}", "", f"The summary's rows over the scenarios of each {column}"
                  + (" bin (10 dB wide)" if name == "gamma" else "") + f" (also in `{SLICES_FILE}`).", "",
                  sliced_table(sliced, column), ""]
    return lines


def _policies_section(specs: list[PolicySpec]) -> str:
    lines = ["## Policies", ""] + [f"- **{s.name}**: {s.description or 'a policy'}" for s in specs]
    return "\n".join(lines)


def _provenance_section(info: dict[str, Any]) -> str:
    v = ", ".join(f"{k} {val}" for k, val in info["versions"].items())
    m = info["machine"]
    return "\n".join(["## Provenance", "",
                      f"Made {info['date_utc']} from commit {info['commit']} on {m['cpu']} ({m['logical_cpus']} "
                      f"logical CPUs, {m['system']}); {v}. Floats through torch, BLAS or a solver differ in their "
                      "last digits between machines: bit-exact figures are a same-machine, same-build promise only."])


#: the files write_report writes at the top of its folder (besides figures, plans/ and animations/)
REPORT_FILES = ("report.md", "metrics.json", "summary.json", "provenance.json", "metrics.csv", "summary.csv")
#: the slices' rows (by K, by Gamma bin: agents.grade_table.slice_rows), written where the scenarios differ in one
SLICES_FILE = "slices.json"
#: metrics.csv's columns, one row per scenario and policy (summary.csv's are agents.grade_table.CSV_COLUMNS)
METRICS_COLUMNS = ("scenario", "policy", "status", "feasible", "asse", "asse_exact", "ratio_to_bcd",
                   "ratio_to_bcd_exact", "bcd_asse", "return", "worst_violation", "violations", "decision_s",
                   "planning_s", "planning_source", "base_plan_s", "predict_s", "message")


def _csv_text(columns: tuple[str, ...], rows: list[dict[str, Any]]) -> str:
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows([{k: ("" if r.get(k) is None else r.get(k)) for k in columns} for r in rows])
    return buf.getvalue()


def metrics_csv(metrics: dict[str, Any]) -> str:
    """metrics.json as CSV: one row per scenario and policy (the worst violation in words, the count of the rest)."""
    rows = []
    for tag, data in metrics.items():
        for name, m in data["policies"].items():
            ok = m["status"] == "ok"
            rows.append({**{k: m.get(k) for k in METRICS_COLUMNS if k in m and k not in ("violations",
                                                                                       "worst_violation")},
                         "scenario": tag, "policy": name, "bcd_asse": data["bcd_asse"],
                         "worst_violation": (worst_violation_text(m) if ok and not m["feasible"] else None),
                         "violations": len(m["violations"]) if ok else None})
    return _csv_text(METRICS_COLUMNS, rows)


def summary_csv(summary: dict[str, dict[str, Any]]) -> str:
    """summary.json as CSV: one row per policy, in the summary's order (:func:`agents.grade_table.csv_table`)."""
    return csv_table(summary)


def write_report(out: str | os.PathLike, scenarios: dict[str, Scenario], specs: list[PolicySpec],
                 seed: int = 0, figures: bool = True, animate: bool = False,
                 inputs: Mapping[str, str | os.PathLike | None] | None = None) -> dict[str, Any]:
    """Evaluate every policy on every scenario and write the report folder; returns the metrics.

    ``figures=False`` skips the per-scenario figures (for suites of many scenarios; the figure of the ratios'
    distribution over several scenarios is always drawn); ``animate`` writes a GIF per policy and scenario
    into ``animations/``. The folder is written whole (:func:`uav_secure_env.outputs.written_whole`): it replaces
    an earlier report there only once complete, is never an input (the agents' folders, ``inputs``: the caller's
    scenario files and suite) and never another kind of output; a second run writing it at once is refused.
    """
    for spec in specs:  # before any work: an agent plays only scenarios with the K it was trained for
        for tag, scenario in scenarios.items():
            if not spec.plays(scenario.n_gds):
                raise ValueError(f"policy {spec.folder or spec.name}: {_plays_text(spec.n_gds, spec.k_max)}, scenario "
                                 f"{tag} has K = {scenario.n_gds}")
    inputs = {**{f"POLICY {s.folder}": s.folder for s in specs if s.folder is not None}, **(inputs or {})}
    with written_whole(out, "report", inputs=inputs) as tmp:
        return _write_report(tmp, scenarios, specs, seed, figures, animate)


def _write_report(out: Path, scenarios: dict[str, Scenario], specs: list[PolicySpec], seed: int, figures: bool,
                  animate: bool) -> dict[str, Any]:
    """:func:`write_report`'s work, with ``out`` held."""
    from solvers.bcd import SolverError

    metrics: dict[str, Any] = {}
    sections, pictures = [], []
    emphasis = [s.name for s in specs if s.folder is not None] + ["bcd"]  # the agents against BCD
    animations: list[str] = []
    for tag, scenario in scenarios.items():
        episodes: dict[str, Episode] = {}
        planning: dict[str, float] = {}
        sources: dict[str, str] = {}
        failures: dict[str, str] = {}
        for spec in specs:
            start = time.perf_counter()
            try:
                policy, planning_s = spec.build(scenario)
            except SolverError as exc:  # this scenario's row says so; the report goes on
                failures[spec.name] = str(exc)
                continue
            planning[spec.name] = planning_s if planning_s else time.perf_counter() - start
            sources[spec.name] = getattr(getattr(policy, "result", None), "source", "solved")  # a reused solve?
            episodes[spec.name] = play(policy, scenario, seed=seed)
        bcd_ep, bcd_failure = episodes.get("bcd"), failures.get("bcd")
        if bcd_ep is None and bcd_failure is None:  # BCD is the reference even when not one of the policies
            try:
                bcd_ep = play(resolve_policy("bcd").build(scenario)[0], scenario, seed=seed)
            except SolverError as exc:
                bcd_failure = str(exc)
        rows = {}
        for spec in specs:
            rows[spec.name] = (_failed(failures[spec.name]) if spec.name in failures
                               else _metrics(scenario, episodes[spec.name], planning[spec.name], bcd_ep,
                                             sources[spec.name]))
        metrics[tag] = {"bcd_asse": None if bcd_ep is None else bcd_ep.score.asse, "policies": rows,
                        **({"bcd_failed": bcd_failure} if bcd_ep is None else {})}
        for name, ep in episodes.items():
            ep.plan.save(out / "plans" / slug(tag) / f"{slug(name)}.json", scenario)
        if figures and episodes:
            pictures += scenario_figures(out, slug(tag), scenario, episodes, emphasis)
        if animate:
            from .animation import animate as write_animation

            for name, ep in episodes.items():
                path = write_animation(out / "animations" / f"{slug(tag)}_{slug(name)}.gif", scenario, ep,
                                       f"{name} on {tag}")
                animations.append(str(path.relative_to(out)))
        sections.append(_table(tag, rows))
    drawn = set()
    for spec in specs:  # one figure per curve: a run's best/ and final/ share theirs
        curve = _curve_of(spec)
        if curve is not None and curve.resolve() not in drawn:
            drawn.add(curve.resolve())
            name = _learning_curve(out, spec, curve)
            if name:
                pictures.append(name)
    summary = summarize_policies(metrics)
    slices = {name: slice_rows(metrics, scenarios, name) for name in SLICINGS}
    slices = {name: rows for name, rows in slices.items() if len(rows) > 1}  # only where the scenarios differ
    if len(metrics) > 1:  # the distribution over the scenarios, whatever ``figures`` says
        names = list(summary)
        pictures.insert(0, suite_figure(
            out, {n: {t: d["policies"][n]["ratio_to_bcd"] for t, d in metrics.items() if n in d["policies"]}
                  for n in names},
            {n: {t: bool(d["policies"][n]["feasible"]) for t, d in metrics.items() if n in d["policies"]}
             for n in names}))
    info = provenance()
    text = "\n".join(["# Evaluation report", "",
                      "One deterministic episode per policy and scenario, graded by `score_plan`; plans are in "
                      "`plans/`, each with its scenario (re-score with `python evaluate.py score --plan ...`).", "",
                      summary_table(summary), ""] + _slices_section(slices) + [_policies_section(specs), ""]
                     + [s + "\n" for s in sections] + ["## Figures", ""] + [f"![{f}]({f})" for f in pictures]
                     + ([] if not animations else ["", "## Animations", ""] + [f"- [{a}]({a})" for a in animations])
                     + ["", _provenance_section(info)])
    provenance_data = {**info, "policies": {s.name: s.description for s in specs}}
    if slices:
        atomic_write_text(out / SLICES_FILE, json.dumps(slices, indent=2) + "\n")
    for name, content in zip(REPORT_FILES, (text + "\n", json.dumps(metrics, indent=2) + "\n",
                                            json.dumps(summary, indent=2) + "\n",
                                            json.dumps(provenance_data, indent=2) + "\n", metrics_csv(metrics),
                                            summary_csv(summary))):
        atomic_write_text(out / name, content)
    return metrics
