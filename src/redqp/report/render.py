"""Write ``report.md``, ``report.html`` and ``figures/*.png`` for a results folder.

Inputs (committed): ``results.csv``, ``metadata.json``, ``plotdata/`` and ``notes.md`` if any
(and the comparison file, whose ``report:`` settings are kept in ``plotdata/report.json``).
Outputs: ``report.md``, ``report.html`` (linking the figure files) and ``figures/``. When the
traces (``traces/``) are present, ``plotdata/`` is first rewritten from them; a clone without
traces redraws from the committed plot data. The report is a pure function of the inputs:
:func:`render_report` run twice, or in a clone, writes the same bytes.

Rendering is two passes: the sections (:data:`redqp.report.sections.SECTIONS`, in the order of
``report.sections``) return blocks, figures as specs; then each figure is drawn (in this process or
in forked workers, see :func:`redqp.report.canvas.draw_pngs`: the same bytes) and written, by
this process alone and in order, so that an interrupt keeps every figure written before it. A
figure that cannot be drawn (no plot data for its runs) is never deleted: figures are removed only
when their experiment was drawn in this pass and no longer produces them. Before the figures, the
videos of ``report.video`` are rendered where the traces are (:mod:`redqp.report.videos`); video
files are never deleted, and the report links those that exist.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import closing
from fnmatch import fnmatch
from pathlib import Path

from redqp.atomic import atomic_write
from redqp.config.report_spec import FIGURE_KINDS, ReportSpec
from redqp.report import canvas, plotdata
from redqp.report.blocks import Block, FigureBlock
from redqp.report.data import ResultsData, load_results
from redqp.report.document import to_html, to_markdown
from redqp.report.figure_sections import drawn_runs
from redqp.report.sections import SECTIONS
from redqp.report.videos import write_videos

#: File names (patterns) of the figures drawn from the whole comparison rather than one experiment.
WIDE_FIGURES = ("robustness_rms.png", "distribution_*.png")


def build_blocks(data: ResultsData) -> list[Block]:
    """The report's blocks, section by section in the order of ``data.settings.sections``."""
    blocks: list[Block] = []
    for name in data.settings.sections:
        blocks += SECTIONS[name](data)
    return blocks


def _draw(data: ResultsData, blocks: list[Block], jobs: int) -> tuple[list[Block], list[Path]]:
    """Draw every figure spec into ``data.root`` (in ``jobs`` workers); drop the specs that draw nothing.

    Only this process writes: each figure as soon as it and the ones before it are drawn.
    """
    specs = [(block, block.draw) for block in blocks if isinstance(block, FigureBlock) and block.draw is not None]
    empty: set[int] = set()
    written: list[Path] = []
    with closing(canvas.draw_pngs([draw for _, draw in specs], jobs)) as pngs:
        for (block, _), png in zip(specs, pngs, strict=True):  # strict: reads pngs to its end (the pool's shutdown)
            if png is None:
                empty.add(id(block))
                continue
            path = data.root / block.path
            atomic_write(path, png)
            written.append(path)
    return [block for block in blocks if id(block) not in empty], written


def _remove_stale(data: ResultsData, written: list[Path]) -> None:
    """Remove figures of a drawn experiment (or the comparison-wide ones) that this report no longer writes."""
    drawn = {p.name for p in written}
    prefixes = {
        p.name.rsplit("_", 1)[0] for p in written if p.name.rsplit("_", 1)[-1].removesuffix(".png") in FIGURE_KINDS
    }
    for old in sorted((data.root / "figures").glob("*.png")):
        if old.name in drawn:
            continue
        stem, _, kind = old.stem.rpartition("_")
        if (stem in prefixes and kind in FIGURE_KINDS) or (written and any(fnmatch(old.name, p) for p in WIDE_FIGURES)):
            old.unlink()


def _stderr(line: str) -> None:
    print(f"warning: {line}", file=sys.stderr)


def render_report(
    root: str | Path,
    settings: ReportSpec | None = None,
    jobs: int = 1,
    videos: bool = True,
    warn: Callable[[str], None] = _stderr,
) -> list[Path]:
    """Write ``report.md``, ``report.html``, the figures and the videos of a results folder; return the paths.

    Args:
        root: The results folder.
        settings: The comparison's ``report:`` settings; stored in ``plotdata/report.json`` when
            given, read from there when not (defaults when there is none).
        jobs: Worker processes drawing the figures (:func:`redqp.report.canvas.draw_pngs`); 1
            draws them in this process. The files do not depend on it.
        videos: Render the videos of ``report.video`` (:mod:`redqp.report.videos`) where the
            traces are; ``False`` leaves the video files as they are. Either way the report links
            every video file that exists.
        warn: Called with each warning line (a ``report.video`` entry matching no run, no
            OpenGL backend); default: printed to stderr.

    Raises:
        ResultsError: The folder holds no results, or a file is unreadable.
    """
    root = Path(root)
    if settings is not None:  # without videos, the settings of the files written before report.video existed
        plotdata.write_settings(root, settings.model_dump(exclude={"video"} if settings.video is None else None))
    data = load_results(root, settings, plots=False)
    plotdata.refresh(data.root, data.rows, drawn_runs(data), plotdata.stored_fields(data.settings.figures))
    data = load_results(root, data.settings)
    movies = write_videos(data, warn) if videos else []
    blocks, written = _draw(data, build_blocks(data), jobs)
    title = f"redqp report: {data.metadata.get('comparison') or data.root.resolve().name}"
    md = data.root / "report.md"
    page = data.root / "report.html"
    markdown = to_markdown(blocks)
    atomic_write(md, markdown.encode("utf-8"))
    atomic_write(page, to_html(markdown, title).encode("utf-8"))
    _remove_stale(data, written)
    return [md, page, *written, *(data.root / m for m in movies)]


__all__ = ["WIDE_FIGURES", "build_blocks", "render_report"]
