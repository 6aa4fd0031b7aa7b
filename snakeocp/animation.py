"""Animations of a swimming robot, drawn to scale, from any trajectory.

The links are drawn as :func:`snakeocp.geometry.link_segments` places them (full
length along the heading for the control-oriented model, ``2 l`` and meeting at
the joints for the complex one). Link 1 is the tail, link N the head; the head
is marked with a dot. The CM
trace, the time and, for two trajectories, both models side by side are shown.
GIF is written with Pillow (a matplotlib dependency); MP4 only where ffmpeg is
installed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .geometry import link_segments
from .plotting import MODEL_STYLE, model_style, style, trajectory_list
from .trajectory import Trajectory

__all__ = ["frame_indices", "animate",
           "save_animation", "draw_frame", "can_write", "ANIMATION_FORMATS"]

ANIMATION_FORMATS = (".gif", ".mp4")


#: the most frames an animation may have (a 10 min video at 240 frames/s is 144000)
MAX_FRAMES = 200_000


def frame_indices(t: np.ndarray, *, fps: float, speedup: float,
                  t_start: float | None = None, t_end: float | None = None) -> np.ndarray:
    """Sample indices shown in the frames: one frame every ``speedup / fps``
    simulated seconds between ``t_start`` and ``t_end`` (nearest sample).

    Args:
        t: sample times of the trajectory [s], increasing.
        fps: frames per second of the animation.
        speedup: simulated seconds per second of animation.
        t_start, t_end: the simulated span shown [s] (default: all of ``t``).
    """
    t = np.asarray(t, dtype=float)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0 frames/s, got {fps}")
    if not (np.isfinite(speedup) and speedup > 0):
        raise ValueError(f"speedup must be > 0 (simulated seconds per real second), "
                         f"got {speedup}")
    a = t[0] if t_start is None else float(t_start)
    b = t[-1] if t_end is None else float(t_end)
    if not (t[0] - 1e-9 <= a < b <= t[-1] + 1e-9):
        raise ValueError(f"t_start and t_end must satisfy {t[0]:g} <= t_start < t_end <= "
                         f"{t[-1]:g} s (the trajectory's span), got [{a:g}, {b:g}]")
    step = speedup / fps
    n_frames = (b - a) / step + 1
    if not n_frames <= MAX_FRAMES:
        raise ValueError(f"{b - a:g} s at fps {fps:g} and speedup {speedup:g} make "
                         f"{n_frames:.3g} frames, more than {MAX_FRAMES}; lower fps or "
                         "raise speedup")
    times = a + step * np.arange(int(np.floor((b - a) / step + 1e-9)) + 1)
    idx = np.clip(np.searchsorted(t, times), 0, t.size - 1)
    prev = np.clip(idx - 1, 0, t.size - 1)
    idx = np.where(np.abs(t[prev] - times) <= np.abs(t[idx] - times), prev, idx)
    return idx


class _Panel:
    """One robot in one axes: links, head, CM trace and a view that follows it."""

    def __init__(self, ax, traj: Trajectory, indices: np.ndarray, view: float | None,
                 label: str | None, color: str, path=None):
        from matplotlib.collections import LineCollection

        self.ax, self.traj, self.view = ax, traj, view
        if path is not None:
            draw_path(ax, path)
        self.seg = link_segments(traj)
        self.indices = indices
        self.links = LineCollection([], colors=color, linewidths=3.0, capstyle="round",
                                    zorder=3)
        ax.add_collection(self.links)
        (self.joints,) = ax.plot([], [], "o", color="k", markersize=2.0, zorder=4)
        (self.trace,) = ax.plot([], [], "-", color="0.45", linewidth=0.8, zorder=2,
                                label="CM trace")
        (self.cm,) = ax.plot([], [], "+", color="0.2", markersize=8, zorder=5, label="CM")
        (self.head,) = ax.plot([], [], "o", color="tab:orange", markeredgecolor="k",
                               markersize=7, zorder=6, label="head (link N)")
        ax.set_aspect("equal")
        ax.set(xlabel="x [m]", ylabel="y [m]", title=label or model_style(traj.model)["label"])
        if view is None:                       # fixed view: the whole run
            pts = self.seg[indices].reshape(-1, 2)
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            pad = 0.05 * max(float(np.max(hi - lo)), 0.1)
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.legend(loc="upper left", fontsize=7)

    def artists(self):
        return self.links, self.joints, self.trace, self.cm, self.head

    def update(self, frame: int):
        k = self.indices[frame]
        seg = self.seg[k]
        self.links.set_segments(list(seg))
        ends = seg[:, 1, :]
        self.joints.set_data(ends[:-1, 0], ends[:-1, 1])
        k0 = self.indices[0]
        cm = self.traj.cm_position
        self.trace.set_data(cm[k0:k + 1, 0], cm[k0:k + 1, 1])
        self.cm.set_data([cm[k, 0]], [cm[k, 1]])
        self.head.set_data([seg[-1, 1, 0]], [seg[-1, 1, 1]])
        if self.view is not None:
            half = 0.5 * self.view
            self.ax.set_xlim(cm[k, 0] - half, cm[k, 0] + half)
            self.ax.set_ylim(cm[k, 1] - half, cm[k, 1] + half)
        return self.artists()


def _shared_times(trajs) -> np.ndarray:
    t = trajs[0].t
    for tr in trajs[1:]:
        if tr.t.shape != t.shape or not np.allclose(tr.t, t):
            # different grids: show the common span on the first one's grid
            t = t[(t >= tr.t[0] - 1e-9) & (t <= tr.t[-1] + 1e-9)]
    return t


def draw_path(ax, path):
    """Draw a path to follow (:class:`snakeocp.guidance.Path`): a straight line
    across the axes, or the segments with each waypoint and its circle of
    acceptance. Returns the artists drawn.

    Args:
        ax: the axes.
        path: anything with ``points`` ((M, 2) [m]), ``line`` and
            ``acceptance_radius`` [m].
    """
    from matplotlib.patches import Circle

    pts = np.asarray(path.points, dtype=float)
    style = dict(color="tab:green", linewidth=1.0, zorder=1)
    if path.line:
        return [ax.axline(pts[0], pts[1], linestyle="--", label="path", **style)]
    drawn = ax.plot(pts[:, 0], pts[:, 1], "--", label="path", **style)
    drawn += ax.plot(pts[:, 0], pts[:, 1], "s", color="tab:green", markersize=4, zorder=1)
    for x, y in pts[1:]:
        drawn.append(ax.add_patch(Circle((x, y), path.acceptance_radius, fill=False,
                                         color="tab:green", linewidth=0.6, alpha=0.7)))
    return drawn


def animate(trajectories, *, fps: float = 20.0, speedup: float = 10.0,
            t_start: float | None = None, t_end: float | None = None,
            view: float | None = 3.0, labels=None, title: str = "", dpi: int = 80,
            path=None, fig=None):
    """A matplotlib animation of one trajectory, or several side by side.

    Args:
        trajectories: a :class:`~snakeocp.trajectory.Trajectory` or a list of them
            (e.g. the complex and the control-oriented model in one scenario).
        fps: frames per second of the animation.
        speedup: simulated seconds per second of animation (1 = real time).
        t_start, t_end: the simulated time span shown [s] (default: all of it).
        view: side of the square view [m] that follows each robot's CM; None
            shows the whole path at once (the robot is then small).
        labels: panel titles (default: the model names).
        title: figure title, before the time stamp.
        dpi: resolution of the written frames.
        path: a path to draw in every panel (:func:`draw_path`), or None.
        fig: the (empty) figure to animate in (default: a new one, ``dpi``).

    Returns ``(fig, anim)``; write it with :func:`save_animation`.
    """
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation

    trajs = trajectory_list(trajectories)
    if not trajs:
        raise ValueError("animate needs at least one trajectory")
    if view is not None and not (np.isfinite(view) and view > 0):
        raise ValueError(f"view must be > 0 m (or None for the whole path), got {view}")
    t = _shared_times(trajs)
    base = frame_indices(t, fps=fps, speedup=speedup, t_start=t_start, t_end=t_end)
    times = t[base]
    with style():                  # the artists take the style; rcParams are kept
        if fig is None:
            fig = plt.figure(figsize=(4.2 * len(trajs), 4.4), dpi=dpi)
        axes = fig.subplots(1, len(trajs), squeeze=False)
        panels = []
        for i, (ax, tr) in enumerate(zip(axes[0], trajs)):
            idx = np.clip(np.searchsorted(tr.t, times - 1e-9), 0, tr.t.size - 1)
            color = MODEL_STYLE.get(tr.model, {}).get("color", f"C{i}")
            panels.append(_Panel(ax, tr, idx, view, labels[i] if labels else None, color,
                                 path))
        stamp = fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.93))
    head = f"{title}   " if title else ""

    def update(frame):
        # drawing a frame by hand (draw_frame) counts as rendering: no "deleted
        # without rendering" warning from matplotlib
        anim._draw_was_started = True
        stamp.set_text(f"{head}t = {times[frame]:7.2f} s")
        out = [stamp]
        for p in panels:
            out.extend(p.update(frame))
        return out

    anim = FuncAnimation(fig, update, frames=len(times), interval=1000.0 / fps, blit=False)
    anim.frame_times = times           # the simulated time of each frame [s]
    anim.update_frame = update
    return fig, anim


def draw_frame(fig, anim, frame: int, path) -> Path:
    """Draw frame ``frame`` of ``anim`` and save it as an image (PNG).

    Args:
        fig, anim: what :func:`animate` returns.
        frame: the frame's index.
        path: the image file written.
    """
    anim.update_frame(frame)
    path = Path(path)
    fig.savefig(path)
    return path


def can_write(suffix: str) -> bool:
    """Whether this machine can encode ``suffix`` ('.gif' or '.mp4').

    Args:
        suffix: the file suffix, with its dot.
    """
    from matplotlib import animation
    if suffix == ".gif":
        return animation.writers.is_available("pillow")
    if suffix == ".mp4":
        return shutil.which("ffmpeg") is not None and animation.writers.is_available("ffmpeg")
    return False


def save_animation(fig, anim, path, *, fps: float = 20.0, progress=None) -> Path:
    """Write ``anim`` to ``path``: ``.gif`` (Pillow) or ``.mp4`` (ffmpeg, if installed).

    Args:
        fig, anim: what :func:`animate` returns.
        path: the file written; its folder is created if missing.
        fps: frames per second of the file.
        progress: called as ``progress(done, total)`` after each frame.
    """
    import matplotlib as mpl
    from matplotlib import animation

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in ANIMATION_FORMATS:
        raise ValueError(f"animation file must end in one of {ANIMATION_FORMATS}, "
                         f"got {path.name!r}")
    if not can_write(suffix):
        what = "ffmpeg (not found on PATH)" if suffix == ".mp4" else "Pillow"
        raise ValueError(f"cannot write {suffix}: it needs {what}; write a .gif instead")
    writer = (animation.PillowWriter(fps=fps) if suffix == ".gif"
              else animation.FFMpegWriter(fps=fps, codec="h264"))
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(anim.frame_times)
    # one draw per frame (FuncAnimation.save draws each frame two or three times),
    # at the figure's own size: a tight bounding box would change it between frames
    with mpl.rc_context({"savefig.bbox": None}):
        with writer.saving(fig, str(path), dpi=fig.dpi):
            for i in range(n):
                anim.update_frame(i)
                writer.grab_frame()
                if progress is not None:
                    progress(i + 1, n)
    return path
