"""The blocks a report is made of: headings, paragraphs, tables and figure specs, each with a caption.

Sections are pure functions of the results returning these blocks; a :class:`FigureBlock` holds
how to draw its figure (``draw``), and the renderer draws every figure in a separate pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from matplotlib.figure import Figure

#: Tables wider than this many columns are split, the first :attr:`Table.key_columns` repeated.
MAX_COLUMNS = 9


@dataclass(frozen=True)
class Heading:
    """A section title."""

    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of Markdown (inline ``code``, ``**bold**``, lists)."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table and the one-line caption under it.

    ``key_columns`` leading columns identify a row; when the table is split (:meth:`parts`) they
    are repeated in every part. ``align`` is one letter per column, ``l`` or ``r`` (default: all
    left); an empty caption writes none.
    """

    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""
    key_columns: int = 1
    align: str = ""

    def parts(self, max_columns: int = MAX_COLUMNS) -> list[Table]:
        """The table split into tables of at most ``max_columns`` columns (itself when narrow enough)."""
        if len(self.headers) <= max_columns or self.key_columns >= max_columns:
            return [self]
        keys = self.key_columns
        width = max_columns - keys
        rest = range(keys, len(self.headers))
        chunks = [list(rest[i : i + width]) for i in range(0, len(rest), width)]
        out = []
        for k, chunk in enumerate(chunks):
            columns = [*range(keys), *chunk]
            caption = self.caption if k == len(chunks) - 1 else f"Part {k + 1} of {len(chunks)}; continued below."
            if k == len(chunks) - 1 and len(chunks) > 1:
                caption = f"Part {k + 1} of {len(chunks)}. {self.caption}"
            out.append(
                Table(
                    tuple(self.headers[c] for c in columns),
                    tuple(tuple(row[c] for c in columns) for row in self.rows),
                    caption,
                    keys,
                    "".join(self.align[c] for c in columns) if self.align else "",
                )
            )
        return out


@dataclass(frozen=True)
class FigureBlock:
    """A figure: its file (relative to the results folder), alt text, caption and how to draw it."""

    path: str
    alt: str
    caption: str
    draw: Callable[[], Figure | None] | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class VideoBlock:
    """A video (relative to the results folder) shown by its poster frame (a PNG), with alt text and caption.

    Markdown links the poster to the video; the HTML page plays it in a ``<video>`` element.
    """

    path: str
    poster: str
    alt: str
    caption: str


Block = Heading | Paragraph | Table | FigureBlock | VideoBlock


__all__ = ["MAX_COLUMNS", "Block", "FigureBlock", "Heading", "Paragraph", "Table", "VideoBlock"]
