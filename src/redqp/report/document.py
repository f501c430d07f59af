"""A report's blocks as Markdown, and that Markdown as one HTML page (markdown-it-py + a Jinja2 template).

Both documents come from the same blocks: :func:`to_markdown` writes GitHub-flavoured Markdown
(tables split when wider than :data:`redqp.report.blocks.MAX_COLUMNS`), :func:`to_html` renders
that Markdown with markdown-it-py (CommonMark plus tables) into ``templates/report.html.j2``.
Figures and videos are linked (``figures/x.png``, ``figures/x.mp4``), not embedded: the page works
offline from its folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import jinja2
from markdown_it import MarkdownIt
from markdown_it.token import Token
from markupsafe import Markup, escape

from redqp.report.blocks import Block, FigureBlock, Heading, Paragraph, Table, VideoBlock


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
        elif isinstance(block, VideoBlock):
            out.append(f"[![{block.alt}]({block.poster})]({block.path})\n")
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


#: The video files a linked poster image plays in the HTML page (``[![alt](poster.png)](video.mp4)``).
VIDEO_SUFFIXES = (".mp4",)


def _videos(tokens: list[Token]) -> None:
    """Replace each link to a video around one image by a ``<video>`` element with that image as its poster."""
    for token in tokens:
        children = token.children or []
        k = 0
        while k + 2 < len(children):
            link, image, close = children[k : k + 3]
            href = str(link.attrGet("href") or "")
            kinds = (link.type, image.type, close.type)
            if kinds == ("link_open", "image", "link_close") and href.endswith(VIDEO_SUFFIXES):
                poster, alt = escape(str(image.attrGet("src") or "")), escape(image.content)
                video = Token("html_inline", "", 0)
                video.content = (
                    f'<video controls preload="none" poster="{poster}" style="max-width:100%;height:auto" '
                    f'aria-label="{alt}"><source src="{escape(href)}" type="video/mp4">'
                    f'<a href="{escape(href)}">{alt}</a></video>'
                )
                children[k : k + 3] = [video]
            k += 1


#: markdown-it's inline style of a right-aligned cell, and the template's class that replaces it.
_RIGHT_STYLE = "text-align:right"
_RIGHT_CLASS = "r"


def to_html(markdown: str, title: str) -> str:
    """``markdown`` (as written by :func:`to_markdown`) as one HTML page titled ``title``.

    A poster image linked to an MP4 (a :class:`~redqp.report.blocks.VideoBlock`) becomes a
    ``<video>`` element playing it. Right-aligned table cells get the template's class ``r``
    instead of markdown-it's inline style on every cell: the same layout in a page a third
    smaller for the large tables.
    """
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(markdown)
    _videos(tokens)
    for token in tokens:
        if token.type in ("th_open", "td_open") and token.attrGet("style") == _RIGHT_STYLE:
            del token.attrs["style"]
            token.attrSet("class", _RIGHT_CLASS)
    body = md.renderer.render(tokens, md.options, {})
    return _template().render(title=title, body=Markup(body))


__all__ = ["table_lines", "to_html", "to_markdown"]
