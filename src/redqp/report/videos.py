"""The report's videos (``report.video``): short MP4s with a poster frame in ``figures/``.

``report.video: auto`` makes one video per experiment, its methods side by side (one column per
method, one row per α; a seed sweep shows its smallest seed, like the figures);
``report.video: [RUN, ...]`` one video per entry, the runs a name or glob pattern matches side by
side. Files: ``figures/<experiment>_video.mp4`` (auto) or ``figures/video_<entry>.mp4``, each with
its poster, the last frame (the whole tool path drawn), as ``.png``.

Videos need the traces: where they are absent (a clone) the videos are not rendered, existing
ones are kept (never deleted) and the report links every video file that exists, so that a
report rebuilt without traces is the one committed. Where no OpenGL backend can be had, the
videos are skipped with one warning saying what to install, and the report is written without
the videos it could not make.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from fnmatch import fnmatchcase

from redqp.config.plan import UNSAFE
from redqp.errors import RenderError
from redqp.render.replay import replays_of_rows
from redqp.render.video import VideoOptions, write_png, write_video
from redqp.report.blocks import VideoBlock
from redqp.report.data import ResultsData
from redqp.report.runs import RunView
from redqp.results.store import ResultsStore

#: Size of one tile [px], frames per second and simulated seconds per second of the report's videos.
TILE = (320, 240)
FPS = 12.0
SPEED = 5.0


@dataclass(frozen=True)
class VideoSpec:
    """One video of the report: its file stem in ``figures/``, the experiment it is shown under, its runs."""

    stem: str
    experiment: str
    runs: tuple[RunView, ...]
    columns: int
    source: str

    @property
    def path(self) -> str:
        return f"figures/{self.stem}.mp4"

    @property
    def poster(self) -> str:
        return f"figures/{self.stem}.png"


def _grid(runs: list[RunView]) -> tuple[tuple[RunView, ...], int]:
    """The runs as tiles: one column per method, one row per α, when every pair is there; else a square."""
    methods = list(dict.fromkeys(r.method for r in runs))
    alphas = list(dict.fromkeys(r.alpha for r in runs))
    if len(runs) == len(methods) * len(alphas) and len({(r.method, r.alpha) for r in runs}) == len(runs):
        ordered = sorted(runs, key=lambda r: (alphas.index(r.alpha), methods.index(r.method)))
        return tuple(ordered), len(methods)
    return tuple(runs), math.ceil(math.sqrt(len(runs)))


def video_specs(data: ResultsData) -> list[VideoSpec]:
    """The videos ``report.video`` asks for (an entry matching no run gives none)."""
    setting = data.settings.video
    if setting is None:
        return []
    specs = []
    if setting == "auto":
        for experiment in data.experiments():
            runs = [r for r in data.first_samples(data.of(experiment)) if r.row.get("trace")]
            if runs:
                tiles, columns = _grid(runs)
                specs.append(VideoSpec(f"{experiment}_video", experiment, tiles, columns, "auto"))
        return specs
    for pattern in setting:
        runs = [r for r in data.runs if fnmatchcase(r.name, pattern) and r.row.get("trace")]
        if runs:
            stem = "video_" + UNSAFE.sub("_", pattern.replace("/", "__").replace("*", "all"))
            tiles, columns = _grid(runs)
            specs.append(VideoSpec(stem, runs[0].experiment, tiles, columns, pattern))
    return specs


def write_videos(data: ResultsData, warn: Callable[[str], None]) -> list[str]:
    """Render every video of :func:`video_specs` whose traces are all present; return the files written.

    An entry of ``report.video`` that matches no run, and a missing OpenGL backend (after which
    nothing more is tried), are reported through ``warn``; videos whose traces are absent are
    left as they are.
    """
    setting = data.settings.video
    if isinstance(setting, list):
        for pattern in setting:
            if not any(fnmatchcase(r.name, pattern) for r in data.runs):
                warn(f"report.video: {pattern!r} matches no run of {data.root / 'results.csv'}; no video for it")
    store = ResultsStore(data.root)
    written: list[str] = []
    for spec in video_specs(data):
        if not all((data.root / r.row["trace"]).is_file() for r in spec.runs):
            continue
        options = VideoOptions(FPS, TILE[0], TILE[1], speed=SPEED, columns=spec.columns)
        try:
            summary = write_video(replays_of_rows(store, [r.row for r in spec.runs]), data.root / spec.path, options)
        except RenderError as exc:
            warn(f"report videos not rendered: {exc}")
            break
        write_png(summary.last, data.root / spec.poster)
        written += [spec.path, spec.poster]
    return written


def _caption(spec: VideoSpec) -> str:
    layout = (
        "one column per method and one row per α"
        if spec.columns > 1 and len(spec.runs) > spec.columns
        else "the runs side by side"
    )
    return (
        f"Video (MP4, {SPEED:g}× real time; the poster is its last frame): the arm replayed from each run's trace on "
        f"its own model, {layout}, each tile labelled with its method and α. The reference path is drawn in grey, "
        "the tool's path so far in the method's colour (on top of the reference wherever it tracks), a joint "
        "outside its range as a red sphere on its axis, pose tasks with the desired (faint) and actual tool frames."
    )


def video_blocks(data: ResultsData, experiment: str) -> list[VideoBlock]:
    """The blocks of the videos shown under ``experiment`` whose files exist (rendered now or before)."""
    return [
        VideoBlock(spec.path, spec.poster, f"{experiment}: video", _caption(spec))
        for spec in video_specs(data)
        if spec.experiment == experiment and (data.root / spec.path).is_file() and (data.root / spec.poster).is_file()
    ]


__all__ = ["FPS", "SPEED", "TILE", "VideoSpec", "video_blocks", "video_specs", "write_videos"]
