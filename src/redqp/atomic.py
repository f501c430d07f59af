"""Files written whole or not at all: a temporary file beside the target, renamed over it at the end.

Every file redqp writes (``results.csv``, ``metadata.json``, traces, videos) goes through
:func:`atomic_path`, so a run interrupted or failing mid-write leaves the previous file (or none),
never a truncated one: :func:`os.replace` within one folder is atomic on POSIX and Windows.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    """The process's umask (read by setting and restoring it: there is no other way to read it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to; on success it replaces ``path``, on any error it is removed.

    The temporary file is in ``path``'s folder (created if missing), hidden (a leading dot) and ends
    with ``path``'s suffix, so that writers that pick the format by suffix (images, videos) work
    on it; it gets the permissions an ordinary new file would (``0666`` less the umask), not
    ``mkstemp``'s ``0600``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
