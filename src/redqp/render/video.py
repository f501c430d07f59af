"""Videos of recorded runs: frames rendered offscreen with ``mujoco.Renderer``, tiled, labelled, encoded.

Frame ``k`` shows time ``t_k = start + k · speed / fps`` [s] of every run, for ``k = 0 … N − 1``,
``N = ⌊(end − start) · fps / speed⌋ + 1``; a run that ends earlier (a diverged one) holds its last
pose. Several runs are tiles of one video, row by row, each ``width × height`` pixels and
labelled with its method and α (Pillow's ImageDraw); the time is written on the first tile. MP4
(H.264, yuv420p, through ``imageio`` with the ``ffmpeg`` that ``imageio-ffmpeg`` bundles) or GIF
(Pillow; frame delays are whole hundredths of a second). The bytes depend only on the traces and
the options (on one machine: the GL library renders them).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

from redqp.atomic import atomic_path, atomic_write
from redqp.errors import RenderError
from redqp.render.backend import INSTALL_HINT
from redqp.render.replay import Replay
from redqp.render.scene import (
    Overlay,
    View,
    add_backdrop,
    add_floor,
    add_key_light,
    add_overlays,
    body_points,
    default_view,
    scene_option,
)

FloatArray = NDArray[np.float64]
Frame = NDArray[np.uint8]

#: The file types :func:`write_video` writes, by suffix.
FORMATS = (".mp4", ".gif")


@dataclass(frozen=True)
class VideoOptions:
    """How a video is made.

    Attributes:
        fps: Frames per second of the video [1/s].
        width: Width of one tile [px] (even for MP4).
        height: Height of one tile [px] (even for MP4).
        camera: An MJCF camera of the model by name; ``None``: the default camera framing the arm and the path.
        start: First instant shown [s] (trace time); ``None``: the start of the traces.
        end: Last instant shown [s]; ``None``: the end of the longest trace.
        speed: Simulated seconds per second of video [-].
        columns: Tiles per row; ``None``: ``⌈√(runs)⌉``.
    """

    fps: float = 30.0
    width: int = 640
    height: int = 480
    camera: str | None = None
    start: float | None = None
    end: float | None = None
    speed: float = 1.0
    columns: int | None = None

    def check(self, suffix: str) -> None:
        """Refuse options no video can be made with (one line naming the option and what is allowed)."""
        if suffix not in FORMATS:
            raise RenderError(f"--out: {suffix or 'no suffix'!r} is not a video type; allowed: {', '.join(FORMATS)}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise RenderError(f"--fps {self.fps:g}: allowed: a number > 0")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise RenderError(f"--speed {self.speed:g}: allowed: a number > 0")
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise RenderError(f"--size {self.width}x{self.height}: allowed: 16 to 4096 pixels each way")
        if suffix == ".mp4" and (self.width % 2 or self.height % 2):
            raise RenderError(f"--size {self.width}x{self.height}: an MP4 (yuv420p) needs an even width and height")


def frame_times(start: float, end: float, fps: float, speed: float) -> FloatArray:
    """The instants [s] of the frames: ``start + k · speed / fps`` up to ``end`` (at least one)."""
    count = math.floor((end - start) * fps / speed + 1e-9) + 1
    return start + np.arange(max(count, 1)) * (speed / fps)


def _interval(replays: Sequence[Replay], options: VideoOptions) -> tuple[float, float]:
    first = min(r.start for r in replays)
    last = max(r.end for r in replays)
    start = first if options.start is None else options.start
    end = last if options.end is None else options.end
    if not (first <= start <= last):
        raise RenderError(f"--start {start:g}: allowed: a time within the traces, {first:g} to {last:g} s")
    if not (start <= end):
        raise RenderError(f"--end {end:g}: allowed: a time at or after --start ({start:g} s), up to {last:g} s")
    return start, min(end, last)


@cache
def _font(height: int) -> ImageFont.FreeTypeFont:
    """DejaVu Sans (matplotlib's own copy: the same glyphs everywhere, Greek included) for a tile ``height`` px high."""
    from matplotlib import font_manager

    path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans"), fallback_to_default=True)
    return ImageFont.truetype(path, max(11, round(height / 22)))


def _label(image: Image.Image, text: str, corner: str) -> None:
    """``text`` in white on a dark box in the ``corner`` (``"top"`` left or ``"bottom"`` left) of ``image``."""
    draw = ImageDraw.Draw(image)
    font = _font(image.height)
    left, top, right, bottom = draw.textbbox((0, 0), text, font=font)
    pad = max(3, round(image.height / 80))
    x = pad
    y = pad if corner == "top" else image.height - (bottom - top) - 3 * pad
    draw.rectangle((x, y, x + right - left + 2 * pad, y + bottom - top + 2 * pad), fill=(30, 32, 38))
    draw.text((x + pad - left, y + pad - top), text, fill=(255, 255, 255), font=font)


class TileRenderer:
    """Renders the frames of one run's tile: the model at an instant, its overlays and its label.

    Raises:
        RenderError: No OpenGL backend can be had (the message says what to install), or the
            camera asked for is not in the model.
    """

    def __init__(self, replay: Replay, options: VideoOptions, view: View, extent: float, label: str) -> None:
        self.replay = replay
        self.label = label
        self.model = model = replay.robot.mj_model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, options.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, options.height)
        model.vis.headlight.ambient[:] = 0.4
        model.vis.headlight.diffuse[:] = 0.6
        model.vis.headlight.specular[:] = 0.2
        model.vis.map.zfar = max(
            float(model.vis.map.zfar), 20.0 * (view.distance + extent) / max(model.stat.extent, 1e-9)
        )
        self.data = mujoco.MjData(model)
        self.option = scene_option(model)
        self.camera: mujoco.MjvCamera | str = view.camera()
        if options.camera is not None:
            names = [model.camera(i).name for i in range(model.ncam)]
            if options.camera not in names:
                raise RenderError(
                    f"--camera {options.camera!r}: run {replay.name!r} has no such camera; "
                    f"allowed: {', '.join(repr(n) for n in names) if names else 'none (the model has no camera)'}"
                )
            self.camera = options.camera
        self.renderer = open_renderer(model, options.width, options.height)
        scene = self.renderer.scene
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            scene.flags[flag] = False
        self.sizes = Overlay.of(extent, options.height)
        self.view = view
        self.extent = extent

    def frame(self, time: float) -> Image.Image:
        """The tile at ``time`` [s], labelled with the run's method and α."""
        self.replay.pose(self.data, time)
        self.renderer.update_scene(self.data, self.camera, self.option)
        scene = self.renderer.scene
        cam = scene.camera[0]
        depth = float(np.max((self.replay.tool - np.asarray(cam.pos)) @ np.asarray(cam.forward)))
        add_key_light(scene)
        add_floor(scene, self.replay, self.data, self.extent)
        add_backdrop(scene, max(depth, self.view.distance) + 0.6 * self.extent)
        lift = -0.01 * self.extent * np.asarray(cam.forward, dtype=float)
        add_overlays(scene, self.replay, self.data, time, self.sizes, lift)
        image = Image.fromarray(self.renderer.render())
        _label(image, self.label, "top")
        return image

    def close(self) -> None:
        self.renderer.close()


def open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` of ``width × height`` pixels, or a :class:`RenderError` saying what GL is missing."""
    try:
        with warnings.catch_warnings():  # glfw warns before it fails; the error below says it all
            warnings.simplefilter("ignore")
            return mujoco.Renderer(model, height, width)
    except Exception as exc:  # the backends raise ImportError, RuntimeError, mujoco.FatalError, GL errors
        backend = os.environ.get("MUJOCO_GL", "unset (glfw, which needs a display)")
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RenderError(
            f"no OpenGL backend for offscreen rendering (MUJOCO_GL={backend}: {reason}); {INSTALL_HINT}"
        ) from None


def _extent(replays: Sequence[Replay], start: float, end: float) -> float:
    """The largest side [m] of the box around the arms' bodies and the references over [start, end] [s]."""
    times = np.linspace(start, end, 8)
    points = np.vstack([body_points(r, mujoco.MjData(r.robot.mj_model), times) for r in replays])
    points = np.vstack([points, *(r.reference for r in replays)])
    return float(np.max(np.ptp(points, axis=0))) or 1.0


def frames(replays: Sequence[Replay], options: VideoOptions) -> Iterator[Frame]:
    """Every frame of the video of ``replays`` (tiles row by row), as (H, W, 3) ``uint8`` arrays."""
    if not replays:
        raise RenderError("no run to render")
    start, end = _interval(replays, options)
    columns = options.columns or math.ceil(math.sqrt(len(replays)))
    rows = math.ceil(len(replays) / columns)
    groups: dict[tuple[str, bytes], list[Replay]] = {}
    for r in replays:  # runs of one arm share a camera, so that their tiles compare
        groups.setdefault(r.arm_key(), []).append(r)
    views = {key: default_view(g, start, end, options.width / options.height) for key, g in groups.items()}
    extents = {key: _extent(g, start, end) for key, g in groups.items()}
    several = len({r.experiment for r in replays}) > 1
    tiles: list[TileRenderer] = []
    try:
        for r in replays:
            key = r.arm_key()
            tiles.append(TileRenderer(r, options, views[key], extents[key], r.label(experiment=several)))
        for t in frame_times(start, end, options.fps, options.speed):
            canvas = Image.new("RGB", (columns * options.width, rows * options.height), (255, 255, 255))
            for k, tile in enumerate(tiles):
                canvas.paste(tile.frame(float(t)), ((k % columns) * options.width, (k // columns) * options.height))
            first = canvas.crop((0, 0, options.width, options.height))
            _label(first, f"t = {t:.2f} s", "bottom")
            canvas.paste(first, (0, 0))
            yield np.asarray(canvas)
    finally:
        for tile in tiles:
            tile.close()


@dataclass(frozen=True)
class VideoSummary:
    """What :func:`write_video` wrote: the file, its frame count and size [px], and its last frame."""

    path: Path
    frames: int
    width: int
    height: int
    last: Frame


def _write_mp4(frames_: Iterator[Frame], path: Path, fps: float) -> tuple[int, Frame | None]:
    import imageio.v2 as imageio

    count, last = 0, None
    writer = imageio.get_writer(
        path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=2,
        ffmpeg_log_level="error",
        output_params=["-fflags", "+bitexact", "-map_metadata", "-1"],
    )
    try:
        for frame in frames_:
            writer.append_data(frame)
            count, last = count + 1, frame
    finally:
        writer.close()
    return count, last


def _write_gif(frames_: Iterator[Frame], path: Path, fps: float) -> tuple[int, Frame | None]:
    images = []
    last = None
    for frame in frames_:
        images.append(Image.fromarray(frame).quantize(256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))
        last = frame
    if not images:
        return 0, None
    delay = max(10, round(100.0 / fps) * 10)  # [ms], whole hundredths of a second
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=delay, loop=0, optimize=False)
    return len(images), last


def write_video(replays: Sequence[Replay], path: str | Path, options: VideoOptions) -> VideoSummary:
    """Render ``replays`` into ``path`` (``.mp4`` or ``.gif``), written atomically (temporary file, rename).

    Raises:
        RenderError: Bad options, an unknown camera, or no OpenGL backend.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    options.check(suffix)
    write = _write_mp4 if suffix == ".mp4" else _write_gif
    with atomic_path(path) as tmp:
        count, last = write(frames(replays, options), tmp, options.fps)
    assert last is not None  # frame_times gives at least one frame
    return VideoSummary(path, count, last.shape[1], last.shape[0], last)


def write_png(frame: Frame, path: str | Path) -> None:
    """``frame`` as a PNG file (the poster of a video), written atomically."""
    import io

    buffer = io.BytesIO()
    Image.fromarray(frame).save(buffer, format="PNG", optimize=False)
    atomic_write(Path(path), buffer.getvalue())


__all__ = [
    "FORMATS",
    "TileRenderer",
    "VideoOptions",
    "VideoSummary",
    "frame_times",
    "frames",
    "write_png",
    "write_video",
]
