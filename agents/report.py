"""Evaluation reports: every policy on every scenario, graded by score_plan, as JSON, Markdown and PNG.

``write_report(out, scenarios, policies)`` plays each policy for one deterministic episode per
scenario and writes, under ``out``: ``metrics.json``; ``report.md`` (a summary over the scenarios
per policy: scenarios played, feasible plans, mean and worst ratio to BCD over the feasible ones;
then one table per scenario:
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
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from uav_secure_env import PlanPolicy, Scenario, straight_line_plan
from uav_secure_env.policies import tour_plan
from uav_secure_env.rendering import draw_scene
from uav_secure_env.scenario import atomic_write_text

from .agent import TrainedAgent, is_partial_folder
from .callbacks import LEARNING_CURVE_FILE
from .evaluation import Episode, SuiteGrade, play

__all__ = ["PolicySpec", "resolve_policy", "write_report", "summarize_policies", "SOLVER_POLICIES", "NAMED_POLICIES"]

SOLVER_POLICIES = ("bcd", "fuoj", "ujnp", "uj2d")
NAMED_POLICIES = SOLVER_POLICIES + ("heuristic", "tour", "random")
_SCHEME = {"bcd": "proposed", "fuoj": "fuoj", "ujnp": "ujnp", "uj2d": "uj2d"}


class RandomPolicy:
    """Uniform random actions from a seeded generator (a floor for every other policy)."""

    def __init__(self, scenario: Scenario, seed: int = 0):
        from uav_secure_env.actions import action_size

        self._rng = np.random.default_rng(seed)
        self._size = action_size(scenario.n_gds)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self._rng.uniform(-1.0, 1.0, self._size).astype(np.float32), state


@dataclass(frozen=True)
class PolicySpec:
    """A policy to evaluate: its report name, how to build it for a scenario, and its agent folder."""

    name: str
    build: Callable[[Scenario], tuple[Any, float]]  # -> (policy, seconds spent planning before the episode)
    folder: Path | None = None
    n_gds: int | None = None  # the K an agent was trained for (None: any scenario)


def resolve_policy(text: str) -> PolicySpec:
    """``bcd``, ``fuoj``, ``ujnp``, ``uj2d``, ``heuristic`` (straight line), ``tour`` (the loitering GD tour of
    :func:`~uav_secure_env.policies.tour_plan`), ``random``, or a saved agent folder."""
    if text in SOLVER_POLICIES:
        def build(scenario: Scenario, scheme=_SCHEME[text]):
            from solvers import BCDPolicy, SolverSettings, solve

            result = solve(scenario, SolverSettings(scheme=scheme))  # a suite's scenario: its shipped result
            return BCDPolicy(result), float(result.timings["total_s"])

        return PolicySpec(text, build)
    if text == "heuristic":
        return PolicySpec(text, lambda s: (PlanPolicy(s, straight_line_plan(s)), 0.0))
    if text == "tour":  # the loitering GD tour, built in milliseconds (the residual agents' base)
        def build_tour(scenario: Scenario):
            start = time.perf_counter()
            plan = tour_plan(scenario)
            return PlanPolicy(scenario, plan), time.perf_counter() - start

        return PolicySpec(text, build_tour)
    if text == "random":
        return PolicySpec(text, lambda s: (RandomPolicy(s), 0.0))
    folder = Path(text)
    if not folder.is_dir() and not is_partial_folder(folder):
        raise ValueError(f"policy {text!r}: not a folder and not one of {list(NAMED_POLICIES)}")
    agent = TrainedAgent.load(folder)
    name = f"{agent.settings.get('algo', 'agent')}:{folder.name}" if folder.name in ("best", "final", "latest") \
        else folder.name

    def build(scenario: Scenario, a=agent):
        if scenario.n_gds != a.scenario.n_gds:
            raise ValueError(f"policy {text}: trained for K = {a.scenario.n_gds} GDs, the scenario has K = "
                             f"{scenario.n_gds}; an agent plays only scenarios with its K")
        return a, 0.0

    return PolicySpec(name, build, folder, agent.scenario.n_gds)


def _energy(scenario: Scenario, score) -> dict[str, dict[str, float]]:
    c = score.constraints
    return {f"{d}_{u}": {"used_w": c[f"propulsion_{d}_{u}"].value, "budget_w": c[f"propulsion_{d}_{u}"].limit}
            for u in "uj" for d in ("hor", "ver")}


def _ratio(value: float, reference: float) -> float | None:
    """``value / reference``, or None (JSON null, "n/a" in the table) when BCD's ASSE is zero."""
    return value / reference if reference > 0 else None


def _metrics(scenario: Scenario, ep: Episode, planning_s: float, bcd: Episode | None) -> dict[str, Any]:
    s = ep.score
    worst = {name: max(0.0, -c.slack) for name, c in s.constraints.items()}
    return {"status": "ok", "asse": s.asse, "asse_exact": s.asse_exact, "return": ep.episode_return,
            "feasible": s.feasible,
            "ratio_to_bcd": None if bcd is None else _ratio(s.asse, bcd.score.asse),
            "ratio_to_bcd_exact": None if bcd is None else _ratio(s.asse_exact, bcd.score.asse_exact),
            "gd_sse": s.gd_sse.tolist(), "r_min": scenario.r_min_bps_hz, "violations": s.violations,
            "worst_violation": worst, "energy": _energy(scenario, s),
            "decision_s": planning_s + ep.decision_s, "planning_s": planning_s, "predict_s": ep.decision_s}


def _table(scenario_name: str, rows: dict[str, dict[str, Any]]) -> str:
    lines = [f"## Scenario `{scenario_name}`", "",
             "| policy | ASSE (bps/Hz) | % of BCD | exact-SE ASSE | % of BCD (exact) | per-GD SSE (R_min) | feasible | "
             "worst violations | energy used / budget (W): U hor, U ver, J hor, J ver | decision time (s) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in rows.items():
        if m["status"] != "ok":
            lines.append(f"| {name} | failed: {m['message']} |" + " |" * 8)
            continue
        pct, pct_x = (("n/a" if r is None else f"{100 * r:.1f}") for r in (m["ratio_to_bcd"], m["ratio_to_bcd_exact"]))
        gds = ", ".join(f"{v:.2f}" for v in m["gd_sse"]) + f" ({m['r_min']})"
        viol = ", ".join(f"{k} {v:.3g}" for k, v in m["violations"].items()) or "none"
        energy = ", ".join(f"{e['used_w']:.1f}/{e['budget_w']:.0f}" for e in m["energy"].values())
        lines.append(f"| {name} | {m['asse']:.4f} | {pct} | {m['asse_exact']:.4f} | {pct_x} | {gds} | {m['feasible']} "
                     f"| {viol} | {energy} | {m['decision_s']:.3f} |")
    return "\n".join(lines)


def _figures(out: Path, tag: str, scenario: Scenario, episodes: dict[str, Episode]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    t = np.arange(1, scenario.n_slots + 1) * scenario.slot_s
    gd, e = scenario.gd_xy, scenario.e_track
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    # top view and 3D view
    fig = plt.figure(figsize=(13, 5.5))
    top = fig.add_subplot(1, 2, 1)
    view = fig.add_subplot(1, 2, 2, projection="3d")
    draw_scene(top, scenario, "Top view (U solid, J dotted)")
    view.scatter(gd[:, 0], gd[:, 1], 0, marker="^", c="tab:green")
    view.scatter(*scenario.pu_xy, 0, marker="*", c="tab:purple", s=80)
    view.plot(e[:, 0], e[:, 1], e[:, 2], "--", c="tab:red", lw=1)
    for i, (name, ep) in enumerate(episodes.items()):
        col = colors[i % len(colors)]
        for pos, style, who in ((ep.plan.u, "-", "U"), (ep.plan.j, ":", "J")):
            top.plot(pos[:, 0], pos[:, 1], style, c=col, lw=1.3, label=f"{name} {who}")
            view.plot(pos[:, 0], pos[:, 1], pos[:, 2], style, c=col, lw=1.1)
    top.legend(fontsize=7, loc="best")
    view.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title="3D view")
    files.append(_save(fig, out / f"{tag}_trajectories.png"))
    # altitude, powers, SSE over time
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), sharex=True)
    for i, (name, ep) in enumerate(episodes.items()):
        col = colors[i % len(colors)]
        axes[0, 0].plot(t, ep.plan.u[:, 2], "-", c=col, label=f"{name} U")
        axes[0, 0].plot(t, ep.plan.j[:, 2], ":", c=col, label=f"{name} J")
        axes[0, 1].step(t, np.where(ep.plan.schedule >= 0, ep.plan.p_gd, 0.0), where="mid", c=col, label=name)
        axes[1, 0].step(t, ep.plan.p_j, where="mid", c=col, label=name)
        axes[1, 1].plot(t, ep.score.slots["sse"], "-o", ms=2.5, c=col, label=name)
    axes[0, 0].set(ylabel="altitude (m)", title="Altitude (U solid, J dotted)")
    axes[0, 1].set(ylabel="power (W)", title="Scheduled GD's transmit power")
    axes[1, 0].set(xlabel="time (s)", ylabel="power (W)", title="J's jamming power")
    axes[1, 1].set(xlabel="time (s)", ylabel="SSE (bps/Hz)", title="Per-slot secrecy SE (paper's bound)")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    files.append(_save(fig, out / f"{tag}_time_series.png"))
    return files


def _learning_curve(out: Path, spec: PolicySpec) -> str | None:
    if spec.folder is None:
        return None
    # a shipped agent keeps its curve inside its folder; a run's best/ or final/ next to it
    curve = next((c for c in (spec.folder / LEARNING_CURVE_FILE, spec.folder.parent / LEARNING_CURVE_FILE)
                  if c.is_file()), None)
    if curve is None:
        return None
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
    return _save(fig, out / f"learning_curve_{_slug(spec.name)}.png")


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


def _save(fig, path: Path) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path.name


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def _failed(message: str) -> dict[str, Any]:
    return {"status": "failed", "message": message, "feasible": False, "ratio_to_bcd": None,
            "ratio_to_bcd_exact": None}


def summarize_policies(metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per policy over the scenarios: played, failed, feasible, and the ratio to BCD of the feasible plans.

    A ratio is only given to a feasible plan on a scenario BCD solved: ``mean_ratio`` and ``worst`` (the
    lowest ratio, with its scenario) are over those; the infeasible ones are counted apart.
    """
    names = list(dict.fromkeys(name for data in metrics.values() for name in data["policies"]))
    out = {}
    for name in names:
        rows = {tag: data["policies"][name] for tag, data in metrics.items() if name in data["policies"]}
        grade = SuiteGrade({tag: m["ratio_to_bcd"] for tag, m in rows.items()},
                           {tag: bool(m["feasible"]) for tag, m in rows.items()})
        out[name] = {"scenarios": len(rows), "failed": sum(m["status"] != "ok" for m in rows.values()),
                     "feasible": grade.n_feasible, "graded": len(grade.graded), "mean_ratio": grade.mean_graded,
                     "worst": None if grade.worst is None else {"scenario": grade.worst[0], "ratio": grade.worst[1]}}
    return out


def _summary_table(summary: dict[str, dict[str, Any]]) -> str:
    lines = ["## Summary over the scenarios", "",
             "Ratios to BCD are over the feasible plans on scenarios BCD solved (a grade is only given to a "
             "feasible plan).", "",
             "| policy | scenarios | feasible | failed | mean % of BCD | worst % of BCD (scenario) |",
             "|---|---|---|---|---|---|"]
    for name, m in summary.items():
        mean = "n/a" if m["mean_ratio"] is None else f"{100 * m['mean_ratio']:.1f}"
        worst = "n/a" if m["worst"] is None else f"{100 * m['worst']['ratio']:.1f} ({m['worst']['scenario']})"
        lines.append(f"| {name} | {m['scenarios']} | {m['feasible']} | {m['failed']} | {mean} | {worst} |")
    return "\n".join(lines)


def write_report(out: str | os.PathLike, scenarios: dict[str, Scenario], specs: list[PolicySpec],
                 seed: int = 0, figures: bool = True) -> dict[str, Any]:
    """Evaluate every policy on every scenario and write the report folder; returns the metrics.

    ``figures=False`` skips the per-scenario figures (for suites of many scenarios).
    """
    from solvers.bcd import SolverError

    for spec in specs:  # before any work: an agent plays only scenarios with the K it was trained for
        for tag, scenario in scenarios.items():
            if spec.n_gds is not None and spec.n_gds != scenario.n_gds:
                raise ValueError(f"policy {spec.folder or spec.name}: trained for K = {spec.n_gds} GDs, scenario "
                                 f"{tag} has K = {scenario.n_gds}; an agent plays only scenarios with its K")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, Any] = {}
    sections, pictures = [], []
    for tag, scenario in scenarios.items():
        episodes: dict[str, Episode] = {}
        planning: dict[str, float] = {}
        failures: dict[str, str] = {}
        for spec in specs:
            start = time.perf_counter()
            try:
                policy, planning_s = spec.build(scenario)
            except SolverError as exc:  # this scenario's row says so; the report goes on
                failures[spec.name] = str(exc)
                continue
            planning[spec.name] = planning_s if planning_s else time.perf_counter() - start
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
                               else _metrics(scenario, episodes[spec.name], planning[spec.name], bcd_ep))
        metrics[tag] = {"bcd_asse": None if bcd_ep is None else bcd_ep.score.asse, "policies": rows,
                        **({"bcd_failed": bcd_failure} if bcd_ep is None else {})}
        for name, ep in episodes.items():
            ep.plan.save(out / "plans" / _slug(tag) / f"{_slug(name)}.json")
        if figures and episodes:
            pictures += _figures(out, _slug(tag), scenario, episodes)
        sections.append(_table(tag, rows))
    for spec in specs:
        name = _learning_curve(out, spec)
        if name:
            pictures.append(name)
    summary = summarize_policies(metrics)
    text = "\n".join(["# Evaluation report", "",
                      "One deterministic episode per policy and scenario, graded by `score_plan`; plans are in "
                      "`plans/` (re-score with `python evaluate.py score --plan ...`).", "",
                      _summary_table(summary), ""]
                     + [s + "\n" for s in sections] + ["## Figures", ""] + [f"![{f}]({f})" for f in pictures])
    atomic_write_text(out / "report.md", text + "\n")
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return metrics
