"""An episode as an animation, slot by slot: a GIF (or an MP4) of U, J, E, the GDs and P, and the ASSE so far.

Each frame shows, on the top view, U's and J's paths up to the slot and their positions in it, E's
estimated position with its r_E circle, the scheduled GD ringed and linked to U, and J linked to E
while it jams; beside it, the altitudes and the ASSE so far (the running mean of the per-slot SSE,
:func:`agents.figures.cumulative_asse`) up to the slot. The figure is drawn once and its moving
artists drawn over it per frame (blitting), so a 40-slot episode takes well under a second to draw.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from uav_secure_env.rendering import SCENE_COLORS, draw_scene

from .evaluation import Episode
from .figures import cumulative_asse

__all__ = ["animate", "render_frames", "frame_caption"]

_SIZE_IN = (8.0, 4.5)
_DPI = 80
_U_COLOR, _J_COLOR = "tab:blue", "tab:orange"


def frame_caption(title: str, slot: int, n_slots: int, asse_so_far: float) -> str:
    """The caption of the frame of ``slot`` (1-based): the title, the slot and the ASSE so far."""
    return f"{title}: slot {slot} / {n_slots}, ASSE so far {asse_so_far:.3f} bps/Hz"


def render_frames(scenario, episode: Episode, title: str) -> list[np.ndarray]:
    """One ``uint8 [H, W, 3]`` image per slot of ``episode`` (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    plan, e = episode.plan, scenario.e_track
    n_slots = plan.n_slots
    slots = np.arange(1, n_slots + 1)
    asse = cumulative_asse(episode)
    fig = plt.figure(figsize=_SIZE_IN, dpi=_DPI)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.7, 1.0])
    top = fig.add_subplot(grid[:, 0])
    alt = fig.add_subplot(grid[0, 1])
    cum = fig.add_subplot(grid[1, 1], sharex=alt)
    draw_scene(top, scenario, "")
    _fix_limits(top, scenario, plan)
    u_path, = top.plot([], [], "-", c=_U_COLOR, lw=1.5, zorder=5)
    j_path, = top.plot([], [], "--", c=_J_COLOR, lw=1.5, zorder=5)
    u_now, = top.plot([], [], "o", c=_U_COLOR, ms=8, mec="k", zorder=9, label="U")
    j_now, = top.plot([], [], "s", c=_J_COLOR, ms=7, mec="k", zorder=9, label="J")
    e_now, = top.plot([], [], "D", c=SCENE_COLORS["e"], ms=5, zorder=9, label="E ($r_E$ circle)")
    e_circle = top.add_patch(Circle((0.0, 0.0), scenario.r_e_m, fill=False, ec=SCENE_COLORS["e"], lw=1.2, zorder=9))
    served_ring, = top.plot([], [], "o", ms=13, mfc="none", mec="k", mew=2.0, zorder=8, label="served GD")
    link, = top.plot([], [], "-", c="k", lw=0.8, zorder=4)
    jamming, = top.plot([], [], ":", c=SCENE_COLORS["e"], lw=1.2, zorder=4)
    fig.legend(*top.get_legend_handles_labels(), loc="lower left", ncol=5, fontsize=6.5, frameon=False,
               columnspacing=0.8, handletextpad=0.3)
    u_alt, = alt.plot([], [], "-", c=_U_COLOR, lw=1.5)
    j_alt, = alt.plot([], [], "--", c=_J_COLOR, lw=1.5)
    alt.plot(slots, e[:, 2], ":", c=SCENE_COLORS["e"], lw=1.0)
    _axis(alt, (0.5, n_slots + 0.5), _span(np.concatenate([plan.u[:, 2], plan.j[:, 2], e[:, 2]])), "altitude (m)")
    alt.set_title("altitude: U solid, J dashed, E dotted", fontsize=8)
    alt.tick_params(labelbottom=False)
    asse_line, = cum.plot([], [], "-", c="k", lw=1.5)
    _axis(cum, (0.5, n_slots + 0.5), _span(np.append(asse, 0.0)), "ASSE so far (bps/Hz)")
    cum.set_xlabel(f"slot n (1 slot = {scenario.slot_s:g} s)", fontsize=8)
    status = cum.set_title(_status(int(plan.schedule[0]), asse[0]), fontsize=8)
    caption = fig.suptitle(frame_caption(title, n_slots, n_slots, asse[-1]), fontsize=9)
    fig.tight_layout(rect=(0.0, 0.09, 1.0, 1.0))  # the bottom strip holds the legend
    moving = [u_path, j_path, u_now, j_now, e_now, e_circle, served_ring, link, jamming, u_alt, j_alt, asse_line,
              status, caption]
    for artist in moving:
        artist.set_animated(True)  # left out of the background, drawn over it in each frame (blitting)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    frames = []
    for n in range(n_slots):
        k = int(plan.schedule[n])
        u_path.set_data(plan.u[: n + 1, 0], plan.u[: n + 1, 1])
        j_path.set_data(plan.j[: n + 1, 0], plan.j[: n + 1, 1])
        u_now.set_data([plan.u[n, 0]], [plan.u[n, 1]])
        j_now.set_data([plan.j[n, 0]], [plan.j[n, 1]])
        e_now.set_data([e[n, 0]], [e[n, 1]])
        e_circle.set_center((e[n, 0], e[n, 1]))
        gd = scenario.gd_xy[k] if k >= 0 else None
        served_ring.set_data(*(([gd[0]], [gd[1]]) if gd is not None else ([], [])))
        link.set_data(*(([gd[0], plan.u[n, 0]], [gd[1], plan.u[n, 1]]) if gd is not None else ([], [])))
        jams = plan.p_j[n] > 0.0
        jamming.set_data(*(([plan.j[n, 0], e[n, 0]], [plan.j[n, 1], e[n, 1]]) if jams else ([], [])))
        u_alt.set_data(slots[: n + 1], plan.u[: n + 1, 2])
        j_alt.set_data(slots[: n + 1], plan.j[: n + 1, 2])
        asse_line.set_data(slots[: n + 1], asse[: n + 1])
        status.set_text(_status(k, asse[n]))
        caption.set_text(frame_caption(title, n + 1, n_slots, asse[n]))
        fig.canvas.restore_region(background)
        for artist in moving:
            fig.draw_artist(artist)
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    return frames


def _status(k: int, asse_so_far: float) -> str:
    """The line over the ASSE panel: the GD served in the slot and the ASSE so far."""
    served = f"D{k + 1}" if k >= 0 else "no GD"
    return f"serving {served}; ASSE so far {asse_so_far:.2f} bps/Hz"


def _span(values: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    """A padded range holding ``values``."""
    low, high = float(np.min(values)), float(np.max(values))
    margin = pad * (high - low) if high > low else 1.0
    return low - margin, high + margin


def _axis(ax, xlim: tuple[float, float], ylim: tuple[float, float], ylabel: str) -> None:
    """Fixed limits (the frames must not rescale), a label and a light grid."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def _fix_limits(ax, scenario, plan) -> None:
    """Top-view limits holding the whole episode, set once so that the frames do not rescale."""
    points = np.vstack([scenario.gd_xy, scenario.pu_xy[None, :], scenario.e_track[:, :2], plan.u[:, :2],
                        plan.j[:, :2]])
    (x0, x1), (y0, y1) = (_span(points[:, 0], 0.06), _span(points[:, 1], 0.1))
    ax.set_xlim(x0 - scenario.r_e_m, x1 + scenario.r_e_m)
    ax.set_ylim(y0 - scenario.r_e_m, y1 + scenario.r_e_m)
    ax.set_aspect("equal", adjustable="box")  # the limits hold, the box takes the shape
    ax.tick_params(labelsize=7)


def animate(path: Path, scenario, episode: Episode, title: str, fps: int = 4) -> Path:
    """Write ``episode`` as an animation of one frame per slot at ``fps`` frames per second; return ``path``.

    A ``.mp4`` path is written as H.264 video through imageio's ffmpeg plugin (imageio-ffmpeg, which
    moviepy brings); any other suffix as a looping GIF. The file is written to a temporary name in
    the same folder and then renamed over ``path``.
    """
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = render_frames(scenario, episode, title)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix or '.gif'}")
    try:
        if path.suffix.lower() == ".mp4":
            imageio.mimwrite(tmp, frames, format="FFMPEG", fps=fps, macro_block_size=8)
        else:
            imageio.mimwrite(tmp, frames, format="GIF", duration=1000.0 / fps, loop=0)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
