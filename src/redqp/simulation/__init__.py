"""The simulated plant, the closed loop and its recorded trace."""

from redqp.simulation.plant import Plant
from redqp.simulation.runner import ApproachPhase, simulate
from redqp.simulation.trace import FIELDS, Trace

__all__ = ["FIELDS", "ApproachPhase", "Plant", "Trace", "simulate"]
