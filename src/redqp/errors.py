"""The exception hierarchy: every error redqp raises derives from :class:`RedqpError`."""

from __future__ import annotations


class RedqpError(Exception):
    """Root of every error raised by redqp."""


class ModelError(RedqpError):
    """A robot model is malformed or used inconsistently (missing site, bad joint, wrong shape)."""


class InputError(RedqpError, ValueError):
    """A library argument is invalid: wrong shape, not finite, out of range."""


class ConfigError(RedqpError):
    """A configuration file is invalid; the message names the file and the key path."""


class SolverError(RedqpError):
    """A QP could not be solved, or its answer failed validation."""


class SimulationError(RedqpError):
    """The simulated plant diverged or produced non-finite states."""


class ResultsError(RedqpError):
    """Stored results are missing, corrupt, or locked by another process."""


class ExecutorError(RedqpError):
    """The runs cannot be given to the executor asked for: Dask missing, a scheduler unreachable."""


class RenderError(RedqpError):
    """A video or a viewer cannot be had: no OpenGL backend, no display, a bad render option."""
