"""Drawing of an episode or a plan: top view and altitude over time (matplotlib, imported lazily).

:func:`draw_scene` draws the fixed scene (GDs, P, E's estimated track with its r_E band, the UAVs'
start and end positions) and is shared by the report figures (:mod:`agents.figures`) and the
animation (:mod:`agents.animation`); :func:`draw_episode` makes the environment's ``rgb_array`` and
``human`` frames, titled with :func:`frame_title` ("slot 12 / 40").
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["draw_scene", "draw_episode", "save_plan_figure", "close_figure", "frame_title", "e_band_polygon",
           "SCENE_COLORS"]

_SIZE_IN = (10.0, 4.5)
_DPI = 80

#: Colours of the fixed scene; policies' colours (agents.figures) avoid them.
SCENE_COLORS = {"gd": "tab:green", "pu": "tab:purple", "e": "tab:red", "endpoint": "0.25"}


def frame_title(scenario, slots_played: int) -> str:
    """The title of a frame after ``slots_played`` slots: ``"slot 12 / 40"`` (``"slot 0 / 40"`` at reset)."""
    return f"slot {slots_played} / {scenario.n_slots}"


def e_band_polygon(track_xy, radius: float, cap_points: int = 16) -> np.ndarray:
    """``[M, 2]`` outline of the band of half-width ``radius`` around the polyline ``track_xy`` (round ends).

    The sides are the track offset by ``radius`` along each point's normal (the mean of the adjacent
    segments' normals), exact for E's straight track; the ends are half circles.
    """
    track = np.asarray(track_xy, dtype=float)
    if len(track) < 2 or np.allclose(track, track[0]):  # a standing E: its r_E circle
        angles = np.linspace(0.0, 2.0 * np.pi, 4 * cap_points)
        return track[0] + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    segments = np.diff(track, axis=0)
    lengths = np.hypot(segments[:, 0], segments[:, 1])
    moving = lengths > 0  # a slot where E stands still adds no segment
    segments, lengths, track = segments[moving], lengths[moving], np.vstack([track[:1], track[1:][moving]])
    normals = np.column_stack([-segments[:, 1], segments[:, 0]]) / lengths[:, None]
    point_normals = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    point_normals /= np.hypot(point_normals[:, 0], point_normals[:, 1])[:, None]
    left, right = track + radius * point_normals, track - radius * point_normals

    def cap(centre, normal):
        """Half circle from ``centre + radius normal`` clockwise to ``centre - radius normal``."""
        angles = np.arctan2(normal[1], normal[0]) - np.linspace(0.0, np.pi, cap_points)
        return centre + radius * np.column_stack([np.cos(angles), np.sin(angles)])

    end_cap, start_cap = cap(track[-1], point_normals[-1]), cap(track[0], -point_normals[0])
    return np.vstack([left, end_cap, right[::-1], start_cap])


def draw_scene(ax, scenario, title: str = "Top view") -> None:
    """The fixed scene on a top-view axis: GDs (labelled D1..DK), P, E's estimated track with its band of
    half-width r_E, the UAVs' start and end positions; axes in metres."""
    import matplotlib.patheffects as effects

    gd, e = scenario.gd_xy, scenario.e_track
    outline = [effects.withStroke(linewidth=2.5, foreground="white")]
    ax.fill(*e_band_polygon(e[:, :2], scenario.r_e_m).T, color=SCENE_COLORS["e"], alpha=0.15, lw=0, zorder=1,
            label=f"E's track $\\pm r_E$ ({scenario.r_e_m:g} m)")
    ax.plot(e[:, 0], e[:, 1], "--", c=SCENE_COLORS["e"], lw=0.9, zorder=1)
    ax.scatter(gd[:, 0], gd[:, 1], marker="^", s=70, c=SCENE_COLORS["gd"], edgecolors="k", linewidths=0.5,
               label="GDs $D_k$", zorder=7)
    for k, (x, y) in enumerate(gd):
        ax.annotate(f"D{k + 1}", (x, y), textcoords="offset points", xytext=(5, 5), fontsize=9, weight="bold",
                    path_effects=outline, zorder=8)
    ax.scatter(*scenario.pu_xy, marker="*", s=170, c=SCENE_COLORS["pu"], edgecolors="k", linewidths=0.5,
               label="PU $P$", zorder=7)
    ax.annotate("P", tuple(scenario.pu_xy), textcoords="offset points", xytext=(-12, 5), fontsize=9, weight="bold",
                path_effects=outline, zorder=8)
    starts = np.array([scenario.u_start_m[:2], scenario.j_start_m[:2]])
    ends = np.array([scenario.u_end_m[:2], scenario.j_end_m[:2]])
    ax.scatter(*starts.T, marker="o", s=90, facecolors="none", edgecolors=SCENE_COLORS["endpoint"], linewidths=1.6,
               label="start $q^I$", zorder=7)
    ax.scatter(*ends.T, marker="X", s=90, c=SCENE_COLORS["endpoint"], label="end $q^F$", zorder=7)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def _draw(fig, scenario, u, j, schedule) -> None:
    fig.clear()
    top, alt = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1.0]})
    e = scenario.e_track
    played = len(schedule)
    draw_scene(top, scenario)
    top.plot(u[:, 0], u[:, 1], "-o", c="tab:blue", ms=2.5, lw=1.2, label="U")
    top.plot(j[:, 0], j[:, 1], "-s", c="tab:orange", ms=2.5, lw=1.2, label="J")
    top.scatter(*u[-1, :2], c="tab:blue", s=40, edgecolors="k", zorder=9)
    top.scatter(*j[-1, :2], c="tab:orange", s=40, edgecolors="k", zorder=9)
    e_now = e[min(len(u), len(e)) - 1]
    top.add_patch(_circle(e_now[:2], scenario.r_e_m))
    top.scatter(*e_now[:2], marker="D", s=25, c=SCENE_COLORS["e"], zorder=9, label="E now ($r_E$ circle)")
    top.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    t = np.arange(1, scenario.n_slots + 1) * scenario.slot_s
    alt.plot(t[: len(u)], u[:, 2], "-o", c="tab:blue", ms=2.5, label="U")
    alt.plot(t[: len(j)], j[:, 2], "-s", c="tab:orange", ms=2.5, label="J")
    alt.plot(t, e[:, 2], "--", c=SCENE_COLORS["e"], lw=1, label="E")
    for k in range(scenario.n_gds):
        served = np.flatnonzero(np.asarray(schedule) == k)
        alt.scatter(t[served], np.full(len(served), scenario.h_min_m - 8.0), marker=f"${k + 1}$", s=30, c="0.2")
    alt.axhspan(scenario.h_min_m, scenario.h_max_m, color="0.9", zorder=0, label="[H_min, H_max]")
    alt.set_xlim(0, t[-1] + scenario.slot_s)
    alt.set_ylim(scenario.h_min_m - 15.0, max(scenario.h_max_m, float(e[:, 2].max())) + 10.0)
    alt.set_xlabel("time (s)")
    alt.set_ylabel("altitude (m)")
    alt.set_title("Altitude (digits: scheduled GD k)", fontsize=10)
    alt.grid(alpha=0.3)
    alt.legend(fontsize=7, loc="upper right")
    fig.suptitle(frame_title(scenario, played), fontsize=11)
    fig.tight_layout()


def _circle(centre, radius: float):
    """E's uncertainty circle of radius r_E around ``centre`` (a matplotlib patch)."""
    from matplotlib.patches import Circle

    return Circle(tuple(centre), radius, fill=False, ec=SCENE_COLORS["e"], lw=1.0, zorder=9)


def draw_episode(scenario, u, j, schedule, figure=None, *, human: bool = False, fps: int = 4):
    """Draw U's and J's paths so far; return ``(uint8 image [H, W, 3], figure)``.

    ``schedule`` holds the slots played so far (the title says how many, :func:`frame_title`); ``u``
    and ``j`` the positions of those slots and, while the episode runs, the current one. With
    ``human`` the drawing goes to an interactive pyplot window; otherwise to an off-screen Agg canvas
    that is reused between calls (so every frame has the same size, as video writers need).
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
