"""The figures' canvas: matplotlib's Agg canvas, one fixed style, byte-identical PNG files.

Nothing here touches pyplot or the global backend: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas, drawn under matplotlib's default style (so a user's ``matplotlibrc`` does
not change the output; the font is the DejaVu Sans matplotlib ships), and saved at :data:`DPI`
without the ``Software`` PNG chunk. Same inputs, same bytes. Every method has a fixed colour
(:func:`redqp.render.palette.method_color`, the videos' too), dash pattern and marker
(:func:`method_style`) in every figure of every report.

:func:`draw_pngs` draws a report's figures in this process or in forked worker processes: a
figure spec is a closure over the results in memory, which a forked worker inherits instead of
receiving it pickled; only the PNG bytes come back, in order, so both ways write the same files.
"""

from __future__ import annotations

import io
import multiprocessing
import sys
import threading
from collections.abc import Callable, Generator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from redqp.interrupts import ignore_stop_signals, kill_workers
from redqp.render.palette import method_color, method_index

#: Resolution of every figure [dots per inch].
DPI = 150
# Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), one per method.
_DASHES: tuple[tuple[float, ...], ...] = ((), (6, 2), (1.5, 1.5), (7, 2, 1.5, 2), (3, 1.5), (9, 3), (1, 3))
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def method_style(method: str) -> dict[str, Any]:
    """Colour, dash pattern and marker of ``method``: keyword arguments of :meth:`Axes.plot`.

    Markers are placed every tenth of the line, each method shifted, so that coinciding curves
    still show every method's markers.
    """
    k = method_index(method)
    return {
        "color": method_color(method),
        "dashes": _DASHES[k % len(_DASHES)],
        "marker": _MARKERS[k % len(_MARKERS)],
        "markevery": (0.013 * (k % len(_MARKERS)), 0.1),
        "markersize": 4,
        "markerfacecolor": "none",
        "lw": 1.1,
    }


def new_figure(width: float, height: float) -> Figure:
    """An empty figure of ``width`` × ``height`` inches on its own Agg canvas (constrained layout)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


#: Colours of the PNG palette: the figures use a few line colours and their anti-aliased edges.
PNG_COLORS = 40


def png_bytes(fig: Figure) -> bytes:
    """``fig`` as an indexed-colour PNG at :data:`DPI`, no metadata chunk: equal figures give equal bytes.

    The RGBA drawing is reduced to a :data:`PNG_COLORS`-colour palette, octree without dithering
    (it keeps the greys apart from the line colours, which median cut merges at this size): about
    a quarter of the size of the full-colour file.
    """
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    fig.set_dpi(DPI)
    canvas.draw()
    image = Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB")
    indexed = image.quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
    buffer = io.BytesIO()
    indexed.save(buffer, format="png", optimize=True, dpi=(DPI, DPI))
    return buffer.getvalue()


def style() -> Any:
    """The style every figure is drawn under (matplotlib's defaults, a few sizes changed)."""
    rc: Any = dict(mpl.rcParamsDefault)  # matplotlib types rc keys as literals
    rc["backend"] = "agg"
    rc.update(
        {
            "font.family": "DejaVu Sans",
            "font.size": 9,
            "axes.titlesize": 9,
            "legend.fontsize": 7,
            "axes.grid": True,
            "grid.alpha": 0.3,
        }
    )
    return mpl.rc_context(rc=rc)


#: A figure spec: draws its figure, or returns None when it has nothing to draw.
Draw = Callable[[], Figure | None]


def draw_png(draw: Draw) -> bytes | None:
    """The PNG bytes (:func:`png_bytes`) of the figure ``draw`` draws under :func:`style`; None if it draws none."""
    with style():
        fig = draw()
        return None if fig is None else png_bytes(fig)


def can_fork() -> bool:
    """Whether figures can be drawn in forked workers: a POSIX system but macOS, and one thread here.

    Forking a process that runs other threads (a notebook kernel, a Dask client) can deadlock the
    child on a lock one of them held, and macOS's system libraries are not safe to use in a
    forked child (Python's default there is spawn); such a process draws its figures itself.
    """
    forks = "fork" in multiprocessing.get_all_start_methods() and sys.platform != "darwin"
    return forks and threading.active_count() == 1


#: The figure specs a forked worker inherited from the parent (set in the worker only).
_inherited: Sequence[Draw] = ()


def _start_worker(draws: Sequence[Draw]) -> None:
    global _inherited  # the worker's copy of the parent's specs
    ignore_stop_signals()
    _inherited = draws


def _worker_png(k: int) -> bytes | None:
    return draw_png(_inherited[k])


def draw_pngs(draws: Sequence[Draw], jobs: int = 1) -> Generator[bytes | None, None, None]:
    """The PNG bytes of every figure spec (:func:`draw_png`), in the order of ``draws``.

    With ``jobs`` > 1 (and :func:`can_fork`) up to ``jobs`` forked worker processes, never more
    than there are specs, draw spec ``k`` from the memory they inherited; spec ``k`` is yielded
    once it and every spec before it are drawn. The workers ignore SIGINT and SIGTERM: the
    parent's :class:`~redqp.interrupts.Interrupted` (or an error, or closing this generator) kills
    them. The bytes do not depend on ``jobs``.

    Raises:
        Exception: The first error in the order of ``draws`` that a spec raises (the one the
            serial pass would raise), re-raised here with the worker's traceback as its cause;
            ``BrokenProcessPool`` if a worker died (killed, out of memory).
    """
    workers = min(jobs, len(draws))
    if workers <= 1 or not can_fork():
        for draw in draws:
            yield draw_png(draw)
        return
    context = multiprocessing.get_context("fork")
    pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_start_worker, initargs=(draws,))
    try:
        futures = [pool.submit(_worker_png, k) for k in range(len(draws))]
        for future in futures:
            yield future.result()
    except BaseException:
        for process in kill_workers(pool):
            process.join()
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


__all__ = [
    "DPI",
    "PNG_COLORS",
    "Draw",
    "can_fork",
    "draw_png",
    "draw_pngs",
    "method_style",
    "new_figure",
    "png_bytes",
    "style",
]
