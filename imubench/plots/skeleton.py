"""Skeleton pictures: the estimated pose over the reference one, from a few viewpoints (Agg, headless).

Both poses go through :mod:`imubench.body.kinematics` with the root (pelvis) at the origin and are turned by the
*reference* pelvis heading, so the front view always faces the body; a heading error of the estimate stays
visible as a turned estimate. Views are orthographic: ``front`` (looking at the body, its left on the right of
the picture), ``side`` (from its right, forward to the right) and ``top`` (from above, forward up). The
reference is drawn thick and grey, the estimate on top with each bone coloured by the QAD of the segment that
drives it. One :class:`SkeletonCanvas` is built per picture or animation and only its line data change per
frame, which keeps an animation frame at a few tens of milliseconds.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from imubench import metrics
from imubench import rotations as rot
from imubench.body import kinematics as kin
from imubench.errors import InputError

Array = NDArray[np.float64]

#: Picture axes of each view, in the heading-aligned body frame (x forward, y left, z up): (horizontal, vertical).
VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0)),
}
#: Segment QAD (degrees) at the top of the colour scale.
QAD_MAX_DEG = 30.0
_REF_COLOR = "0.62"
_CMAP = "plasma"


def _reach(sk: kin.Skeleton) -> float:
    """Longest root-to-keypoint path (m): every pose fits in a box of this half-width."""
    dist = {sk.root: 0.0}
    for b in sk.bones:
        dist[b.end] = dist[b.start] + b.length
    return max(dist.values())


def _top(x: Array) -> float:
    with metrics.quiet_nan():
        m = float(np.nanmax(x)) if np.size(x) else float("nan")
    return m if np.isfinite(m) and m > 0 else 1.0


class SkeletonCanvas:
    """A reusable figure: one panel per view, optional QAD/position-error strip, updated by :meth:`draw`.

    ``strip`` is ``(time_s (T,), mean QAD deg (T,), mean position error cm (T,))`` for the strip under the
    panels (a cursor marks the drawn instant); ``None`` draws the panels only. ``limits`` maps a view to its
    ``(left, right, bottom, top)`` in m (default: a square that holds any pose of the skeleton).
    ``animated`` draws the static parts once and then only the poses, title and cursor per :meth:`rgb`
    (blitting: ~10x faster frames; such a figure is read with :meth:`rgb`, not ``savefig``).
    """

    def __init__(self, skeleton: kin.Skeleton, views: Sequence[str] = ("front", "side", "top"),
                 strip: tuple[Array, Array, Array] | None = None, figsize: tuple[float, float] | None = None,
                 dpi: int = 100, legend: bool = True,
                 limits: dict[str, tuple[float, float, float, float]] | None = None,
                 animated: bool = False) -> None:  # fmt: skip
        unknown = [v for v in views if v not in VIEWS]
        if unknown or not views:
            raise InputError(f"unknown view(s) {unknown}; expected some of {list(VIEWS)}")
        self.skeleton = skeleton
        self.views = tuple(views)
        w = 3.3 * len(self.views) + 0.9
        h = 4.3 + (1.5 if strip is not None else 0.0)
        self.fig = Figure(figsize=figsize or (w, h), dpi=dpi, layout="constrained")
        FigureCanvasAgg(self.fig)
        grid = self.fig.add_gridspec(2 if strip is not None else 1, len(self.views),
                                     height_ratios=[4.3, 1.5] if strip is not None else None)  # fmt: skip
        self.norm = Normalize(0.0, QAD_MAX_DEG)
        self.cmap = matplotlib.colormaps[_CMAP]
        r = 1.05 * _reach(skeleton)
        limits = limits or {}
        self._ref: list[list[Line2D]] = []
        self._est: list[list[Line2D]] = []
        self._axes = []
        for j, view in enumerate(self.views):
            ax = self.fig.add_subplot(grid[0, j])
            x0, x1, y0, y1 = limits.get(view, (-r, r, -r, r))
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_aspect("equal", adjustable="box")
            ax.set_title(view, fontsize=9)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.25)
            self._ref.append([ax.plot([], [], color=_REF_COLOR, lw=5.0, solid_capstyle="round", alpha=0.8)[0]
                              for _ in skeleton.bones])  # fmt: skip
            self._est.append([ax.plot([], [], lw=2.2, marker="o", ms=2.5, mfc="k", mec="k")[0]
                              for _ in skeleton.bones])  # fmt: skip
            self._axes.append(ax)
        self._axes[0].set_ylabel("m", fontsize=8)
        sm = matplotlib.cm.ScalarMappable(norm=self.norm, cmap=self.cmap)
        cbar = self.fig.colorbar(sm, ax=self._axes, shrink=0.8, pad=0.01, extend="max")
        cbar.set_label("segment QAD (°)", fontsize=8)
        cbar.ax.tick_params(labelsize=7)
        if legend:
            handles = [Line2D([], [], color=_REF_COLOR, lw=5.0, label="reference"),
                       Line2D([], [], color=self.cmap(0.5), lw=2.2, marker="o", ms=3, mfc="k", mec="k",
                              label="estimate (colour: segment QAD)")]  # fmt: skip
            # Outside the panels, so no pose is ever hidden under it.
            self.fig.legend(handles=handles, fontsize=7, loc="outside lower center", ncol=2, frameon=False)
        self._cursor = None
        if strip is not None:
            t, q, e = strip
            ax = self.fig.add_subplot(grid[1, :])
            ax.plot(t, q, color="C0", lw=0.9, label="mean QAD (°)")
            ax.set_ylabel("QAD (°)", fontsize=8, color="C0")
            ax.set_xlabel("time (s)", fontsize=8)
            ax.set_xlim(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)
            # Head room above both curves keeps the legend off the data.
            ax.set_ylim(0, 1.45 * _top(q))
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax2 = ax.twinx()
            ax2.plot(t, e, color="C3", lw=0.9, label="mean position error (cm)")
            ax2.set_ylabel("position (cm)", fontsize=8, color="C3")
            ax2.set_ylim(0, 1.45 * _top(e))
            ax2.tick_params(labelsize=7)
            ax2.legend(handles=[*ax.get_lines(), *ax2.get_lines()], fontsize=7, loc="upper left", ncol=2,
                       framealpha=0.9)  # fmt: skip
            self._cursor = ax.axvline(float(t[0]), color="k", lw=1.0)
        self._title = self.fig.suptitle(" ", fontsize=9)
        self._animated = animated
        self._background: Any = None
        if animated:
            for a in self._moving():
                a.set_animated(True)

    def _moving(self) -> list[Any]:
        arts: list[Any] = [ln for lines in (*self._ref, *self._est) for ln in lines] + [self._title]
        return arts + ([self._cursor] if self._cursor is not None else [])

    def draw(self, p_est: Array, p_ref: Array, seg_qad_deg: Array, title: str = "",
             time_s: float | None = None) -> None:  # fmt: skip
        """Set the poses ``(K, 3)`` (m, root at the origin, already heading-aligned) and the per-segment QAD
        ``(S,)`` (degrees) that colours the estimate's bones; ``title`` heads the figure."""
        sk = self.skeleton
        colors = self.cmap(self.norm(np.nan_to_num(seg_qad_deg[sk.bone_segments], nan=0.0)))
        for j, view in enumerate(self.views):
            h, v = (np.asarray(a) for a in VIEWS[view])
            for i, b in enumerate(sk.bones):
                ends = [b.start, b.end]
                self._ref[j][i].set_data(p_ref[ends] @ h, p_ref[ends] @ v)
                line = self._est[j][i]
                line.set_data(p_est[ends] @ h, p_est[ends] @ v)
                line.set_color(colors[i])
        self._title.set_text(title)
        if self._cursor is not None and time_s is not None:
            self._cursor.set_xdata([time_s, time_s])

    def rgb(self) -> NDArray[np.uint8]:
        """The current picture as an ``(H, W, 3)`` uint8 array."""
        canvas = self.fig.canvas
        if not self._animated:
            canvas.draw()
        else:
            if self._background is None:
                canvas.draw()  # lays out and draws everything but the moving artists
                self.fig.set_layout_engine("none")  # freeze the layout so the background stays valid
                self._background = canvas.copy_from_bbox(self.fig.bbox)
            canvas.restore_region(self._background)
            for a in self._moving():
                self.fig.draw_artist(a)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def facing(q_est: Array, q_ref: Array, skeleton: kin.Skeleton) -> tuple[Array, Array]:
    """Keypoints ``(..., K, 3)`` of both poses ``(..., S, 4)``, root at the origin, turned by the inverse of
    the reference pelvis heading so that the body faces +x (NaN references give NaN keypoints)."""
    turn = rot.conjugate(kin.heading_frame(np.nan_to_num(q_ref, nan=0.0) + np.isnan(q_ref) * [1, 0, 0, 0],
                                           skeleton))[..., None, :]  # fmt: skip
    p_est = rot.rotate(turn, kin.forward_kinematics(q_est, skeleton))
    p_ref = rot.rotate(turn, kin.forward_kinematics(q_ref, skeleton))
    return p_est, p_ref


class TrialFrames:
    """Everything needed to draw any instant of one trial: poses, per-segment QAD, position errors."""

    def __init__(self, q_est: Array, trial: Any, estimator: str = "estimate", dataset: str = "") -> None:
        self.skeleton = kin.skeleton_for(trial.segments)
        self.trial = trial
        self.estimator, self.dataset = estimator, dataset
        q_ref = np.asarray(trial.quat, np.float64)
        self.qad = metrics.qad(q_est, q_ref, degrees=True)  # (T, S)
        self.p_est, self.p_ref = facing(q_est, q_ref, self.skeleton)
        err = kin.keypoint_errors(q_est, q_ref, self.skeleton)[:, kin.scored_keypoints(self.skeleton)]
        with metrics.quiet_nan():
            self.pos_cm = np.nanmean(err, axis=1)
            self.mean_qad = np.nanmean(self.qad, axis=1)
        self.time = (np.arange(trial.n_samples) / trial.fs if trial.time is None
                     else np.asarray(trial.time, np.float64) - trial.time[0])  # fmt: skip

    def index(self, time_s: float) -> int:
        """The sample nearest ``time_s`` seconds from the start; a clear error outside the trial."""
        if not self.time[0] <= time_s <= self.time[-1] + 0.5 / self.trial.fs:
            raise InputError(f"time {time_s} s is outside trial {self.trial.id!r} (0 to {self.time[-1]:.2f} s)")
        return int(np.argmin(np.abs(self.time - time_s)))

    def canvas(self, views: Sequence[str] = ("front", "side", "top"), strip: bool = True,
               dpi: int = 100, animated: bool = False) -> SkeletonCanvas:  # fmt: skip
        return SkeletonCanvas(self.skeleton, views, (self.time, self.mean_qad, self.pos_cm) if strip else None,
                              dpi=dpi, limits={v: self.limits(v) for v in views}, animated=animated)  # fmt: skip

    def limits(self, view: str, margin: float = 0.08) -> tuple[float, float, float, float]:
        """``(left, right, bottom, top)`` (m) of ``view`` holding both poses over the whole trial, so that an
        animation's axes never move."""
        h, v = (np.asarray(a) for a in VIEWS[view])
        pts = np.concatenate([self.p_est, self.p_ref], axis=1)
        with metrics.quiet_nan():
            xs, ys = pts @ h, pts @ v
            box = [np.nanmin(xs), np.nanmax(xs), np.nanmin(ys), np.nanmax(ys)]
        x0, x1, y0, y1 = (float(b) if np.isfinite(b) else d for b, d in zip(box, (-1, 1, -1, 1), strict=True))
        return x0 - margin, x1 + margin, y0 - margin, y1 + margin

    def draw(self, canvas: SkeletonCanvas, k: int) -> None:
        title = (f"{self.estimator} on {self.dataset}, trial {self.trial.id}, t = {self.time[k]:.2f} s: "
                 f"mean QAD {self.mean_qad[k]:.1f}°, mean position error {self.pos_cm[k]:.1f} cm")  # fmt: skip
        canvas.draw(self.p_est[k], self.p_ref[k], self.qad[k], title, float(self.time[k]))


def _frames_for(result: Any, trial: str | None, dataset: Any, predictions: Any) -> TrialFrames:
    from imubench.plots.source import trial_estimate

    r, tr, q = trial_estimate(result, trial, dataset, predictions)
    return TrialFrames(q, tr, estimator=r.name, dataset=r.dataset["name"])


def skeleton_figure(result: Any, trial: str | None = None, time_s: float | None = None, dataset: Any = None,
                    predictions: Any = None, views: Sequence[str] = ("front", "side", "top")) -> Figure:  # fmt: skip
    """The estimated and reference skeletons of ``trial`` at ``time_s`` seconds (default: mid-trial), with the
    trial's QAD strip. The figure's label names the instant drawn (``"t12.5s"``)."""
    frames = _frames_for(result, trial, dataset, predictions)
    canvas = frames.canvas(views)
    k = frames.index(time_s) if time_s is not None else frames.trial.n_samples // 2
    frames.draw(canvas, k)
    canvas.fig.set_label(f"t{frames.time[k]:.2f}s")
    return canvas.fig


def _ffmpeg() -> str | None:
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:  # imageio-ffmpeg ships a binary in its wheel (installed with the 'video' extra)
        import imageio_ffmpeg

        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except (ImportError, RuntimeError):
        return None


#: Frames drawn when no ``end`` is given: 20 s at 15 fps (a whole 80 s trial took 3 minutes and 39 MB as a GIF).
MAX_FRAMES = 300


def gif_durations(n_frames: int, frame_s: float) -> list[int]:
    """Per-frame GIF durations (ms, multiples of 10: GIF stores centiseconds) whose running sum stays within 5 ms of
    ``k × frame_s``, so the animation plays at its frame rate (66.7 ms frames alternate 70/60/70 ms instead of all
    being rounded to 60 ms, 11 % fast)."""
    ends = [round(100.0 * frame_s * (k + 1)) * 10 for k in range(n_frames)]
    return [b - a for a, b in zip([0, *ends[:-1]], ends, strict=True)]


def write_animation(frames: TrialFrames, out: str | os.PathLike[str], fps: float = 15.0,
                    start: float | None = None, end: float | None = None, dpi: int = 80,
                    views: Sequence[str] = ("front", "side", "top"), max_frames: int | None = MAX_FRAMES,
                    progress: bool = False) -> Path:  # fmt: skip
    """Animate ``frames`` from ``start`` to ``end`` seconds at ``fps`` into ``out`` (``.gif`` with pillow,
    ``.mp4`` with ffmpeg when one is found); returns the path. Written atomically. Without ``end``, at most
    ``max_frames`` frames are drawn (None: the whole trial), and a note says so; ``progress`` shows a bar."""
    from imubench.io import atomic_path

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"animation file must end in .gif or .mp4, got {out.name!r}")
    if fps <= 0:
        raise InputError(f"fps must be positive, got {fps}")
    ffmpeg = _ffmpeg() if suffix == ".mp4" else None
    if suffix == ".mp4" and ffmpeg is None:
        raise InputError("writing .mp4 needs ffmpeg (on PATH, or pip install 'imubench[video]'); "
                         "write a .gif instead")  # fmt: skip
    k0 = frames.index(start) if start is not None else 0
    k1 = frames.index(end) if end is not None else frames.trial.n_samples - 1
    if k1 < k0:
        raise InputError(f"end ({end} s) is before start ({start} s)")
    step = max(1, round(frames.trial.fs / fps))
    if max_frames is not None and end is None and (k1 - k0) // step + 1 > max_frames:
        k1 = k0 + step * (max_frames - 1)
        print(f"animating {max_frames} frames ({max_frames * step / frames.trial.fs:.1f} s of the trial); pass an "
              "end time (--end) or --max-frames 0 for more", file=sys.stderr)  # fmt: skip
    ks = range(k0, k1 + 1, step)
    if progress:
        from tqdm import tqdm

        ks = tqdm(ks, desc=f"animating {frames.trial.id}", unit="frame", leave=False)  # type: ignore[assignment]
    canvas = frames.canvas(views, dpi=dpi, animated=True)
    with atomic_path(out, suffix=suffix) as tmp:
        if suffix == ".gif":
            from PIL import Image

            images = []
            for k in ks:
                frames.draw(canvas, k)
                images.append(Image.fromarray(canvas.rgb()))
            durations = gif_durations(len(images), step / frames.trial.fs)
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations,
                           loop=0)  # fmt: skip
        else:
            frames.draw(canvas, k0)
            h, w, _ = canvas.rgb().shape
            cmd = [str(ffmpeg), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
                   "-s", f"{w}x{h}", "-r", f"{frames.trial.fs / step:.6g}", "-i", "-",
                   "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", "-f", "mp4", str(tmp)]  # fmt: skip
            proc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
            assert proc.stdin is not None
            try:
                for k in ks:
                    frames.draw(canvas, k)
                    proc.stdin.write(canvas.rgb().tobytes())
            finally:
                proc.stdin.close()
                rc = proc.wait()
            if rc != 0:
                raise RuntimeError(f"ffmpeg failed with exit status {rc} writing {out}")
    return out


def animate(result: Any, trial: str | None = None, out: str | os.PathLike[str] | None = None, fps: float = 15.0,
            start: float | None = None, end: float | None = None, dataset: Any = None, predictions: Any = None,
            dpi: int = 80, max_frames: int | None = MAX_FRAMES, progress: bool = False) -> Path:  # fmt: skip
    """Animate one trial of a result (estimate over reference, QAD strip under it); returns the file written.

    ``out`` defaults to ``<result folder>/<stem>__skeleton__<trial>.gif``.
    """
    frames = _frames_for(result, trial, dataset, predictions)
    if out is None:
        out = _default_path(result, frames, "skeleton", ".gif")
    return write_animation(frames, out, fps=fps, start=start, end=end, dpi=dpi, max_frames=max_frames,
                           progress=progress)  # fmt: skip


def _default_path(result: Any, frames: TrialFrames, kind: str, suffix: str) -> Path:
    from imubench.plots.source import as_result, default_dir, result_stem

    stem = result_stem(as_result(result))
    return default_dir(result) / f"{stem}__{kind}__{frames.trial.id.replace('/', '_')}{suffix}"
