"""Report figures: each scenario's paths, time series, schedule, interference and ASSE; a suite's ratios to BCD.

Every figure reads at a glance with 2 policies or with 8. The emphasised policies (the trained
agents and ``bcd``) have strong colours and thick lines, BCD in black (the GDs are green) drawn on
top of the others; the remaining policies are thin and light, do not set any axis range (a panel
whose range they leave says "others clipped"). With 3 policies or more each also has its own small
top view; with more than ``MAX_POLICIES_IN_ONE_VIEW`` the main top view holds the emphasised ones
only. Legends sit outside the axes. Matplotlib is imported inside the functions with the Agg
backend; files are written atomically (a temporary name in the same folder, then ``os.replace``).

:func:`scenario_figures` writes, for one scenario:

* ``<tag>_trajectories.png``: top view of the paths (U solid, J dashed; a marker every 5 slots,
  slot numbers along E's track) with E's r_E band, the GDs, P and the start and end positions;
* ``<tag>_paths.png`` (3 policies or more): one small top view per policy, BCD's U path in grey;
* ``<tag>_time_series.png``: U's and J's altitude, the scheduled GD's and J's powers, per-slot SSE;
* ``<tag>_schedule.png``: the GD served in each slot per policy, the interference at P against
  Gamma (dBW), and the ASSE so far (the running mean of the per-slot SSE, ending at the ASSE).

:func:`suite_figure` writes the distribution over a suite's scenarios of each policy's ratio to BCD.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from uav_secure_env.rendering import SCENE_COLORS, draw_scene

from .evaluation import Episode

__all__ = ["scenario_figures", "suite_figure", "save_figure", "PolicyStyle", "policy_styles", "highlighted",
           "schedule_matrix", "cumulative_asse", "interference_dbw", "emphasised_range", "REFERENCE"]

#: The reference policy, drawn in black on top of the others.
REFERENCE = "bcd"
#: The main top view draws every policy up to this many; beyond, only the emphasised ones.
MAX_POLICIES_IN_ONE_VIEW = 4
#: A marker on each path (and a slot number on E's track) every this many slots.
MARK_EVERY = 5
_EMPHASIS_COLORS = ("tab:blue", "tab:orange", "#e377c2", "#8c564b", "#17becf", "#bcbd22")
_OTHER_COLORS = ("#76b7b2", "#b07aa1", "#e0b23a", "#ff9da7", "#8f9fbf", "#a0a05a", "#d4a373", "#bab0ac")
_GD_COLORS = ("#a6cee3", "#fdbf6f", "#b2df8a", "#cab2d6", "#ffff99", "#fb9a99", "#1f78b4", "#ff7f00", "#33a02c",
              "#6a3d9a")
_FLOOR_BELOW_GAMMA_DB = 60.0  # interference plotted no lower than Gamma minus this (zero power is -inf dBW)


@dataclass(frozen=True)
class PolicyStyle:
    """How one policy is drawn in every figure."""

    color: str
    linewidth: float
    alpha: float
    zorder: float
    emphasised: bool


def highlighted(names: Sequence[str], emphasis: Sequence[str]) -> list[str]:
    """The policies among ``names`` to emphasise: those in ``emphasis``, or all of them if none is."""
    chosen = [n for n in names if n in set(emphasis)]
    return chosen or list(names)


def policy_styles(names: Sequence[str], emphasis: Sequence[str]) -> dict[str, PolicyStyle]:
    """Colour, width and drawing order of each policy: BCD black and on top, emphasised ones strong, others light."""
    strong = set(highlighted(names, emphasis))
    styles, n_strong, n_other = {}, 0, 0
    for name in names:
        if name == REFERENCE and name in strong:
            styles[name] = PolicyStyle("black", 1.8, 1.0, 6.0, True)
        elif name in strong:
            styles[name] = PolicyStyle(_EMPHASIS_COLORS[n_strong % len(_EMPHASIS_COLORS)], 2.4, 0.9, 5.0, True)
            n_strong += 1
        else:
            styles[name] = PolicyStyle(_OTHER_COLORS[n_other % len(_OTHER_COLORS)], 1.1, 0.9, 3.0, False)
            n_other += 1
    return styles


def schedule_matrix(episodes: dict[str, Episode]) -> np.ndarray:
    """``[policies, slots]`` float array: the GD index served in each slot by each policy, NaN where none is."""
    rows = [np.asarray(ep.plan.schedule, dtype=float) for ep in episodes.values()]
    matrix = np.vstack(rows)
    matrix[matrix < 0] = np.nan
    return matrix


def cumulative_asse(episode: Episode) -> np.ndarray:
    """The ASSE so far after each slot (bps/Hz): the running mean of the per-slot SSE ``score.slots['sse']``.

    The ASSE of the paper's metric is the mean of the per-slot SSE over the N slots, so the last
    entry is ``episode.score.asse``.
    """
    sse = np.asarray(episode.score.slots["sse"], dtype=float)
    return np.cumsum(sse) / np.arange(1, len(sse) + 1)


def interference_dbw(episode: Episode, floor_dbw: float) -> np.ndarray:
    """The interference at P in each slot in dBW, no lower than ``floor_dbw`` (zero power would be -inf)."""
    watts = np.asarray(episode.score.slots["interference_w"], dtype=float)
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(watts), floor_dbw)


def emphasised_range(values: dict[str, np.ndarray], styles: dict[str, PolicyStyle], extra: Sequence[float] = (),
                     pad: float = 0.08) -> tuple[tuple[float, float], bool]:
    """The y-range that shows every emphasised policy's ``values`` (and ``extra`` levels), padded; and whether
    some other policy's values fall outside it (so the panel clips them)."""
    strong = [np.asarray(v, float) for n, v in values.items() if styles[n].emphasised]
    data = np.concatenate([*strong, np.asarray(extra, float)]) if strong or len(extra) else np.zeros(1)
    low, high = float(np.nanmin(data)), float(np.nanmax(data))
    span = high - low if high > low else max(abs(high), 1.0)
    limits = (low - pad * span, high + pad * span)
    others = [np.asarray(v, float) for n, v in values.items() if not styles[n].emphasised]
    clipped = any(np.any(v < limits[0]) or np.any(v > limits[1]) for v in others)
    return limits, clipped


# ---------------------------------------------------------------------------------------------- scenario figures

def scenario_figures(out: Path, tag: str, scenario, episodes: dict[str, Episode], emphasis: Sequence[str]) -> list[str]:
    """Write the figures of one scenario into ``out`` as ``<tag>_*.png``; return their file names.

    ``emphasis`` names the policies to emphasise (the trained agents and ``bcd``); if none of them
    played, every policy is emphasised. See the module docstring for the files; no episode, no file.
    """
    if not episodes:
        return []
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    styles = policy_styles(list(episodes), emphasis)
    files = [_trajectories(out / f"{tag}_trajectories.png", scenario, episodes, styles)]
    if len(episodes) >= 3:
        files.append(_small_multiples(out / f"{tag}_paths.png", scenario, episodes, styles))
    files.append(_time_series(out / f"{tag}_time_series.png", scenario, episodes, styles))
    files.append(_schedule_figure(out / f"{tag}_schedule.png", scenario, episodes, styles))
    return files


def _label(name: str, episode: Episode) -> str:
    """A policy's legend entry: its name, ASSE and, if so, that its plan is infeasible."""
    return f"{name}: {episode.score.asse:.2f} bps/Hz" + ("" if episode.score.feasible else " (infeasible)")


def _slot_marks(n_slots: int) -> slice:
    """Indices of slots MARK_EVERY, 2 MARK_EVERY, ... (1-based slot numbers)."""
    return slice(MARK_EVERY - 1, n_slots, MARK_EVERY)


def _draw_paths(ax, episode: Episode, style: PolicyStyle, marker_size: float = 5.0) -> None:
    """U's path (solid, dots) and J's (dashed, squares) on a top view, a marker every MARK_EVERY slots."""
    marks = _slot_marks(len(episode.plan.u))
    for pos, line, marker in ((episode.plan.u, "-", "o"), (episode.plan.j, "--", "s")):
        ax.plot(pos[:, 0], pos[:, 1], line, marker=marker, markevery=marks, ms=marker_size, c=style.color,
                lw=style.linewidth, alpha=style.alpha, zorder=style.zorder, mec="white", mew=0.5)


def _label_e_slots(ax, scenario) -> None:
    """Slot numbers along E's estimated track, every MARK_EVERY slots (E's position in that slot)."""
    import matplotlib.patheffects as effects

    e = scenario.e_track
    marks = _slot_marks(len(e))
    ax.plot(e[marks, 0], e[marks, 1], "o", ms=3, c=SCENE_COLORS["e"], zorder=2)
    for n, (x, y) in zip(range(MARK_EVERY, len(e) + 1, MARK_EVERY), e[marks, :2]):
        ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(4, -9), fontsize=7, c=SCENE_COLORS["e"],
                    path_effects=[effects.withStroke(linewidth=2, foreground="white")], zorder=8)


def _scene_handles(ax) -> tuple[list, list]:
    """Legend handles of the scene, the line styles and the slot markers (proxies for what every path shares)."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], c="0.3", ls="-", marker="o", ms=4, mec="white"),
                Line2D([], [], c="0.3", ls="--", marker="s", ms=4, mec="white"),
                Line2D([], [], c=SCENE_COLORS["e"], ls="none", marker="o", ms=3)]
    labels += ["U (solid)", "J (dashed)", f"marks every {MARK_EVERY} slots;\nnumbers: slot, at E"]
    return handles, labels


def _policy_handles(names: Sequence[str], episodes: dict[str, Episode], styles: dict[str, PolicyStyle]):
    """One legend entry per policy, in its colour and width, with its ASSE."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], c=styles[n].color, lw=styles[n].linewidth, alpha=styles[n].alpha) for n in names]
    return handles, [_label(n, episodes[n]) for n in names]


def _in_main_view(episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> list[str]:
    """The policies of the main top view: all of them if few, else the emphasised ones."""
    if len(episodes) <= MAX_POLICIES_IN_ONE_VIEW:
        return list(episodes)
    return [n for n in episodes if styles[n].emphasised]


def _trajectories(path: Path, scenario, episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> str:
    """The top view of the main policies' paths with the scene, its legend outside on the right."""
    import matplotlib.pyplot as plt

    shown = _in_main_view(episodes, styles)
    left_out = len(episodes) - len(shown)
    title = "Top view of U's and J's paths" + (f" (emphasised policies; all {len(episodes)} in the per-policy "
                                               "panels)" if left_out else "")
    fig, ax = plt.subplots(figsize=(11.5, 6.0))
    draw_scene(ax, scenario, title)
    _label_e_slots(ax, scenario)
    for name in shown:
        _draw_paths(ax, episodes[name], styles[name])
    scene, scene_labels = _scene_handles(ax)
    policies, policy_labels = _policy_handles(shown, episodes, styles)
    ax.legend(scene + policies, scene_labels + policy_labels, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              fontsize=8, frameon=False)
    return save_figure(fig, path)


def _small_multiples(path: Path, scenario, episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> str:
    """One small top view per policy, on shared axes, with BCD's U path in grey for reference."""
    import matplotlib.pyplot as plt

    n_cols = min(4, len(episodes))
    n_rows = math.ceil(len(episodes) / n_cols)
    panel_height = 3.6 * min(max(_scene_aspect(scenario, episodes), 0.3), 1.5) + 0.6  # + the title
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.6 * n_cols, panel_height * n_rows + 0.4), sharex=True,
                             sharey=True, squeeze=False)
    reference = episodes.get(REFERENCE)
    for ax, (name, ep) in zip(axes.flat, episodes.items()):
        draw_scene(ax, scenario, _label(name, ep))
        if reference is not None and name != REFERENCE:
            ax.plot(reference.plan.u[:, 0], reference.plan.u[:, 1], "-", c="0.6", lw=1.0, zorder=2)
        _draw_paths(ax, ep, PolicyStyle(styles[name].color, 1.6, 1.0, 5.0, True), marker_size=3.0)
        ax.title.set_color("black" if ep.score.feasible else "tab:red")
        ax.set_aspect("equal", adjustable="box")  # shared axes: the box adapts, not the limits
        ax.label_outer()
    for ax in axes.flat[len(episodes):]:
        ax.set_axis_off()
    note = f"; grey: {REFERENCE}'s U path" if reference is not None else ""
    fig.suptitle(f"Each policy's paths (U solid, J dashed, a marker every {MARK_EVERY} slots{note}; red title: "
                 "infeasible plan)", fontsize=10)
    return save_figure(fig, path)


def _scene_aspect(scenario, episodes: dict[str, Episode]) -> float:
    """Height over width of the area a top view shows: the scene and every path."""
    paths = [pos[:, :2] for ep in episodes.values() for pos in (ep.plan.u, ep.plan.j)]
    points = np.vstack([scenario.gd_xy, scenario.e_track[:, :2], scenario.pu_xy[None, :], *paths])
    width, height = np.ptp(points, axis=0)
    return float(height / width) if width > 0 else 1.0


def _slot_axis(scenario) -> np.ndarray:
    """Slot numbers 1..N (the x of every time series)."""
    return np.arange(1, scenario.n_slots + 1)


def _slot_label(scenario) -> str:
    return f"slot n (1 slot = {scenario.slot_s:g} s)"


def _plot_series(ax, slots, values: dict[str, np.ndarray], styles: dict[str, PolicyStyle], title: str,
                 ylabel: str, step: bool = False, extra: Sequence[float] = ()) -> None:
    """One time-series panel: each policy's ``values`` per slot, y-range set by the emphasised ones."""
    for name, v in values.items():
        st = styles[name]
        kwargs = dict(c=st.color, lw=st.linewidth, alpha=st.alpha, zorder=st.zorder)
        if step:
            ax.step(slots, v, where="mid", **kwargs)
        else:
            ax.plot(slots, v, "-", **kwargs)
    limits, clipped = emphasised_range(values, styles, extra)
    ax.set_ylim(*limits)
    ax.set_title(title + (" (others clipped)" if clipped else ""), fontsize=10)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _time_series(path: Path, scenario, episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> str:
    """Altitudes, powers and per-slot SSE over the slots; the sixth panel holds the legend."""
    import matplotlib.pyplot as plt

    slots = _slot_axis(scenario)
    fig, axes = plt.subplots(3, 2, figsize=(13.0, 9.5), sharex=True)
    (alt_u, alt_j), (p_gd, p_j), (sse, legend_ax) = axes
    e_height = scenario.e_track[:, 2]
    for ax, uav in ((alt_u, "u"), (alt_j, "j")):
        _plot_series(ax, slots, {n: getattr(ep.plan, uav)[:, 2] for n, ep in episodes.items()}, styles,
                     f"{uav.upper()}'s altitude (red dashed: E's; dotted: $H_{{min}}$, $H_{{max}}$)", "altitude (m)",
                     extra=(float(e_height.min()), float(e_height.max()), scenario.h_min_m))
        ax.plot(slots, e_height, "--", c=SCENE_COLORS["e"], lw=1.0, zorder=2)
        for level in (scenario.h_min_m, scenario.h_max_m):
            ax.axhline(level, c="0.3", ls=":", lw=1)
    gd_mw = {n: 1e3 * np.where(ep.plan.schedule >= 0, ep.plan.p_gd, 0.0) for n, ep in episodes.items()}
    _plot_series(p_gd, slots, gd_mw, styles, "Scheduled GD's transmit power (dotted: $P_K^{ave}$)", "power (mW)",
                 step=True, extra=(0.0,))
    p_gd.axhline(1e3 * scenario.p_gd_avg_w, c="0.3", ls=":", lw=1)
    jam_mw = {n: 1e3 * ep.plan.p_j for n, ep in episodes.items()}
    _plot_series(p_j, slots, jam_mw, styles, "J's jamming power (dotted: $P_J^{ave}$)", "power (mW)", step=True,
                 extra=(0.0,))
    p_j.axhline(1e3 * scenario.p_j_avg_w, c="0.3", ls=":", lw=1)
    _plot_series(sse, slots, {n: ep.score.slots["sse"] for n, ep in episodes.items()}, styles,
                 "Per-slot secrecy SE (paper's bound)", "SSE (bps/Hz)", extra=(0.0,))
    for ax in (p_j, sse):
        ax.set_xlabel(_slot_label(scenario))
    legend_ax.set_axis_off()
    legend_ax.legend(*_policy_handles(list(episodes), episodes, styles), loc="center left", fontsize=9,
                     frameon=False, title="policy: ASSE")
    p_j.xaxis.set_tick_params(labelbottom=True)  # the panel below it holds only the legend
    return save_figure(fig, path)


def _schedule_figure(path: Path, scenario, episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> str:
    """Schedule per policy (rows), interference at P against Gamma, and the ASSE so far; legend on the right."""
    import matplotlib.pyplot as plt

    n_policies = len(episodes)
    fig, (sched, inter, cum) = plt.subplots(3, 1, figsize=(13.0, 3.0 + 0.32 * n_policies + 6.0), sharex=True,
                                            gridspec_kw={"height_ratios": [0.8 + 0.3 * n_policies, 3.0, 3.0]})
    _draw_schedule(sched, scenario, episodes, styles)
    slots = _slot_axis(scenario)
    gamma_dbw = 10.0 * math.log10(scenario.gamma_w)
    floor = gamma_dbw - _FLOOR_BELOW_GAMMA_DB
    levels = {n: interference_dbw(ep, floor) for n, ep in episodes.items()}
    worst = max(float(v.max()) for v in levels.values())  # every excess over Gamma stays in view
    _plot_series(inter, slots, levels, styles, f"Interference at P per slot (red dashed: limit $\\Gamma$ = "
                 f"{gamma_dbw:.1f} dBW)", "interference (dBW)", extra=(gamma_dbw, worst))
    inter.axhline(gamma_dbw, c=SCENE_COLORS["e"], ls="--", lw=1.4, zorder=7)
    _plot_series(cum, slots, {n: cumulative_asse(ep) for n, ep in episodes.items()}, styles,
                 "ASSE so far: running mean of the per-slot SSE (ends at the ASSE)", "ASSE (bps/Hz)", extra=(0.0,))
    cum.set_xlabel(_slot_label(scenario))
    cum.legend(*_policy_handles(list(episodes), episodes, styles), loc="upper left", bbox_to_anchor=(1.01, 1.0),
               fontsize=8, frameon=False, title="policy: ASSE")
    return save_figure(fig, path)


def _draw_schedule(ax, scenario, episodes: dict[str, Episode], styles: dict[str, PolicyStyle]) -> None:
    """Heat map of :func:`schedule_matrix`: a row per policy, a coloured and numbered cell per served slot."""
    from matplotlib.colors import ListedColormap

    matrix = schedule_matrix(episodes)
    k = scenario.n_gds
    cmap = ListedColormap([_GD_COLORS[i % len(_GD_COLORS)] for i in range(k)]).with_extremes(bad="white")
    n_rows, n_slots = matrix.shape
    ax.imshow(np.ma.masked_invalid(matrix), cmap=cmap, vmin=-0.5, vmax=k - 0.5, aspect="auto",
              interpolation="nearest", extent=(0.5, n_slots + 0.5, n_rows - 0.5, -0.5))
    if n_slots <= 80:
        for row, col in zip(*np.nonzero(np.isfinite(matrix))):
            ax.text(col + 1, row, str(int(matrix[row, col]) + 1), ha="center", va="center", fontsize=7)
    ax.set_yticks(range(n_rows), list(episodes))
    for tick, name in zip(ax.get_yticklabels(), episodes):
        if styles[name].emphasised:
            tick.set_color(styles[name].color)
            tick.set_fontweight("bold")
    ax.vlines(np.arange(1.5, n_slots), -0.5, n_rows - 0.5, colors="white", lw=0.6)
    ax.hlines(np.arange(0.5, n_rows - 1), 0.5, n_slots + 0.5, colors="white", lw=1.5)
    ax.set_title("GD served in each slot (cell: k of $D_k$; blank: no GD)", fontsize=10)


# ---------------------------------------------------------------------------------------------- suite figure

def suite_figure(out: Path, ratios: dict[str, dict[str, float | None]], feasible: dict[str, dict[str, bool]],
                 file_name: str = "suite_ratios.png") -> str:
    """Write the per-scenario distribution of each policy's ASSE ratio to BCD; return the file name.

    ``ratios[policy][scenario]`` is the ASSE over BCD's (None where not graded, e.g. BCD's ASSE is
    zero) and ``feasible[policy][scenario]`` whether the plan meets every constraint. A box per
    policy holds the feasible plans' ratios, each drawn as a point; the infeasible plans are red
    crosses in a band below, counted in the tick label; a dashed line marks 100 % (BCD).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(ratios)
    graded = {n: [100.0 * r for s, r in ratios[n].items() if r is not None and feasible[n].get(s, False)]
              for n in names}
    infeasible = {n: sum(not feasible[n].get(s, False) for s in ratios[n]) for n in names}
    no_ratio = {n: len(ratios[n]) - len(graded[n]) - infeasible[n] for n in names}
    values = [v for vs in graded.values() for v in vs] + [100.0]
    low, high = min(values), max(values)
    span = max(high - low, 10.0)
    band = low - 0.12 * span
    rng = np.random.default_rng(0)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.3 * len(names) + 2.5), 5.0))
    for i, name in enumerate(names):
        if graded[name]:
            ax.boxplot(graded[name], positions=[i], widths=0.5, showfliers=False, medianprops={"color": "black"},
                       boxprops={"color": "0.3"}, whiskerprops={"color": "0.3"}, capprops={"color": "0.3"})
            ax.scatter(i + rng.uniform(-0.15, 0.15, len(graded[name])), graded[name], s=14, c="tab:blue", alpha=0.6,
                       zorder=3, label="feasible plan (one scenario)")
        if infeasible[name]:
            ax.scatter(i + rng.uniform(-0.15, 0.15, infeasible[name]), np.full(infeasible[name], band), marker="x",
                       s=30, c="tab:red", zorder=3, label="infeasible plan (not graded)")
    ax.axhline(100.0, c="black", ls="--", lw=1.0, label="BCD (100 %)")
    separator = low - 0.06 * span
    ax.axhline(separator, c="0.7", lw=0.8)
    ax.set_ylim(band - 0.06 * span, high + 0.08 * span)
    ax.set_yticks([t for t in ax.get_yticks() if separator < t <= high + 0.08 * span])  # none in the band
    ax.annotate("infeasible", (0.0, band), xycoords=("axes fraction", "data"), xytext=(-4, 0),
                textcoords="offset points", ha="right", va="center", fontsize=8, c="tab:red")
    ax.set_xticks(range(len(names)), [_suite_tick(n, graded[n], infeasible[n], no_ratio[n], len(ratios[n]))
                                      for n in names], fontsize=8)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylabel("ASSE / BCD's ASSE (%)")
    ax.set_title("Ratio to BCD per scenario (boxes: feasible plans; crosses below the line: infeasible)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    ax.legend(unique.values(), unique.keys(), loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out / file_name)


def _suite_tick(name: str, graded: list[float], n_infeasible: int, n_no_ratio: int, n_scenarios: int) -> str:
    """A policy's tick label: its name, how many plans were graded, infeasible or without a ratio, the median."""
    median = f"median {np.median(graded):.0f} %" if graded else "none graded"
    no_ratio = f"\n{n_no_ratio} without ratio" if n_no_ratio else ""
    return f"{name}\n{len(graded)}/{n_scenarios} graded\n{n_infeasible} infeasible{no_ratio}\n{median}"


def save_figure(fig, path: Path) -> str:
    """Save ``fig`` as PNG through a temporary file in the same folder and ``os.replace``; return the file name."""
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path.name
