"""Reproduce the figures and quoted numbers of the paper's "Numerical Results" with our BCD solver.

Usage::

    python scripts/reproduce_paper.py [--quick] [--out DIR] [--jobs 2]

Writes into ``--out`` (default ``runs/paper``):

* ``fig2a_convergence_schemes.png``: true ASSE versus iteration of the four schemes (proposed,
  FUOJ, UJNP, UJ2D) on the default scenario (Table III);
* ``fig2b_convergence_u_budget.png``, ``fig2c_convergence_gamma.png``,
  ``fig2d_convergence_duration.png``: convergence of the proposed scheme for U's budgets
  (hor, ver) = (175, 65), (175, 25), (145, 65) W, for Gamma = -115, -105, -95 dB and for
  T = 30, 40, 50 s (an impossible scenario, such as T = 30 s where J's 130 W horizontal budget
  cannot carry it to its end point, is skipped and noted);
* ``fig3_trajectories_schemes.png``: top view (GDs, P, E's estimated track, U, J) and altitude
  over time for each scheme;
* ``fig4_power_sse.png``: per-slot GD power, J's jamming power and per-slot SSE of the schemes;
* ``fig5_u_budget_trajectories.png``: U's (and J's) trajectory, altitude and horizontal and
  vertical velocity of the proposed scheme for the U-budget variants;
* ``fig6_jammer_gamma.png``: J's trajectory, altitude and jamming power, and the per-slot SSE of
  the proposed scheme for the Gamma variants;
* ``fig7a_asse_vs_duration.png``, ``fig7b_asse_vs_u_hor_budget.png``, ``fig7c_asse_vs_r_e.png``,
  ``fig7d_asse_vs_gamma.png``: final ASSE of the four schemes versus T, U's horizontal budget,
  r_E and Gamma;
* ``paper_numbers.md``: each ASSE the paper quotes beside ours (case, paper, ours, ratio,
  feasible, iterations, solve time), then every solve of the run, impossible scenarios included;
* ``results.json``: every number plotted (figure by figure) and every solve's summary.

The independent solves run in parallel (``--jobs``, worker processes of ``solvers.sweep``) and go through
``solvers.solve``'s result cache, so a rerun only draws; ``--no-cache`` solves everything again.
The full run takes about 100 solves of up to 40 iterations (15 minutes or more on two cores);
``--quick`` keeps the default scenario and one variant per sweep with two iterations per solve
(about a minute), still producing every figure and the table.

Exit status: 0 when every solve finished or was skipped as an impossible scenario, 1 when a solve
failed unexpectedly (the figures and tables are still written, with the failure noted).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from solvers import SCHEMES, SolveResult, SolverSettings, cache_key, default_cache_dir
from solvers.sweep import Outcome, solve_many
from uav_secure_env import Scenario, ScenarioError, score_plan
from uav_secure_env.rendering import draw_scene
from uav_secure_env.cli import ArgumentParser, positive_int_arg, run_cli
from uav_secure_env.outputs import claim_folder, written_whole
from uav_secure_env.scenario import atomic_write_text

# ---------------------------------------------------------------------------------------------- what to run

SCHEME_LABEL = {"proposed": "Proposed", "fuoj": "FUOJ", "ujnp": "UJNP", "uj2d": "UJ2D"}
SCHEME_STYLE = {"proposed": ("tab:blue", "o"), "fuoj": ("tab:orange", "s"), "ujnp": ("tab:green", "^"),
                "uj2d": ("tab:red", "v")}
VARIANT_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive")
#: The paper's Fig. 4 panels: (a) proposed, (b) FUOJ, (c) UJ2D; it shows no UJNP power panel.
FIG4_PANEL = {"proposed": "Fig. 4a", "fuoj": "Fig. 4b", "uj2d": "Fig. 4c", "ujnp": "UJNP (no panel in the paper)"}
GD_COLORS = ("tab:green", "tab:cyan", "tab:pink", "tab:olive", "tab:gray", "tab:brown")

Changes = tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class PaperNumber:
    """One ASSE the paper quotes (proposed scheme), with the scenario change that gives its case."""

    case: str
    changes: Changes
    paper: float
    note: str = ""


PAPER_NUMBERS = (
    PaperNumber("default (Table III: U 175/65 W, Gamma -105 dB, T 40 s)", (), 6.252, "Fig. 2b"),
    PaperNumber("U vertical budget 25 W", (("u_ver_budget_w", 25.0),), 6.161, "Fig. 2b"),
    PaperNumber("U horizontal budget 145 W", (("u_hor_budget_w", 145.0),), 5.762, "Fig. 2b"),
    PaperNumber("Gamma -115 dB", (("gamma_db", -115.0),), 5.923, "Fig. 2c"),
    PaperNumber("Gamma -105 dB", (("gamma_db", -105.0),), 6.247,
                "Fig. 2c; the same scenario as the default row, so our value is the same solve"),
    PaperNumber("Gamma -95 dB", (("gamma_db", -95.0),), 6.348, "Fig. 2c"),
)


@dataclass(frozen=True)
class Variant:
    """One curve of Figs. 2b-d / 5 / 6: a label and the scenario change."""

    label: str
    changes: Changes


@dataclass(frozen=True)
class Sweep:
    """One panel of Fig. 7: ASSE of every scheme versus one scenario parameter."""

    name: str
    title: str
    xlabel: str
    key: str  # Scenario.replace keyword (an alias such as gamma_db is allowed)
    values: tuple[float, ...]
    quick_values: tuple[float, ...]


@dataclass(frozen=True)
class Reproduction:
    """What one invocation runs: variants per figure, sweeps and solver settings."""

    u_budget: tuple[Variant, ...]
    gamma: tuple[Variant, ...]
    duration: tuple[Variant, ...]
    sweeps: tuple[Sweep, ...]
    paper_numbers: tuple[PaperNumber, ...]


def _ub(hor: float, ver: float) -> Variant:
    hor, ver = float(hor), float(ver)
    ch = tuple((k, v) for k, v in (("u_hor_budget_w", hor), ("u_ver_budget_w", ver))
               if v != {"u_hor_budget_w": 175.0, "u_ver_budget_w": 65.0}[k])
    return Variant(f"$P_U^{{hor}}$ = {hor:g} W, $P_U^{{ver}}$ = {ver:g} W", ch)


def _gamma(db: float) -> Variant:
    db = float(db)
    return Variant(f"$\\Gamma$ = {db:g} dB", () if db == -105.0 else (("gamma_db", db),))


def _duration(t: float) -> Variant:
    t = float(t)
    return Variant(f"T = {t:g} s", () if t == 40.0 else (("duration_s", t),))


SWEEPS = (
    Sweep("fig7a_asse_vs_duration", "Fig. 7a: ASSE versus flight duration T", "flight duration T (s)",
          "duration_s", (30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0), (30.0, 35.0, 40.0)),
    Sweep("fig7b_asse_vs_u_hor_budget", "Fig. 7b: ASSE versus U's horizontal propulsion budget",
          "U's average horizontal propulsion budget $P_{U,ave}^{hor}$ (W)", "u_hor_budget_w",
          (140.0, 145.0, 150.0, 160.0, 170.0, 175.0, 180.0, 190.0), (145.0, 175.0)),
    Sweep("fig7c_asse_vs_r_e", "Fig. 7c: ASSE versus E's location-error radius $r_E$",
          "radius of E's location error $r_E$ (m)", "r_e_m", (0.0, 5.0, 10.0, 15.0, 20.0, 25.0), (10.0, 20.0)),
    Sweep("fig7d_asse_vs_gamma", "Fig. 7d: ASSE versus the interference threshold $\\Gamma$",
          "interference threshold $\\Gamma$ at P (dBW)", "gamma_db",
          (-120.0, -115.0, -110.0, -105.0, -100.0, -95.0, -90.0), (-115.0, -105.0)),
)

_DEFAULT_OF = {"duration_s": 40.0, "u_hor_budget_w": 175.0, "r_e_m": 10.0, "gamma_db": -105.0}


def sweep_changes(sweep: Sweep, value: float) -> Changes:
    """The scenario change of one sweep point; the default value maps to the default scenario itself."""
    return () if value == _DEFAULT_OF[sweep.key] else ((sweep.key, value),)


def run_plan(quick: bool) -> Reproduction:
    """The full reproduction, or with ``quick`` the default scenario plus about one variant per sweep.

    The quick variants are chosen to share solves: U's 145 W budget is both a Fig. 2b curve and a
    Fig. 7b point, Gamma = -115 dB a Fig. 2c curve and a Fig. 7d point, T = 35 s (35 slots, so
    quicker than 50) a Fig. 2d curve and a Fig. 7a point; T = 30 s is an impossible scenario,
    skipped at no cost. The paper numbers of other cases (U's 25 W vertical budget, Gamma =
    -95 dB) are listed as not run.
    """
    if quick:
        return Reproduction(u_budget=(_ub(175, 65), _ub(145, 65)), gamma=(_gamma(-105), _gamma(-115)),
                            duration=(_duration(30), _duration(35), _duration(40)), sweeps=SWEEPS,
                            paper_numbers=PAPER_NUMBERS)
    return Reproduction(u_budget=(_ub(175, 65), _ub(175, 25), _ub(145, 65)),
                        gamma=(_gamma(-115), _gamma(-105), _gamma(-95)),
                        duration=(_duration(30), _duration(40), _duration(50)), sweeps=SWEEPS,
                        paper_numbers=PAPER_NUMBERS)


# ---------------------------------------------------------------------------------------------- solving


@dataclass
class Run:
    """One requested (scenario change, scheme); several runs may share one solve (same cache key)."""

    changes: Changes
    scheme: str
    status: str = "pending"  # ok | infeasible_scenario | solver_error | error | not_run
    message: str = ""
    key: str | None = None
    scenario: Scenario | None = None
    result: SolveResult | None = None
    wall_s: float | None = None
    cached: bool = False

    @property
    def ok(self) -> bool:
        return self.status == "ok" and self.result is not None

    @property
    def asse(self) -> float:
        return self.result.asse if self.ok else math.nan

    def describe(self) -> str:
        if self.status == "ok":
            return f"{self.result.asse:.4f}"
        if self.status == "infeasible_scenario":
            return f"infeasible scenario: {self.message}"
        if self.status == "solver_error":
            return f"solver could not run: {self.message}"
        if self.status == "not_run":
            return f"not run: {self.message}"
        return f"failed: {self.message}"


def changes_label(changes: Changes) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in changes) or "default"


class Runner:
    """Collects the runs every figure needs, deduplicates them by cache key and solves them."""

    def __init__(self, settings: Callable[[str], SolverSettings]):
        self.settings = settings
        self.base = Scenario.paper_default()
        self.runs: dict[tuple[Changes, str], Run] = {}

    def request(self, changes: Changes, scheme: str) -> Run:
        rid = (tuple(changes), scheme)
        if rid in self.runs:
            return self.runs[rid]
        run = Run(tuple(changes), scheme)
        try:
            run.scenario = self.base.replace(**dict(changes))
        except ScenarioError as exc:
            run.status, run.message = "infeasible_scenario", str(exc)
        else:
            run.key = cache_key(run.scenario, self.settings(scheme))
        self.runs[rid] = run
        return run

    def shares_solve(self, changes: Changes, scheme: str) -> bool:
        """Whether a requested run already has the solve (cache key) of ``changes`` and ``scheme``."""
        try:
            key = cache_key(self.base.replace(**dict(changes)), self.settings(scheme))
        except ScenarioError:
            return False
        return any(run.key == key for run in self.runs.values())

    def get(self, changes: Changes, scheme: str) -> Run:
        return self.runs[(tuple(changes), scheme)]

    def execute(self, jobs: int, use_cache: bool, cache_dir: Path) -> None:
        todo: dict[str, list[Run]] = {}
        for run in self.runs.values():
            if run.key is not None:
                todo.setdefault(run.key, []).append(run)
        tasks = [(key, group[0].scenario, self.settings(group[0].scheme)) for key, group in todo.items()]
        n = len(tasks)
        print(f"{len(self.runs)} runs, {n} distinct solves ({sum(r.key is None for r in self.runs.values())} "
              f"impossible scenarios skipped), {jobs} job(s), cache {'off' if not use_cache else cache_dir}",
              flush=True)
        done = 0

        def finish(key: str, outcome: Outcome) -> None:
            nonlocal done
            done += 1
            group = todo[key]
            for run in group:
                run.status, run.message = outcome["status"], outcome.get("message", "")
                run.wall_s, run.cached = outcome.get("wall_s"), outcome.get("cached", False)
                if outcome["status"] == "ok":
                    run.result = SolveResult.from_dict(outcome["result"])
            names = "; ".join(f"{SCHEME_LABEL[r.scheme]} [{changes_label(r.changes)}]" for r in group)
            if outcome["status"] == "ok":
                res = group[0].result
                took = "cached" if group[0].cached else f"{outcome['wall_s']:.1f} s"
                info = f"ASSE {res.asse:.4f} bps/Hz, {res.iterations} iterations, {took}"
            else:
                info = group[0].describe()
            print(f"[{done}/{n}] {names}: {info}", flush=True)

        solve_many(tasks, jobs=jobs, use_cache=use_cache, cache_dir=cache_dir, on_done=finish)


# ---------------------------------------------------------------------------------------------- figures


def _save(fig, path: Path, notes: Sequence[str] = ()) -> None:
    """Lay out ``fig`` (with ``notes``, e.g. skipped scenarios, as a footer) and write it as a PNG atomically."""
    lines = [line for note in notes for line in textwrap.wrap(note, width=int(fig.get_figwidth() * 16))]
    if lines:
        footer = (0.14 * len(lines) + 0.12) / fig.get_figheight()
        fig.tight_layout(rect=(0.0, footer, 1.0, 1.0))
        fig.text(0.01, 0.01, "\n".join(lines), fontsize=7, va="bottom", ha="left", color="0.25")
    else:
        fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _times(scenario: Scenario) -> np.ndarray:
    """Time of slots n = 1..N in s (as the environment's rendering draws them)."""
    return np.arange(1, scenario.n_slots + 1) * scenario.slot_s


def _interval_times(scenario: Scenario) -> np.ndarray:
    """Mid-times of the N - 1 flight intervals in s."""
    return (np.arange(1, scenario.n_slots) + 0.5) * scenario.slot_s


def _scene(ax, scenario: Scenario, title: str) -> None:
    draw_scene(ax, scenario, title)


def _series(x, y, label: str, **extra) -> dict[str, Any]:
    return {"label": label, "x": [float(v) for v in x], "y": [None if not math.isfinite(float(v)) else float(v)
                                                               for v in y], **extra}


def figure_convergence(path: Path, title: str, curves: list[tuple[str, Run, str, str, float | None]],
                       notes: list[str]) -> dict[str, Any]:
    """ASSE after each iteration (iteration 0 = the starting plan), one curve per run."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    data = {"title": title, "xlabel": "iteration", "ylabel": "ASSE (bps/Hz)", "series": [], "notes": list(notes)}
    for label, run, color, marker, paper in curves:
        if not run.ok:
            continue
        y = [h["asse"] for h in run.result.history]
        x = list(range(len(y)))
        ax.plot(x, y, marker=marker, color=color, ms=4, lw=1.4, label=f"{label} (final {y[-1]:.3f})")
        series = _series(x, y, label, run=changes_label(run.changes), scheme=run.scheme)
        if paper is not None:
            ax.axhline(paper, color=color, ls=":", lw=1.2, label=f"paper: {paper:.3f}")
            series["paper_final"] = paper
        data["series"].append(series)
    ax.set_xlabel("iteration")
    ax.set_ylabel("ASSE (bps/Hz)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    _save(fig, path, notes)
    return data


def _plan_data(run: Run) -> dict[str, Any]:
    """Per-slot values of a run's plan: positions, powers, schedule, SSE, speeds."""
    scenario, plan = run.result.scenario, run.result.plan
    score = score_plan(scenario, plan)
    dt = scenario.slot_s
    du = np.diff(plan.u, axis=0) / dt
    dj = np.diff(plan.j, axis=0) / dt
    return {"t_s": _times(scenario), "t_interval_s": _interval_times(scenario), "u": plan.u, "j": plan.j,
            "p_gd_w": np.where(plan.schedule >= 0, plan.p_gd, 0.0), "p_j_w": plan.p_j, "schedule": plan.schedule,
            "sse": score.slots["sse"], "interference_w": score.slots["interference_w"],
            "u_speed_xy_mps": np.hypot(du[:, 0], du[:, 1]), "u_speed_z_mps": du[:, 2],
            "j_speed_xy_mps": np.hypot(dj[:, 0], dj[:, 1]), "j_speed_z_mps": dj[:, 2],
            "p_hor_u_w": score.slots["p_hor_u_w"], "p_ver_u_w": score.slots["p_ver_u_w"], "asse": score.asse}


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def figure_trajectories_schemes(path: Path, runs: dict[str, Run]) -> dict[str, Any]:
    """Fig. 3: top view and altitude over time for each scheme (default scenario)."""
    fig, axes = plt.subplots(2, len(runs), figsize=(4.6 * len(runs), 8.4), squeeze=False)
    data: dict[str, Any] = {"title": "Fig. 3: trajectories of U and J per scheme (default scenario)", "schemes": {}}
    notes: list[str] = []
    for col, (scheme, run) in enumerate(runs.items()):
        top, alt = axes[0, col], axes[1, col]
        name = SCHEME_LABEL[scheme]
        if not run.ok:
            top.set_title(f"{name}: no result (see note)", fontsize=10)
            notes.append(f"{name}: {run.describe()}")
            alt.set_axis_off()
            continue
        s = run.result.scenario
        d = _plan_data(run)
        _scene(top, s, f"Fig. 3{'abcd'[col]}: top view, {name} (ASSE {d['asse']:.3f})")
        top.plot(d["u"][:, 0], d["u"][:, 1], "-o", c="tab:blue", ms=2.5, lw=1.2, label="U")
        top.plot(d["j"][:, 0], d["j"][:, 1], "-s", c="tab:orange", ms=2.5, lw=1.2, label="J")
        top.legend(fontsize=7, loc="upper right")
        t = d["t_s"]
        alt.axhspan(s.h_min_m, s.h_max_m, color="0.93", zorder=0, label="[$H_{min}$, $H_{max}$]")
        alt.plot(t, d["u"][:, 2], "-o", c="tab:blue", ms=2.5, label="U")
        alt.plot(t, d["j"][:, 2], "-s", c="tab:orange", ms=2.5, label="J")
        alt.plot(t, s.e_track[:, 2], "--", c="tab:red", lw=1, label="E")
        alt.set_ylim(s.h_min_m - 10.0, s.h_max_m + 10.0)
        alt.set_xlabel("time (s)")
        alt.set_ylabel("altitude (m)")
        alt.set_title(f"Fig. 3{'efgh'[col]}: altitude over time, {name}", fontsize=10)
        alt.grid(alpha=0.3)
        alt.legend(fontsize=7, loc="upper right")
        data["schemes"][scheme] = {k: _jsonable(d)[k] for k in ("t_s", "u", "j", "schedule")}
    data["notes"] = notes
    _save(fig, path, notes)
    return data


def figure_power_sse(path: Path, runs: dict[str, Run]) -> dict[str, Any]:
    """Fig. 4: per-slot GD power (coloured by the scheduled GD) and J power per scheme; per-slot SSE of all."""
    fig, axes = plt.subplots(2, 3, figsize=(15.5, 8.4))
    flat = axes.ravel()
    data: dict[str, Any] = {"title": "Fig. 4: transmit powers and per-slot SSE (default scenario)", "schemes": {}}
    notes: list[str] = []
    pmax = 0.0
    for i, (scheme, run) in enumerate(runs.items()):
        ax = flat[i]
        name = SCHEME_LABEL[scheme]
        if not run.ok:
            ax.set_title(f"{name}: no result (see note)", fontsize=10)
            notes.append(f"{name}: {run.describe()}")
            continue
        s = run.result.scenario
        d = _plan_data(run)
        t, sched = d["t_s"], d["schedule"]
        colors = [GD_COLORS[k % len(GD_COLORS)] if k >= 0 else "white" for k in sched]
        ax.bar(t, d["p_gd_w"], width=0.85 * s.slot_s, color=colors, edgecolor="0.4", lw=0.3)
        handles = [Patch(color=GD_COLORS[k % len(GD_COLORS)], label=f"GD $D_{k + 1}$ (when scheduled)")
                   for k in range(s.n_gds)]
        handles += ax.plot(t, d["p_j_w"], "-o", c="k", ms=3, lw=1.2, label="J (jamming)")
        handles.append(ax.axhline(s.p_gd_avg_w, color="tab:gray", ls=":", lw=1, label="$P_K^{ave}$"))
        handles.append(ax.axhline(s.p_j_avg_w, color="k", ls=":", lw=1, label="$P_J^{ave}$"))
        ax.set_xlabel("time (s)")
        ax.set_ylabel("transmit power (W)")
        ax.set_title(f"{FIG4_PANEL.get(scheme, 'Fig. 4')}: transmit power, {name}", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(handles=handles, fontsize=7, loc="upper right", ncol=2)
        pmax = max(pmax, float(np.max(d["p_gd_w"])), float(np.max(d["p_j_w"])))
        data["schemes"][scheme] = {k: _jsonable(d)[k] for k in ("t_s", "p_gd_w", "p_j_w", "schedule", "sse")}
    for ax in flat[: len(runs)]:
        if pmax > 0:
            ax.set_ylim(0, pmax * 1.45)
    sse_ax, jam_ax = flat[4], flat[5]
    for scheme, run in runs.items():
        if not run.ok:
            continue
        color, marker = SCHEME_STYLE[scheme]
        d = _plan_data(run)
        sse_ax.plot(d["t_s"], d["sse"], marker=marker, c=color, ms=3, lw=1.2,
                    label=f"{SCHEME_LABEL[scheme]} (ASSE {d['asse']:.3f})")
        jam_ax.plot(d["t_s"], d["p_j_w"], marker=marker, c=color, ms=3, lw=1.2, label=SCHEME_LABEL[scheme])
    sse_ax.set_xlabel("time (s)")
    sse_ax.set_ylabel("SSE of the scheduled GD (bps/Hz)")
    sse_ax.set_title("Fig. 4d: per-slot SSE, all schemes", fontsize=10)
    sse_ax.grid(alpha=0.3)
    sse_ax.legend(fontsize=7, loc="lower center")
    jam_ax.set_xlabel("time (s)")
    jam_ax.set_ylabel("jamming power of J (W)")
    jam_ax.set_title("J's jamming power, all schemes", fontsize=10)
    jam_ax.grid(alpha=0.3)
    jam_ax.legend(fontsize=7, loc="upper center")
    data["notes"] = notes
    _save(fig, path, notes)
    return data


def _variant_runs(variants: Sequence[Variant], runner: Runner) -> list[tuple[Variant, Run]]:
    return [(v, runner.get(v.changes, "proposed")) for v in variants]


def _skipped_notes(pairs: Sequence[tuple[Variant, Run]]) -> list[str]:
    return [f"{v.label.replace('$', '')}: {r.describe()}" for v, r in pairs if not r.ok]


def figure_u_budget(path: Path, pairs: list[tuple[Variant, Run]]) -> dict[str, Any]:
    """Fig. 5: U's trajectory (J dashed), altitude, horizontal and vertical velocity per U-budget variant."""
    fig, axes = plt.subplots(2, 2, figsize=(12.5, 9.0))
    top, alt, vxy, vz = axes.ravel()
    data: dict[str, Any] = {"title": "Fig. 5: proposed scheme with varying U budgets", "variants": []}
    scene_done = False
    for i, (v, run) in enumerate(pairs):
        if not run.ok:
            continue
        s = run.result.scenario
        if not scene_done:
            _scene(top, s, "Fig. 5a: top view of U (solid) and J (dashed)")
            alt.axhspan(s.h_min_m, s.h_max_m, color="0.93", zorder=0, label="[$H_{min}$, $H_{max}$]")
            vxy.axhline(s.v_xy_max_mps, color="0.5", ls=":", lw=1, label="$V_{xy}$")
            scene_done = True
        c = VARIANT_COLORS[i % len(VARIANT_COLORS)]
        d = _plan_data(run)
        lab = f"{v.label} (ASSE {d['asse']:.3f})"
        top.plot(d["u"][:, 0], d["u"][:, 1], "-o", c=c, ms=2.5, lw=1.3, label=f"U: {v.label}")
        top.plot(d["j"][:, 0], d["j"][:, 1], "--", c=c, lw=0.9, alpha=0.6, label=f"J: {v.label}")
        alt.plot(d["t_s"], d["u"][:, 2], "-o", c=c, ms=2.5, label=f"U: {lab}")
        alt.plot(d["t_s"], d["j"][:, 2], "--", c=c, lw=0.9, alpha=0.6, label=f"J: {v.label}")
        vxy.step(d["t_interval_s"], d["u_speed_xy_mps"], where="mid", c=c, lw=1.3,
                 label=f"{v.label} (mean hor. power {float(np.mean(d['p_hor_u_w'])):.1f} W)")
        vz.step(d["t_interval_s"], d["u_speed_z_mps"], where="mid", c=c, lw=1.3,
                label=f"{v.label} (mean ver. power {float(np.mean(d['p_ver_u_w'])):.1f} W)")
        data["variants"].append({"label": v.label, "changes": changes_label(run.changes),
                                 **{k: _jsonable(d)[k] for k in ("t_s", "t_interval_s", "u", "j", "u_speed_xy_mps",
                                                                 "u_speed_z_mps", "p_hor_u_w", "p_ver_u_w")},
                                 "asse": d["asse"]})
    if not scene_done:
        top.set_title("Fig. 5a: no result", fontsize=10)
    top.legend(fontsize=6.5, loc="best")
    _time_axes(((alt, "altitude (m)", "Fig. 5b: altitude of U (solid) and J (dashed)"),
                (vxy, "horizontal speed of U (m/s)", "Fig. 5c: horizontal speed of U"),
                (vz, "vertical velocity of U (m/s, up > 0)", "Fig. 5d: vertical velocity of U")), legend_size=6.5)
    notes = _skipped_notes(pairs)
    data["notes"] = notes
    _save(fig, path, notes)
    return data


def _time_axes(specs, legend_size: float) -> None:
    """Label each ``(axis, ylabel, title)`` as a time series: x in seconds, grid and legend."""
    for ax, ylabel, title in specs:
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=legend_size, loc="best")


def figure_gamma(path: Path, pairs: list[tuple[Variant, Run]]) -> dict[str, Any]:
    """Fig. 6: J's trajectory, altitude and jamming power, and the per-slot SSE per Gamma variant."""
    fig, axes = plt.subplots(2, 2, figsize=(12.5, 9.0))
    top, alt, pj, sse = axes.ravel()
    data: dict[str, Any] = {"title": "Fig. 6: proposed scheme with varying Gamma", "variants": []}
    scene_done = False
    for i, (v, run) in enumerate(pairs):
        if not run.ok:
            continue
        s = run.result.scenario
        if not scene_done:
            _scene(top, s, "Fig. 6a: top view of J")
            alt.axhspan(s.h_min_m, s.h_max_m, color="0.93", zorder=0, label="[$H_{min}$, $H_{max}$]")
            alt.plot(_times(s), s.e_track[:, 2], "--", c="tab:red", lw=1, label="E")
            pj.axhline(s.p_j_avg_w, color="0.5", ls=":", lw=1, label="$P_J^{ave}$")
            scene_done = True
        c = VARIANT_COLORS[i % len(VARIANT_COLORS)]
        d = _plan_data(run)
        top.plot(d["j"][:, 0], d["j"][:, 1], "-s", c=c, ms=2.5, lw=1.3, label=f"J: {v.label}")
        alt.plot(d["t_s"], d["j"][:, 2], "-s", c=c, ms=2.5, label=f"J: {v.label}")
        pj.plot(d["t_s"], d["p_j_w"], "-o", c=c, ms=2.5, label=v.label)
        sse.plot(d["t_s"], d["sse"], "-o", c=c, ms=2.5, label=f"{v.label} (ASSE {d['asse']:.3f})")
        data["variants"].append({"label": v.label, "changes": changes_label(run.changes),
                                 **{k: _jsonable(d)[k] for k in ("t_s", "j", "p_j_w", "sse", "interference_w")},
                                 "asse": d["asse"]})
    if not scene_done:
        top.set_title("Fig. 6a: no result", fontsize=10)
    top.legend(fontsize=7, loc="best")
    _time_axes(((alt, "altitude (m)", "Fig. 6b: altitude of J"),
                (pj, "jamming power of J (W)", "Fig. 6c: transmit power of J"),
                (sse, "SSE of the scheduled GD (bps/Hz)", "Fig. 6d: per-slot SSE")), legend_size=7)
    notes = _skipped_notes(pairs)
    data["notes"] = notes
    _save(fig, path, notes)
    return data


def figure_sweep(path: Path, sweep: Sweep, values: Sequence[float], runner: Runner) -> dict[str, Any]:
    """Fig. 7: final ASSE of every scheme versus one parameter; impossible or failed points are gaps."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    data: dict[str, Any] = {"title": sweep.title, "xlabel": sweep.xlabel, "ylabel": "ASSE (bps/Hz)",
                            "parameter": sweep.key, "series": [], "notes": []}
    xs = sorted(values)
    failed: dict[float, dict[str, list[str]]] = {}  # x -> what went wrong -> the schemes it happened to
    for scheme in SCHEMES:
        color, marker = SCHEME_STYLE[scheme]
        runs = [runner.get(sweep_changes(sweep, x), scheme) for x in xs]
        y = [r.asse for r in runs]
        ax.plot(xs, y, marker=marker, color=color, ms=5, lw=1.4, label=SCHEME_LABEL[scheme])
        data["series"].append(_series(xs, y, SCHEME_LABEL[scheme], scheme=scheme,
                                      status=[r.status for r in runs]))
        for x, r in zip(xs, runs):
            if not r.ok:
                failed.setdefault(x, {}).setdefault(r.describe(), []).append(SCHEME_LABEL[scheme])
    notes = {x: [f"{sweep.key} = {x:g} ({', '.join(schemes) if len(schemes) < len(SCHEMES) else 'all schemes'}): "
                 f"{what}" for what, schemes in by_what.items()] for x, by_what in failed.items()}
    for i, x in enumerate(sorted(notes)):  # keep the skipped points on the axis, marked
        ax.axvline(x, color="0.6", ls="--", lw=0.9, label="no result (see note)" if i == 0 else None)
    ax.set_xlabel(sweep.xlabel)
    ax.set_ylabel("ASSE (bps/Hz)")
    ax.set_title(sweep.title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    data["notes"] = [line for x in sorted(notes) for line in notes[x]]
    _save(fig, path, data["notes"])
    return data


# ---------------------------------------------------------------------------------------------- outputs


def _md(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _time_cell(run: Run) -> str:
    if not run.ok:
        return "-"
    total = float(run.result.timings.get("total_s", math.nan))
    return f"{total:.1f} s (cached)" if run.cached else f"{total:.1f} s"


def paper_table(runner: Runner, plan: Reproduction, header: dict[str, Any]) -> tuple[str, list[dict[str, Any]]]:
    """The Markdown of ``paper_numbers.md`` and its rows as dicts (for results.json)."""
    intro = (f"Proposed scheme, `solvers.solve`, {header['mode']} mode: max_iterations = "
             f"{header['max_iterations']}, epsilon = {header['epsilon']:g}. ASSE in bps/Hz (score_plan's `asse`, "
             "the paper's objective p01a). Written by `scripts/reproduce_paper.py` on "
             f"{header['finished']}.")
    lines = ["# The paper's quoted ASSE values beside ours", "", intro, "",
             "| case | paper (bps/Hz) | ours (bps/Hz) | ratio ours/paper | feasible | iterations | solve time |",
             "|---|---:|---:|---:|---|---:|---:|"]
    rows = []
    for pn in plan.paper_numbers:
        rid = (pn.changes, "proposed")
        run = runner.runs.get(rid)
        if run is None:
            row = {"case": pn.case, "paper": pn.paper, "ours": None, "status": "not_run",
                   "message": "not part of this run (--quick)"}
            lines.append(f"| {_md(pn.case)} | {pn.paper:.3f} | not run (--quick) | - | - | - | - |")
        elif run.ok:
            r = run.result
            row = {"case": pn.case, "paper": pn.paper, "ours": r.asse, "ratio": r.asse / pn.paper,
                   "feasible": r.feasible, "iterations": r.iterations,
                   "solve_time_s": float(r.timings.get("total_s", math.nan)), "cached": run.cached, "status": "ok"}
            lines.append(f"| {_md(pn.case)} | {pn.paper:.3f} | {r.asse:.3f} | {r.asse / pn.paper:.3f} | "
                         f"{'yes' if r.feasible else 'NO'} | {r.iterations} | {_time_cell(run)} |")
        else:
            row = {"case": pn.case, "paper": pn.paper, "ours": None, "status": run.status, "message": run.message}
            lines.append(f"| {_md(pn.case)} | {pn.paper:.3f} | {_md(run.describe())} | - | - | - | - |")
        row["note"] = pn.note
        rows.append(row)
    lines += ["", "Notes:", ""]
    for pn in plan.paper_numbers:
        if pn.note:
            lines.append(f"* {_md(pn.case)}: {pn.note}.")
    if header["mode"] == "quick":
        lines.append(f"* Quick mode: {header['max_iterations']} iterations per solve, so our values are far "
                     "from converged; run without `--quick` for the comparison.")
    lines += ["", "## Every solve of this run", "",
              "| scheme | scenario change | ASSE (bps/Hz) / status | feasible | iterations | solve time |",
              "|---|---|---|---|---:|---:|"]
    for run in runner.runs.values():
        ok = run.ok
        lines.append(f"| {SCHEME_LABEL[run.scheme]} | {_md(changes_label(run.changes))} | {_md(run.describe())} | "
                     f"{('yes' if run.result.feasible else 'NO') if ok else '-'} | "
                     f"{run.result.iterations if ok else '-'} | {_time_cell(run)} |")
    return "\n".join(lines) + "\n", rows


def run_summary(run: Run) -> dict[str, Any]:
    out: dict[str, Any] = {"scheme": run.scheme, "changes": {k: v for k, v in run.changes},
                           "status": run.status, "message": run.message or None, "cache_key": run.key}
    if run.ok:
        r = run.result
        out.update(asse=r.asse, asse_exact=r.asse_exact, feasible=r.feasible, iterations=r.iterations,
                   solve_time_s=float(r.timings.get("total_s", math.nan)), wall_s=run.wall_s, cached=run.cached,
                   history_asse=[h["asse"] for h in r.history],
                   history_asse_exact=[h.get("asse_exact") for h in r.history])
    return out


# ---------------------------------------------------------------------------------------------- main


def _non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = ArgumentParser(prog="python scripts/reproduce_paper.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("runs/paper"), metavar="DIR",
                        help="output folder for the PNGs, paper_numbers.md and results.json (default: runs/paper)")
    parser.add_argument("--quick", action="store_true",
                        help="default scenario and about one variant per sweep, 2 iterations per solve (~1 min)")
    parser.add_argument("--jobs", type=positive_int_arg, default=2, metavar="N",
                        help="worker processes for the independent solves (default: 2; 1 solves in this process)")
    parser.add_argument("--no-cache", action="store_true", help="solve everything again; neither read nor write "
                        "the result cache")
    parser.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                        help="result cache folder (default: solvers.default_cache_dir(), i.e. $UAV_SECURE_ENV_CACHE "
                             "or ~/.cache/uav-secure-env/bcd)")
    parser.add_argument("--max-iterations", type=positive_int_arg, default=None, metavar="M",
                        help="outer iterations of Algorithm 1 per solve (default: 40, or 2 with --quick)")
    parser.add_argument("--epsilon", type=_non_negative_float, default=SolverSettings.epsilon,
                        help=f"relative-gain stopping threshold (default: {SolverSettings.epsilon:g})")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    max_iterations = args.max_iterations or (2 if args.quick else SolverSettings.max_iterations)
    cache_dir = Path(args.cache_dir) if args.cache_dir is not None else default_cache_dir()
    out: Path = claim_folder(args.out, "paper reproduction", inputs={"--cache-dir": cache_dir})  # before the solves

    def settings(scheme: str) -> SolverSettings:
        return SolverSettings(scheme=scheme, max_iterations=max_iterations, epsilon=args.epsilon)

    plan = run_plan(args.quick)
    runner = Runner(settings)
    for scheme in SCHEMES:
        runner.request((), scheme)
    for v in plan.u_budget + plan.gamma + plan.duration:
        runner.request(v.changes, "proposed")
    sweep_values = {sw.name: (sw.quick_values if args.quick else sw.values) for sw in plan.sweeps}
    for sw in plan.sweeps:
        for x in sweep_values[sw.name]:
            for scheme in SCHEMES:
                runner.request(sweep_changes(sw, x), scheme)
    for pn in plan.paper_numbers:  # quick mode: only the cases some figure already solves
        if not args.quick or runner.shares_solve(pn.changes, "proposed"):
            runner.request(pn.changes, "proposed")
    runner.execute(args.jobs, use_cache=not args.no_cache, cache_dir=cache_dir)
    solve_wall = time.perf_counter() - started
    print(f"solves done after {solve_wall:.1f} s; drawing", flush=True)

    with written_whole(out, "paper reproduction", inputs={"--cache-dir": cache_dir}) as tmp:  # all or nothing
        figures: dict[str, Any] = {}
        default_runs = {scheme: runner.get((), scheme) for scheme in SCHEMES}
        paper_default = {"proposed": 6.252}
        figures["fig2a_convergence_schemes"] = figure_convergence(
            tmp / "fig2a_convergence_schemes.png", "Fig. 2a: ASSE versus iteration, four schemes (default scenario)",
            [(SCHEME_LABEL[s], r, *SCHEME_STYLE[s], paper_default.get(s)) for s, r in default_runs.items()],
            [f"{SCHEME_LABEL[s]}: {r.describe()}" for s, r in default_runs.items() if not r.ok])
        paper_of = {pn.changes: pn.paper for pn in plan.paper_numbers}
        for name, title, variants in (
                ("fig2b_convergence_u_budget", "Fig. 2b: proposed scheme, varying U's propulsion budgets",
                 plan.u_budget),
                ("fig2c_convergence_gamma", "Fig. 2c: proposed scheme, varying the IT threshold $\\Gamma$",
                 plan.gamma),
                ("fig2d_convergence_duration", "Fig. 2d: proposed scheme, varying the flight duration T",
                 plan.duration)):
            pairs = _variant_runs(variants, runner)
            curves = []
            for i, (v, run) in enumerate(pairs):
                paper = paper_of.get(v.changes) if name != "fig2d_convergence_duration" else None
                if name == "fig2c_convergence_gamma" and v.changes == ():
                    paper = paper_of.get((("gamma_db", -105.0),))
                curves.append((v.label, run, VARIANT_COLORS[i % len(VARIANT_COLORS)], "os^vD"[i % 5], paper))
            figures[name] = figure_convergence(tmp / f"{name}.png", title, curves, _skipped_notes(pairs))
        figures["fig3_trajectories_schemes"] = figure_trajectories_schemes(tmp / "fig3_trajectories_schemes.png",
                                                                           default_runs)
        figures["fig4_power_sse"] = figure_power_sse(tmp / "fig4_power_sse.png", default_runs)
        figures["fig5_u_budget_trajectories"] = figure_u_budget(tmp / "fig5_u_budget_trajectories.png",
                                                                _variant_runs(plan.u_budget, runner))
        figures["fig6_jammer_gamma"] = figure_gamma(tmp / "fig6_jammer_gamma.png", _variant_runs(plan.gamma, runner))
        for sw in plan.sweeps:
            figures[sw.name] = figure_sweep(tmp / f"{sw.name}.png", sw, sweep_values[sw.name], runner)

        header = {"mode": "quick" if args.quick else "full", "max_iterations": max_iterations,
                  "epsilon": args.epsilon, "finished": time.strftime("%Y-%m-%d %H:%M:%S"), "jobs": args.jobs,
                  "cache": None if args.no_cache else str(cache_dir)}
        table, rows = paper_table(runner, plan, header)
        atomic_write_text(tmp / "paper_numbers.md", table)
        results = {"meta": {**header, "solve_wall_s": solve_wall, "wall_s": time.perf_counter() - started,
                            "figures": sorted(f"{name}.png" for name in figures)},
                   "paper_numbers": rows, "figures": figures,
                   "runs": [run_summary(r) for r in runner.runs.values()]}
        atomic_write_text(tmp / "results.json", json.dumps(_clean(results), indent=1, allow_nan=False) + "\n")
    failed = [r for r in runner.runs.values() if r.status in ("error",)]
    print(f"wrote {len(figures)} figures, paper_numbers.md and results.json to {out} "
          f"in {time.perf_counter() - started:.1f} s", flush=True)
    for r in failed:
        print(f"error: {SCHEME_LABEL[r.scheme]} [{changes_label(r.changes)}]: {r.message}", file=sys.stderr)
    return 1 if failed else 0


def _clean(value: Any) -> Any:
    """JSON-ready copy: numpy values to Python ones, NaN and infinities to None (no result)."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


if __name__ == "__main__":
    run_cli(main)
