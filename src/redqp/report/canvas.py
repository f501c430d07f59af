"""The figures' canvas: matplotlib's Agg canvas, one fixed style, byte-identical PNG files.

Nothing here touches pyplot or the global backend: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas, drawn under matplotlib's default style (so a user's ``matplotlibrc`` does
not change the output; the font is the DejaVu Sans matplotlib ships), and saved at :data:`DPI`
without the ``Software`` PNG chunk. Same inputs, same bytes. Every method has a fixed colour,
dash pattern and marker (:func:`method_style`) in every figure of every report.
"""

from __future__ import annotations

import io
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from redqp.config.schema import METHODS

#: Resolution of every figure [dots per inch].
DPI = 150
# Okabe–Ito colours (distinguishable with the common colour-vision deficiencies), one per method.
_PALETTE = ("#000000", "#56B4E9", "#D55E00", "#009E73", "#CC79A7", "#0072B2", "#E69F00", "#F0E442")
_DASHES: tuple[tuple[float, ...], ...] = ((), (6, 2), (1.5, 1.5), (7, 2, 1.5, 2), (3, 1.5), (9, 3), (1, 3))
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")


def _method_index(method: str) -> int:
    return METHODS.index(method) if method in METHODS else len(METHODS) + sum(map(ord, method))


def method_color(method: str) -> str:
    """A fixed colour per method, the same in every figure."""
    return _PALETTE[_method_index(method) % len(_PALETTE)]


def method_style(method: str) -> dict[str, Any]:
    """Colour, dash pattern and marker of ``method``: keyword arguments of :meth:`Axes.plot`.

    Markers are placed every tenth of the line, each method shifted, so that coinciding curves
    still show every method's markers.
    """
    k = _method_index(method)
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


__all__ = ["DPI", "PNG_COLORS", "method_color", "method_style", "new_figure", "png_bytes", "style"]
