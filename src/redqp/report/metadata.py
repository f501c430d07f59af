"""Where and how results were produced: versions, commit, date, CPU, and the run's wall time.

Collected when runs are executed and stored in ``DIR/metadata.json``; the report reads it from
there, so regenerating a report later (or elsewhere) gives the same table.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from collections.abc import Sequence
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from redqp.compose.checks import control_steps
from redqp.registry import backend_spec, installed_solvers
from redqp.version import __version__

if TYPE_CHECKING:
    from redqp.config.comparison import PlannedRun


def package_version(distribution: str) -> str:
    """Installed version of a distribution, or ``"not installed"``."""
    try:
        return importlib_metadata.version(distribution)
    except importlib_metadata.PackageNotFoundError:
        return "not installed"


def git_commit(start: Path | None = None) -> str:
    """The commit checked out in the repository containing ``start`` (default: redqp's source).

    Reads ``.git`` directly and falls back to ``git rev-parse HEAD``; ``"unknown"`` outside a
    repository. A ``-dirty`` suffix is not attempted (it would need ``git status``).
    """
    here = (start or Path(__file__)).resolve()
    for folder in (here, *here.parents):
        git = folder / ".git"
        if git.is_dir():
            commit = _read_head(git)
            if commit:
                return commit
            break
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here if here.is_dir() else here.parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


def _read_head(git: Path) -> str | None:
    try:
        head = (git / "HEAD").read_text().strip()
    except OSError:
        return None
    if not head.startswith("ref:"):
        return head or None
    ref = head.split(":", 1)[1].strip()
    try:
        return (git / ref).read_text().strip()
    except OSError:
        pass
    try:
        for line in (git / "packed-refs").read_text().splitlines():
            parts = line.split()
            if len(parts) == 2 and parts[1] == ref:
                return parts[0]
    except OSError:
        return None
    return None


def cpu_name() -> str:
    """The CPU model (from ``/proc/cpuinfo`` on Linux) and the number of logical CPUs."""
    name = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                name = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    name = name or platform.processor() or platform.machine() or "unknown"
    return f"{name} ({os.cpu_count() or '?'} logical CPUs)"


def collect_metadata() -> dict[str, Any]:
    """The metadata table of a report, for results produced now on this machine."""
    backends = {s: package_version(backend_spec(s).distribution) for s in installed_solvers()}
    return {
        "redqp": __version__,
        "git_commit": git_commit(),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "cpu": cpu_name(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "packages": {name: package_version(name) for name in ("mujoco", "numpy", "qpsolvers", "mink", "pydantic")},
        "backends": backends,
    }


def execution_metadata(ran: Sequence[PlannedRun], wall_s: float, jobs: int, executor: str) -> dict[str, Any]:
    """The ``execution`` record of ``metadata.json``: what one ``redqp run`` computed, and how fast.

    Args:
        ran: The runs it simulated (not those it found complete and skipped).
        wall_s: Its wall-clock time from the first run started to the last one recorded [s].
        jobs: Worker processes (or Dask workers).
        executor: ``"local"`` or ``"dask"``.

    Returns:
        ``runs``, ``wall_s``, ``jobs``, ``executor``, ``control_steps`` (the control steps the
        runs simulate to their end, approach included; a run that diverged stopped earlier) and
        ``finished`` (UTC).
    """
    return {
        "runs": len(ran),
        "wall_s": round(wall_s, 3),
        "jobs": jobs,
        "executor": executor,
        "control_steps": sum(control_steps(r.config) for r in ran),
        "finished": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
    }
