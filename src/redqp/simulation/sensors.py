"""What the controller measures: encoder quantisation, noise and a transport delay."""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import NDArray

from redqp.errors import InputError

FloatArray = NDArray[np.float64]


class JointSensor:
    r"""Joint measurements as a real drive would deliver them.

    With resolution ``r`` [rad], noise levels ``σ_q`` [rad] and ``σ_v`` [rad/s] and a delay of
    ``d`` control periods:

    .. math::
        q_m(k) = r\,\mathrm{round}(q(k - d)/r) + \sigma_q\,\varepsilon, \qquad
        \dot q_m(k) = \dot q(k - d) + \sigma_v\,\varepsilon'

    with ``ε, ε'`` standard normal draws from a generator seeded by ``seed`` (so a run is
    deterministic for a given seed). ``r = 0`` disables quantisation. During the first ``d``
    periods the initial state is repeated. An ideal sensor (all zero) returns its input unchanged.
    """

    def __init__(
        self,
        resolution: float = 0.0,
        position_noise: float = 0.0,
        velocity_noise: float = 0.0,
        delay_steps: int = 0,
        seed: int = 0,
    ) -> None:
        for value, what in (
            (resolution, "sensor resolution"),
            (position_noise, "position noise"),
            (velocity_noise, "velocity noise"),
        ):
            if not isinstance(value, (int, float, np.integer, np.floating)):
                raise InputError(f"{what} must be a number, got {value!r}")
            if not np.isfinite(value) or value < 0:
                raise InputError(f"{what} must be finite and >= 0, got {float(value)}")
        if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
            raise InputError(f"sensor delay must be a whole number >= 0 of control periods, got {delay_steps!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(f"sensor seed must be an integer >= 0, got {seed!r}")
        self.resolution = float(resolution)
        self.position_noise = float(position_noise)
        self.velocity_noise = float(velocity_noise)
        self.delay_steps = int(delay_steps)
        self.seed = seed
        self.ideal = resolution == 0 and position_noise == 0 and velocity_noise == 0 and delay_steps == 0
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence and empty the delay line."""
        self._rng = np.random.default_rng(self.seed)
        self._line: deque[tuple[FloatArray, FloatArray]] = deque(maxlen=self.delay_steps + 1)

    def measure(self, q: FloatArray, qd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Measured ``(q_m, q̇_m)`` for the true state ``(q, q̇)``."""
        if self.ideal:
            return q, qd
        if not self._line:
            self._line.extend([(q, qd)] * self.delay_steps)
        self._line.append((q, qd))
        q_old, qd_old = self._line[0]
        if self.resolution > 0:
            q_old = self.resolution * np.round(q_old / self.resolution)
        q_m = q_old + self.position_noise * self._rng.standard_normal(q.size)
        qd_m = qd_old + self.velocity_noise * self._rng.standard_normal(q.size)
        return q_m, qd_m
