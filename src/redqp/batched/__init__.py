"""The batched engine: many runs of one robot and method stepped together on ``mujoco.batch``."""

from redqp.batched.engine import check_batchable, simulate_batch

__all__ = ["check_batchable", "simulate_batch"]
