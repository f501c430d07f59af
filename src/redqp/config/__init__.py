"""Run configuration: the schema, and building runs from it."""

from redqp.config.schema import METHODS, RunConfig

__all__ = ["METHODS", "RunConfig"]
