"""Drawing of an episode or a plan: top view and altitude over time (matplotlib, imported lazily)."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["draw_scene", "draw_episode", "save_plan_figure", "close_figure"]

_SIZE_IN = (10.0, 4.5)
_DPI = 80


def draw_scene(ax, scenario, title: str = "Top view") -> None:
    """The fixed scene on a top-view axis: GDs (labelled), P, E's estimated track, axes in metres."""
    gd = scenario.gd_xy
    e = scenario.e_track
    ax.scatter(gd[:, 0], gd[:, 1], marker="^", s=60, c="tab:green", label="GDs $D_k$", zorder=4)
    for k, (x, y) in enumerate(gd):
        ax.annotate(f"D{k + 1}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.scatter(*scenario.pu_xy, marker="*", s=140, c="tab:purple", label="PU $P$", zorder=4)
    ax.plot(e[:, 0], e[:, 1], "--", c="tab:red", lw=1, label="E (estimated track)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def _draw(fig, scenario, u, j, schedule) -> None:
    fig.clear()
    top, alt = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
    e = scenario.e_track
    draw_scene(top, scenario)
    top.plot(u[:, 0], u[:, 1], "-o", c="tab:blue", ms=2.5, lw=1.2, label="U")
    top.plot(j[:, 0], j[:, 1], "-s", c="tab:orange", ms=2.5, lw=1.2, label="J")
    top.scatter(*u[-1, :2], c="tab:blue", s=40, edgecolors="k", zorder=4)
    top.scatter(*j[-1, :2], c="tab:orange", s=40, edgecolors="k", zorder=4)
    top.legend(fontsize=7, loc="best")
    t = np.arange(1, scenario.n_slots + 1) * scenario.slot_s
    alt.plot(t[: len(u)], u[:, 2], "-o", c="tab:blue", ms=2.5, label="U")
    alt.plot(t[: len(j)], j[:, 2], "-s", c="tab:orange", ms=2.5, label="J")
    alt.plot(t, e[:, 2], "--", c="tab:red", lw=1, label="E")
    for k in range(scenario.n_gds):
        served = np.flatnonzero(np.asarray(schedule) == k)
        alt.scatter(t[served], np.full(len(served), scenario.h_min_m - 8.0), marker="|", s=60, label=None)
    alt.axhspan(scenario.h_min_m, scenario.h_max_m, color="0.9", zorder=0, label="[H_min, H_max]")
    alt.set_xlim(0, t[-1] + scenario.slot_s)
    alt.set_ylim(scenario.h_min_m - 15.0, max(scenario.h_max_m, float(e[:, 2].max())) + 10.0)
    alt.set_xlabel("time (s)")
    alt.set_ylabel("altitude (m)")
    alt.set_title("Altitude (ticks: scheduled GD)", fontsize=10)
    alt.grid(alpha=0.3)
    alt.legend(fontsize=7, loc="upper right")
    fig.tight_layout()


def draw_episode(scenario, u, j, schedule, figure=None, *, human: bool = False, fps: int = 4):
    """Draw U's and J's paths so far; return ``(uint8 image [H, W, 3], figure)``.

    With ``human`` the drawing goes to an interactive pyplot window; otherwise to an off-screen
    Agg canvas that is reused between calls.
    """
    if human:
        import matplotlib.pyplot as plt

        if figure is None:
            plt.ion()
            figure = plt.figure(figsize=_SIZE_IN, dpi=_DPI)
        _draw(figure, scenario, np.asarray(u), np.asarray(j), schedule)
        figure.canvas.draw_idle()
        plt.pause(1.0 / fps)
        return None, figure
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if figure is None:
        figure = Figure(figsize=_SIZE_IN, dpi=_DPI)
        FigureCanvasAgg(figure)
    _draw(figure, scenario, np.asarray(u), np.asarray(j), schedule)
    figure.canvas.draw()
    image = np.asarray(figure.canvas.buffer_rgba())[..., :3].copy()
    return image, figure


def save_plan_figure(scenario, plan, path: str | os.PathLike) -> None:
    """Save the top view and altitude profile of a whole plan as a PNG (written atomically)."""
    _, fig = draw_episode(scenario, plan.u, plan.j, plan.schedule)
    tmp = f"{os.fspath(path)}.tmp.png"
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def close_figure(figure) -> None:
    """Release a figure made by :func:`draw_episode`."""
    import matplotlib.pyplot as plt

    if plt.fignum_exists(getattr(figure, "number", -1)):
        plt.close(figure)
