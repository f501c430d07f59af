"""The simulated plant, the closed loop and its recorded trace."""

from redqp.simulation.loop import ApproachPhase, ControlLoop
from redqp.simulation.plant import Plant
from redqp.simulation.runner import simulate
from redqp.simulation.trace import FIELDS, Trace

__all__ = ["FIELDS", "ApproachPhase", "ControlLoop", "Plant", "Trace", "simulate"]
