"""A secondary cost of your own: the paper's joint-limit experiment, keeping the elbow bent at 90°.

    H(q) = −½ (q₂ − π/2)²        [rad²]
    ∇H(q) = (0, −(q₂ − π/2), 0)  [rad]

H is largest (0) with joint 2 at 90°; the null-space term α (I − J†J) ∇H of eq. (10) climbs it
for α > 0 while the tool tracks the circle. A config names only the built-in costs
(``outer.cost``); a cost of your own is its value and gradient as two Python functions in a
:class:`redqp.costs.CustomCost`, handed to :func:`redqp.config.build.build`, which uses it
instead of ``outer.cost``. Check your gradient against finite differences first: redqp trusts it.

Run it from anywhere (`duration` in seconds, default the experiment's 20 s)::

    python configs/custom_cost.py [DURATION]
"""

from __future__ import annotations

import math
import sys

import numpy as np

from redqp.config.build import build, describe_setup
from redqp.config.schema import RunConfig
from redqp.costs import CustomCost
from redqp.experiments import paper_run
from redqp.simulation.trace import Trace

#: Weight of the secondary task [1/s per rad of gradient]: at the start ∇H is 1.33 rad, so the
#: null-space joint speed it asks is about 0.7 rad/s.
ALPHA = 0.5
#: The elbow angle the cost prefers [rad].
ELBOW = math.pi / 2


def elbow_cost() -> CustomCost:
    """``H(q) = −½ (q₂ − π/2)²`` [rad²] and its gradient, as a cost of the 3-joint paper arm."""

    def value(q: np.ndarray) -> float:
        return -0.5 * float(q[1] - ELBOW) ** 2

    def gradient(q: np.ndarray) -> np.ndarray:
        return np.array([0.0, -(q[1] - ELBOW), 0.0])

    return CustomCost(value, gradient, name="elbow_at_90", unit="rad²")


def config(duration: float | None = None) -> RunConfig:
    """The paper's joint-limit run with ``outer.alpha = ALPHA`` and no named cost (the custom one replaces it)."""
    base = paper_run("joint_limits")
    outer = base.outer.model_copy(update={"alpha": ALPHA, "cost": None})
    update: dict[str, object] = {"name": "custom_cost", "outer": outer}
    if duration is not None:
        update["duration"] = duration
    return base.model_copy(update=update)


def run(duration: float | None = None) -> Trace:
    """Build the run with :func:`elbow_cost` and simulate it; the trace records H at every step."""
    setup = build(config(duration), cost=elbow_cost())
    trace = setup.simulate()
    describe_setup(trace, setup)
    return trace


def main(argv: list[str]) -> int:
    """Run for ``argv[0]`` seconds (default: the experiment's) and print H, q2 and the error; 0 if ok."""
    trace = run(float(argv[0]) if argv else None)
    q2 = np.degrees(trace["q"][:, 1])
    print(
        f"{trace.status}: H from {trace['cost'][0]:.4g} to {trace['cost'][-1]:.4g} rad², "
        f"q2 from {q2[0]:.1f} to {q2[-1]:.1f} deg, largest task error {trace['error_norm'].max():.2e} m"
    )
    return 0 if trace.status == "ok" else 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
