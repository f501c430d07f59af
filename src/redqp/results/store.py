"""The results folder: one trace per run, one tidy CSV row per run, metadata, and a lock.

Layout of an output folder ``DIR``::

    DIR/results.csv        one row per run, columns :data:`~redqp.results.columns.COLUMNS` + swept keys
    DIR/traces/<run>.npz   the per-step trace of each run (file name: PlannedRun.file_stem)
    DIR/metadata.json      versions, commit, date, CPU of the machine that ran the runs
    DIR/report.md, DIR/report.html, DIR/figures/*.png   written by redqp.report
    DIR/.redqp.lock        exists while a redqp process writes into DIR

Every file is written atomically (a temporary file in ``DIR`` then :func:`os.replace`), so an
interrupted run leaves the previous version or the new one, never a torn file. A run counts as
complete when its row has the config hash of the current config, its status is not ``error``, and
its trace file exists.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from redqp.atomic import atomic_write
from redqp.errors import ResultsError
from redqp.results.columns import COLUMNS
from redqp.status import RunStatus

#: Swept keys already covered by a fixed column (not repeated as their own column).
COVERED_KEYS: dict[str, str] = {"outer.method": "method", "outer.alpha": "alpha", "outer.solver": "solver"}


def format_cell(value: Any) -> str:
    """CSV text of a value: floats round-trip exactly (``repr``), ``None`` is empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


class ResultsStore:
    """Reads and writes one results folder (see the module docstring for the layout)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.results_csv = self.root / "results.csv"
        self.traces_dir = self.root / "traces"
        self.metadata_json = self.root / "metadata.json"
        self.lock_path = self.root / ".redqp.lock"

    def trace_path(self, file_stem: str) -> Path:
        return self.traces_dir / f"{file_stem}.npz"

    def relative(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix()

    # -- locking ---------------------------------------------------------------------------

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold ``DIR/.redqp.lock`` for the duration; refuse if another process holds it.

        The lock is an ``flock`` on the file, released by the kernel if the process dies, so a
        crashed run never leaves the folder locked.

        Raises:
            ResultsError: Another process holds the lock, or the folder cannot be created or
                written (an existing file, a read-only location).
        """
        if self.root.exists() and not self.root.is_dir():
            raise ResultsError(f"{self.root}: exists and is not a folder; allowed: a new or existing results folder")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            fd = self._acquire()
        except ResultsError:
            raise
        except OSError as exc:
            raise ResultsError(
                f"{self.root}: cannot write into this folder ({exc.strerror or exc}); choose a writable --out"
            ) from None
        try:
            yield
        finally:
            self.lock_path.unlink(missing_ok=True)
            os.close(fd)

    def _acquire(self) -> int:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): an exclusive create, removed on exit
            try:
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                raise self._busy() from None
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise self._busy() from None
            try:  # the holder before us may have removed the file we opened: lock the new one
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                return fd
            os.close(fd)

    def _busy(self) -> ResultsError:
        try:
            pid = self.lock_path.read_text().strip() or "unknown"
        except OSError:
            pid = "unknown"
        return ResultsError(
            f"{self.root}: another redqp process (pid {pid}) is writing into this folder; "
            f"wait for it to finish or choose another --out (lock file {self.lock_path})"
        )

    def remove_temporaries(self) -> None:
        """Delete temporary files left by an interrupted process (call while holding the lock)."""
        for folder in (self.root, self.traces_dir):
            if folder.is_dir():
                for tmp in folder.glob(".*.tmp"):
                    tmp.unlink(missing_ok=True)
                for tmp in folder.glob("tmp*.tmp"):
                    tmp.unlink(missing_ok=True)

    # -- rows ------------------------------------------------------------------------------

    def read_rows(self) -> list[dict[str, str]]:
        """The rows of ``results.csv`` (empty when it does not exist).

        Raises:
            ResultsError: The file exists but lacks the ``run`` or ``config_hash`` column.
        """
        if not self.results_csv.is_file():
            return []
        with self.results_csv.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in ("run", "config_hash") if c not in (reader.fieldnames or [])]
            if missing:
                raise ResultsError(f"{self.results_csv}: not a redqp results file (no {missing[0]!r} column)")
            return [dict(row) for row in reader]

    def columns(self) -> list[str]:
        """The header of ``results.csv``."""
        with self.results_csv.open(newline="", encoding="utf-8") as fh:
            return next(csv.reader(fh), [])

    def write_rows(self, rows: Sequence[Mapping[str, Any]], extra_columns: Sequence[str] = ()) -> None:
        """Write ``results.csv`` atomically: :data:`~redqp.results.columns.COLUMNS`, then ``extra_columns``."""
        columns = [*COLUMNS, *[c for c in extra_columns if c not in COLUMNS]]
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: format_cell(row.get(c)) for c in columns})
        atomic_write(self.results_csv, buffer.getvalue().encode("utf-8"))

    def is_complete(self, row: Mapping[str, str] | None, config_hash: str) -> bool:
        """Whether a stored row is a finished result of the config with ``config_hash``."""
        if row is None or row.get("config_hash") != config_hash:
            return False
        if row.get("status", "").partition(":")[0] == RunStatus.ERROR.value:  # also "error: ..." of older files
            return False
        return bool(row.get("trace")) and (self.root / row["trace"]).is_file()

    # -- metadata --------------------------------------------------------------------------

    def write_metadata(self, metadata: Mapping[str, Any]) -> None:
        atomic_write(self.metadata_json, (json.dumps(metadata, indent=2, sort_keys=True) + "\n").encode("utf-8"))

    def read_metadata(self) -> dict[str, Any]:
        """``metadata.json`` (empty when missing)."""
        if not self.metadata_json.is_file():
            return {}
        try:
            data = json.loads(self.metadata_json.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{self.metadata_json}: cannot be read: {exc}") from exc
        return data if isinstance(data, dict) else {}
