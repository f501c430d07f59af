"""Inner loops (joint-torque controllers) and their dynamics sources."""

from redqp.controllers.dynamics import DynamicsSource, perturbed_model
from redqp.controllers.velocity import InnerLoop, ModelBasedVelocityController, PDGravityController

__all__ = ["DynamicsSource", "InnerLoop", "ModelBasedVelocityController", "PDGravityController", "perturbed_model"]
