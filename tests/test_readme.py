"""The README's Python examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index, capsys):
    """Each ```python block of the README executes without error and prints its result."""
    exec(compile(BLOCKS[index], f"README.md[{index}]", "exec"), {})
    assert capsys.readouterr().out.strip()


def test_readme_has_examples():
    """The README shows the library API."""
    assert len(BLOCKS) >= 2


def test_readme_defaults_table_matches_the_schema(capsys):
    """Every row of `redqp list --defaults` appears verbatim in the README (the docs stay true)."""
    from redqp.cli import main

    assert main(["list", "--defaults"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    text = README.read_text(encoding="utf-8")
    assert rows
    assert [row for row in rows if row not in text] == []


def test_readme_results_columns_match_the_declaration():
    """The README's results.csv table is the one the columns' declaration makes, row for row.

    A column added to :mod:`redqp.results.columns` without its README row fails here; the
    expected table is ``redqp.results.columns.markdown_table()``.
    """
    from redqp.results.columns import TABLE_HEADER, markdown_table

    text = README.read_text(encoding="utf-8")
    table = text[text.index(TABLE_HEADER) :].split("\n\n", 1)[0]
    assert table == markdown_table(), "README.md's results.csv table is not the declaration's: paste markdown_table()"
