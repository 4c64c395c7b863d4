"""The swarm moving with its leader, as a GIF (Pillow) or an MP4 (ffmpeg).

Left: a window that follows the virtual leader, with the obstacles and their
safety rings (surface + the obstacle-clearance check's floor), each agent's
trail and its safety disc (half the agent-separation floor: two discs touch
when the check fires). Right: the settling error so far on a log axis, with
the tolerance. The title line names the time, each design's active gain mode
and its settling error. A second design is overlaid with hollow markers and
dashed trails.

Frames are evenly spaced over the longest run and capped (``frames``), so a
3000 s run costs what a 30 s one does. The view is the leader's frame (the
leader at the centre, the obstacle moving past), so the axes never change and
each frame only redraws what moves (blitting): about ten times faster than
redrawing the figure, which is what matplotlib's animation writers do.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Sequence

from formation.errors import AnimationError
from formation.output import destination
from formation.figures.canvas import (LEADER_COLOR, agent_style, design_color, new_figure, obstacle_center,
                     obstacle_radius, settling_parameter)

FORMATS = (".gif", ".mp4")


def check_output(path: Path) -> str:
    """The writer for ``path``'s suffix (``pillow`` or ``ffmpeg``), or an :class:`AnimationError`."""
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise AnimationError(f"--out: expected a file ending in .gif or .mp4, got {str(path)!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise AnimationError("--out: writing .mp4 needs ffmpeg, which is not installed "
                             "(apt-get install ffmpeg, brew install ffmpeg or conda install ffmpeg); "
                             "or write a .gif, which needs nothing more")
    return "pillow" if suffix == ".gif" else "ffmpeg"


def frame_indices(length: int, frames: int):
    """``frames`` (at most ``length``) evenly spaced step indices from 0 to ``length - 1``."""
    import numpy as np

    count = max(2, min(frames, length))
    return np.unique(np.linspace(0, length - 1, count).round().astype(int))


def animate(scenario, traces: Sequence, labels: Sequence[str], path: Path, fps: int = 12,
            frames: int = 120, trail: float = 20.0, dpi: int = 80, progress=None) -> Path:
    """Write the animation of one or two recorded runs to ``path`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    scenario : Scenario
        The scenario simulated (obstacles, checks' floors, modes, tolerance).
    traces : sequence of Trace
        One or two recorded runs; positions ``(T, A, D)`` (x-y drawn), error ``(T,)``.
    labels : sequence of str
        One label per trace.
    path : Path
        Output file; its suffix picks the writer.
    fps : int
        Frames per second of the file.
    frames : int
        Largest number of frames.
    trail : float
        Length of each agent's trail, s.
    dpi : int
        Resolution (the figure is 10 x 4.6 inches).
    progress : callable, optional
        Called with no argument after each frame is drawn (a progress bar's step).

    Returns
    -------
    Path
    """
    writer_name = check_output(path)
    if not 1 <= len(traces) <= 2 or len(traces) != len(labels):
        raise AnimationError(f"--design: expected one or two designs, got {len(traces)}")
    longest = max(traces, key=lambda t: len(t.time))
    times = longest.time[frame_indices(len(longest.time), frames)]
    scene = _Scene(scenario, traces, labels, trail, dpi)
    images = []
    for t in times:
        images.append(scene.frame(float(t)))
        if progress is not None:
            progress()
    path = destination(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(handle)
    try:
        (_write_gif if writer_name == "pillow" else _write_mp4)(images, temporary, fps)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return path


def _write_gif(images, path: str, fps: int) -> None:
    """Frames ``(H, W, 4)`` uint8 to an endlessly looping GIF with Pillow.

    One palette for every frame, taken from the first, middle and last frames
    together: quantising each frame on its own costs several times more and
    makes colours flicker.
    """
    import numpy as np
    from PIL import Image

    sample = np.concatenate([images[0], images[len(images) // 2], images[-1]], axis=0)[..., :3]
    palette = Image.fromarray(sample).quantize(colors=128, method=Image.Quantize.FASTOCTREE)
    frames = [Image.fromarray(image[..., :3]).quantize(palette=palette, dither=Image.Dither.NONE)
              for image in images]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:],
                   duration=round(1000 / fps), loop=0)


def _write_mp4(images, path: str, fps: int) -> None:
    """Frames ``(H, W, 4)`` uint8 piped raw into ffmpeg (H.264, yuv420p: plays everywhere)."""
    import subprocess

    height, width = images[0].shape[:2]
    command = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{width}x{height}", "-r", str(fps), "-i", "-",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", "-vcodec", "libx264",
               "-f", "mp4", path]
    done = subprocess.run(command, input=b"".join(image.tobytes() for image in images),
                          capture_output=True, check=False)
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip().splitlines()
        raise AnimationError(f"--out: ffmpeg failed: {message[-1] if message else done.returncode}")


class _Scene:
    """The figure in the leader's frame; :meth:`frame` draws one time by blitting."""

    def __init__(self, scenario, traces, labels, trail: float, dpi: int):
        import numpy as np
        from matplotlib.patches import Circle

        self.traces, self.labels, self.trail = traces, labels, trail
        self.modes = scenario.modes
        self.figure = fig = new_figure((10.0, 4.8))
        fig.set_dpi(dpi)
        grid = fig.add_gridspec(1, 2, width_ratios=(1.0, 1.0))
        self.world = world = fig.add_subplot(grid[0])
        self.errors = errors = fig.add_subplot(grid[1])
        separation, clearance = _floors(scenario)
        self.obstacles = []                                   # (patch, obstacle) moved each frame
        for index, obstacle in enumerate(scenario.model.obstacles):
            c = obstacle_center(obstacle, 0.0)
            if c is None:
                continue
            radius = obstacle_radius(traces[0], index, obstacle)
            self.obstacles.append((world.add_patch(Circle(tuple(c), radius, facecolor="0.6",
                                                          edgecolor="0.3", alpha=0.6)), obstacle))
            if clearance:
                self.obstacles.append((world.add_patch(Circle(tuple(c), radius + clearance,
                                                              fill=False, edgecolor="0.2", linestyle=":",
                                                              linewidth=1.0)), obstacle))
        half = _window(traces)
        world.plot([0.0], [0.0], "o", color=LEADER_COLOR, markersize=6, label="virtual leader")
        self.trails, self.bodies, self.discs, self.curves, self.now = [], [], [], [], []
        for k, trace in enumerate(traces):
            hollow = k > 0
            trails, bodies, discs = [], [], []
            for agent in range(trace.positions.shape[1]):
                style = agent_style(agent)
                trails.append(world.plot([], [], "--" if hollow else "-", color=style["color"],
                                         linewidth=1.0, alpha=0.8)[0])
                bodies.append(world.plot([], [], style["marker"], color=style["color"], markersize=6,
                                         markerfacecolor="white" if hollow else style["color"],
                                         label=f"agent {agent + 1}" if k == 0 else None)[0])
                if separation:
                    discs.append(world.add_patch(Circle((0.0, 0.0), separation / 2, fill=False,
                                                        edgecolor=style["color"], linewidth=0.8)))
            self.trails.append(trails)
            self.bodies.append(bodies)
            self.discs.append(discs)
            error = np.where(trace.error > 0, trace.error, np.nan)
            self.curves.append((errors.plot([], [], color=design_color(k), label=labels[k])[0], error))
            self.now.append(errors.plot([], [], "o", color=design_color(k), markersize=5)[0])
        if len(traces) > 1:
            world.plot([], [], "-", color="0.3", label=f"{labels[0]}: filled, solid trail")
            world.plot([], [], "--", color="0.3", label=f"{labels[1]}: hollow, dashed trail")
        if separation:
            world.plot([], [], "o", markerfacecolor="none", markeredgecolor="0.3",
                       label=f"agent safety disc ({separation:g} m apart)")
        if clearance:
            world.plot([], [], ":", color="0.2", label=f"obstacle + {clearance:g} m clearance")
        world.set(xlim=(-half, half), ylim=(-half, half), xlabel="x - x_leader [m]",
                  ylabel="y - y_leader [m]", title=f"leader's frame, {trail:g} s trails")
        world.set_aspect("equal", adjustable="box")
        world.grid(True, alpha=0.3)
        world.legend(loc="upper left", fontsize="x-small", ncol=2, framealpha=0.8)
        tolerance, unit = settling_parameter(scenario, "tolerance")
        if tolerance is not None:
            errors.axhline(float(tolerance), color="black", linestyle="--", linewidth=1.0,
                           label=f"tolerance {float(tolerance):g} {unit}")
        values = np.concatenate([c[1] for c in self.curves])
        low = float(np.nanmin(values)) if np.any(np.isfinite(values)) else 1e-3
        high = float(np.nanmax(values)) if np.any(np.isfinite(values)) else 1.0
        if tolerance is not None:
            low = min(low, float(tolerance))
        errors.set_xlim(0.0, max(float(t.time[-1]) for t in traces))
        errors.set_yscale("log")
        errors.set_ylim(low / 2, high * 2)
        errors.set(xlabel="time [s]", ylabel=f"formation velocity error [{unit or '-'}]",
                   title="settling error so far")
        errors.grid(True, which="major", alpha=0.3)
        errors.legend(loc="upper right", fontsize="x-small")
        # the suptitle's space is reserved by the layout; the placeholder is as long as the status
        self.status = fig.suptitle(self._status(0.0, traces), fontsize="small", family="monospace")
        fig.canvas.draw()                       # lay out once, then freeze the layout
        fig.set_layout_engine("none")
        self.moving = [self.status, *[p for p, _ in self.obstacles], *self.now,
                       *[c for c, _ in self.curves]]
        for group in (self.trails, self.bodies, self.discs):
            for per_design in group:
                self.moving.extend(per_design)
        for artist in self.moving:
            artist.set_animated(True)
        fig.canvas.draw()
        self.background = fig.canvas.copy_from_bbox(fig.bbox)

    def _status(self, t: float, states) -> str:
        """``t = 12.3 s | label: mode, error 0.05`` (placeholder states while laying out)."""
        if states and not isinstance(states[0], str):
            states = [f"{label}: avoidance, error 0.000" for label in self.labels]
        return f"t = {t:6.1f} s | " + " | ".join(states)

    def frame(self, t: float):
        """The RGBA image ``(H, W, 4)`` of simulated time ``t`` (a finished run stays at its end)."""
        import numpy as np

        states, leader = [], None
        for k, trace in enumerate(self.traces):
            i = int(np.clip(np.searchsorted(trace.time, t - 1e-9), 0, len(trace.time) - 1))
            here = trace.leader_position[i, :2]
            leader = here if leader is None else leader
            first = int(np.searchsorted(trace.time, trace.time[i] - self.trail))
            for agent, (line, body) in enumerate(zip(self.trails[k], self.bodies[k])):
                path = trace.positions[first:i + 1, agent, :2] - trace.leader_position[first:i + 1, :2]
                line.set_data(path[:, 0], path[:, 1])
                body.set_data([path[-1, 0]], [path[-1, 1]])
                if self.discs[k]:
                    self.discs[k][agent].center = tuple(path[-1])
            curve, error = self.curves[k]
            curve.set_data(trace.time[:i + 1], error[:i + 1])
            self.now[k].set_data([trace.time[i]], [error[i]])
            code = int(trace.mode[i])
            mode = self.modes[code] if code < len(self.modes) else str(code)
            ended = ", ended" if t > trace.time[-1] + 1e-9 else ""
            states.append(f"{self.labels[k]}: {mode}, error {trace.error[i]:.3g}{ended}")
        for patch, obstacle in self.obstacles:
            patch.center = tuple(obstacle_center(obstacle, t) - leader)
        self.status.set_text(self._status(t, states))
        canvas = self.figure.canvas
        canvas.restore_region(self.background)
        for artist in self.moving:
            (artist.axes or self.figure).draw_artist(artist)
        return np.asarray(canvas.buffer_rgba()).copy()


def _floors(scenario) -> tuple[float, float]:
    """The agent-separation and obstacle-clearance floors of the scenario's checks (0 if none)."""
    separation = clearance = 0.0
    for check in scenario.model.checks:
        separation = float(getattr(check, "min_distance", separation) or separation)
        clearance = float(getattr(check, "min_clearance", clearance) or clearance)
    return separation, clearance


def _window(traces) -> float:
    """Half-width (m) of the leader-following view: most of the swarm's spread, 25 to 150 m."""
    import numpy as np

    spread = max(float(np.percentile(np.max(np.linalg.norm(
        t.positions[..., :2] - t.leader_position[:, None, :2], axis=-1), axis=1), 90)) for t in traces)
    return float(np.clip(1.3 * spread, 25.0, 150.0))
