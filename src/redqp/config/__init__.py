"""Run configuration: the schema and its rules, loading, descriptions, comparisons (runs built: redqp.compose)."""

from redqp.config.schema import METHODS, RunConfig

__all__ = ["METHODS", "RunConfig"]
