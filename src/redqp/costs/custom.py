"""A secondary cost given by two user callables."""

from __future__ import annotations

from collections.abc import Callable
from typing import SupportsFloat

import numpy as np
from numpy.typing import ArrayLike

from redqp.costs.base import Cost, FloatArray
from redqp.errors import InputError
from redqp.robots.model import RobotModel


class CustomCost(Cost):
    """A cost ``H(q)`` and its gradient ``∇H(q)`` supplied as plain functions of the joints.

    Both callables receive a copy of the joint positions ``q`` [rad] as a float array of shape
    (n,), so they may keep or modify it freely:

    - ``value_fn(q) -> float``: ``H(q)``, a finite real scalar (a Python number or a 0-d array);
    - ``gradient_fn(q) -> array``: ``∇H(q)``, finite, shape (n,), in ``unit`` per radian.

    The outputs are checked on every call; a wrong shape or a non-finite number raises
    :class:`~redqp.errors.InputError` naming the cost. The gradient is trusted to be the gradient of
    the value: check your pair against finite differences.

    Args:
        value_fn: ``H(q)``.
        gradient_fn: ``∇H(q)``.
        name: Label used in configs and reports.
        unit: Unit of ``H`` for reports.
    """

    name = "custom"
    unit = "1"
    #: The functions by object identity: two costs share an evaluation only if they call the same ones.
    identity_fields = ("value_fn", "gradient_fn", "name", "unit")

    def __init__(
        self,
        value_fn: Callable[[FloatArray], SupportsFloat | ArrayLike],
        gradient_fn: Callable[[FloatArray], ArrayLike],
        name: str = "custom",
        unit: str = "1",
    ) -> None:
        self.value_fn = value_fn
        self.gradient_fn = gradient_fn
        # The base class declares name/unit per class; a custom cost carries them per instance.
        self.name = name
        self.unit = unit

    def value(self, robot: RobotModel, q: FloatArray) -> float:
        out = np.asarray(self.value_fn(robot.check_q(q).copy()))
        if out.shape != () or not np.isrealobj(out) or not np.issubdtype(out.dtype, np.number):
            raise InputError(f"custom cost {self.name!r}: value_fn must return a real scalar, got {out!r}")
        if not np.isfinite(out):
            raise InputError(f"custom cost {self.name!r}: value_fn returned a non-finite value {float(out)}")
        return float(out)

    def gradient(self, robot: RobotModel, q: FloatArray) -> FloatArray:
        out = np.asarray(self.gradient_fn(robot.check_q(q).copy()))
        if out.shape != (robot.n,) or not np.isrealobj(out) or not np.issubdtype(out.dtype, np.number):
            raise InputError(
                f"custom cost {self.name!r}: gradient_fn must return a real array of shape ({robot.n},), "
                f"got shape {out.shape} and dtype {out.dtype}"
            )
        if not np.all(np.isfinite(out)):
            raise InputError(f"custom cost {self.name!r}: gradient_fn returned non-finite entries {out.tolist()}")
        return out.astype(float)

    def __repr__(self) -> str:
        return f"CustomCost(name={self.name!r}, unit={self.unit!r})"
