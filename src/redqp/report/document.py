"""A report's blocks as Markdown, and that Markdown as one HTML page (markdown-it-py + a Jinja2 template).

Both documents come from the same blocks: :func:`to_markdown` writes GitHub-flavoured Markdown
(tables split when wider than :data:`redqp.report.blocks.MAX_COLUMNS`), :func:`to_html` renders
that Markdown with markdown-it-py (CommonMark plus tables) into ``templates/report.html.j2``.
Figures are linked (``figures/x.png``), not embedded: the page works offline from its folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import jinja2
from markdown_it import MarkdownIt
from markupsafe import Markup

from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table_lines(table: Table) -> list[str]:
    """One table (not split) as Markdown lines, its caption in italics after a blank line if it has one."""
    align = table.align or "l" * len(table.headers)
    out = ["| " + " | ".join(_md_cell(h) for h in table.headers) + " |"]
    out.append("|" + "|".join("---:" if a == "r" else "---" for a in align) + "|")
    out.extend("| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table.rows)
    return [*out, "", f"*{table.caption}*\n"] if table.caption else out


def to_markdown(blocks: Sequence[Block]) -> str:
    """The blocks as GitHub-flavoured Markdown."""
    out: list[str] = []
    for block in blocks:
        if isinstance(block, Heading):
            out.append(f"{'#' * block.level} {block.text}\n")
        elif isinstance(block, Paragraph):
            out.append(block.text + "\n")
        elif isinstance(block, Table):
            for part in block.parts():
                out.extend(table_lines(part))
        elif isinstance(block, FigureBlock):
            out.append(f"![{block.alt}]({block.path})\n")
            out.append(f"*{block.caption}*\n")
    return "\n".join(out).rstrip() + "\n"


@cache
def _template() -> jinja2.Template:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("redqp.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        keep_trailing_newline=True,
    )
    return env.get_template("report.html.j2")


#: markdown-it's inline style of a right-aligned cell, and the template's class that replaces it.
_RIGHT_STYLE = "text-align:right"
_RIGHT_CLASS = "r"


def to_html(markdown: str, title: str) -> str:
    """``markdown`` (as written by :func:`to_markdown`) as one HTML page titled ``title``.

    Right-aligned table cells get the template's class ``r`` instead of markdown-it's inline
    style on every cell: the same layout in a page a third smaller for the large tables.
    """
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(markdown)
    for token in tokens:
        if token.type in ("th_open", "td_open") and token.attrGet("style") == _RIGHT_STYLE:
            del token.attrs["style"]
            token.attrSet("class", _RIGHT_CLASS)
    body = md.renderer.render(tokens, md.options, {})
    return _template().render(title=title, body=Markup(body))


__all__ = ["table_lines", "to_html", "to_markdown"]
