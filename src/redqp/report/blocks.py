"""The blocks a report is made of: headings, paragraphs, tables and figures, each with a caption."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Heading:
    """A section title."""

    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    """A paragraph; inline ``code`` and ``**bold**`` are rendered in both formats."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table and the one-line caption under it."""

    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str


@dataclass(frozen=True)
class FigureBlock:
    """A figure file and the one-line caption under it."""

    path: str  # relative to the results folder
    alt: str
    caption: str


Block = Heading | Paragraph | Table | FigureBlock


__all__ = ["Block", "FigureBlock", "Heading", "Paragraph", "Table"]
