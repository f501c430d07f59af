"""The repository stands alone: no tracked file points at material that is not in it.

Everything a user needs to check a result (the reconstructed parameters, the notes on the QP
backends) is in ``docs/``. Code, configs, comparisons, reports and the top-level documents cite
``docs/...``; a path into a ``shared/`` folder outside the repository, a ``PEERS.md`` file or a
bare issue number ("issue 5") would send the reader somewhere they cannot follow. ``docs/`` itself
may cite the peers' issue trackers, and ``robots/menagerie/NOTICE.md`` is the upstream notice.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: References that leave the repository: a ``shared/`` folder, ``PEERS.md``, an issue number.
OUTSIDE = re.compile(r"(?<![\w-])shared/|\bPEERS\.md|\b[Ii]ssues?\s+#?\d")

#: Tracked paths allowed to cite outside material, and this file (it spells the patterns out).
EXEMPT = ("docs/", "robots/menagerie/NOTICE.md", "tests/test_repo.py")


def _tracked_text_files() -> list[Path]:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: the tracked files are unknown")
    listing = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    paths = [name for name in listing.decode().split("\0") if name and not name.startswith(EXEMPT)]
    files = []
    for name in paths:
        path = ROOT / name
        if path.is_file() and b"\0" not in path.read_bytes()[:8192]:  # text, not PNG/NPZ
            files.append(path)
    return files


@pytest.mark.parametrize(
    ("text", "outside"),
    [
        ("see ../shared/paper/RECONSTRUCTION.md", True),
        ("(`shared/paper/RECONSTRUCTION.md`)", True),
        ("the timings of PEERS.md", True),
        ("One target of issue 5", True),
        ("(Issue #12)", True),
        ("issues 3 and 4", True),
        ("see docs/reconstruction.md and docs/peers.md", False),
        ("mink issue #109", True),
        ("open issues with the backend", False),
        ("the shared_memory buffer, a non-shared/ path", False),
        ("the peers' issue trackers", False),
    ],
)
def test_the_pattern_finds_outside_references(text: str, outside: bool) -> None:
    """The check flags paths into shared/, PEERS.md and issue numbers, and nothing else."""
    assert bool(OUTSIDE.search(text)) is outside


def test_no_tracked_file_points_outside_the_repository() -> None:
    """No tracked text file outside docs/ cites shared/, PEERS.md or an issue number."""
    files = _tracked_text_files()
    assert any(path.name == "README.md" for path in files)  # the listing did find the sources
    hits = []
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            match = OUTSIDE.search(line)
            if match:
                hits.append(f"{path.relative_to(ROOT)}:{number}: {match.group(0)!r}")
    assert hits == []


def test_the_documents_cited_exist() -> None:
    """Every docs/<page>.md that a tracked file cites exists."""
    cited = set()
    for path in _tracked_text_files():
        cited |= set(re.findall(r"\bdocs/([\w-]+\.md)", path.read_text(encoding="utf-8", errors="replace")))
    assert cited  # the code does cite docs/
    assert sorted(page for page in cited if not (ROOT / "docs" / page).is_file()) == []
