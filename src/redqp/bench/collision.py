"""The collision limit's own cost per step, beside mink's ``CollisionAvoidanceLimit`` on the same pairs.

The scene is the one of ``configs/obstacles.yaml``: the paper arm on the joint-limit circle beside
a post (a cylinder of radius 3 cm), three monitored pairs (the links against the post). The
states are those of a run of ``qp`` with the collision limit from 2 s on, where links 2 and 3 are
within the influence distance, replayed in order. What is timed:

- ``collision_limit``/``collision/<form>``: :meth:`~redqp.resolvers.qp.collision.CollisionLimit.box_into`,
  the rows ``G v ≤ h`` at one state: the limit's own kinematics on its private ``MjData``
  (``mj_kinematics``, ``mj_comPos``), the pairs' distances and Jacobians, the rows;
- ``collision_limit``/``mink``: ``mink.CollisionAvoidanceLimit.compute_qp_inequalities`` on the
  same pairs, distances and gain, with mink's configuration updated to the state beforehand
  (untimed: mink's kinematics are not in the figure).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import mink
import numpy as np

from redqp.bench.rows import Rows
from redqp.bench.timing import Timed, interleaved
from redqp.compose.build import build
from redqp.config.schema import RunConfig
from redqp.experiments import paper_run
from redqp.registry import COLLISION_FORMS
from redqp.resolvers.mink_peer import mink_collision_limit
from redqp.resolvers.qp.collision import CollisionLimit

#: The post of ``configs/obstacles.yaml``.
POST = {"name": "post", "type": "cylinder", "fromto": [0.55, 0.30, -0.1, 0.55, 0.30, 0.1], "radius": 0.03}
#: Each form's gain in the measurement (as in ``comparisons/obstacles``).
GAINS = {"damper": 1.0, "discrete_cbf": 0.02, "cbf": 20.0}
#: When the replayed states start [s]: the links near the post.
FROM_S = 2.0


def scene_config(duration: float) -> RunConfig:
    """``qp`` with the collision limit (damper) on the paper arm's joint-limit circle beside the post."""
    data = paper_run("joint_limits", 0.0, "qp").model_dump()
    data.update(name="bench-collision", duration=duration, transient=min(1.0, 0.5 * duration))
    data["scene"] = {"obstacles": [POST]}
    data["outer"]["limits"] = [{"type": "collision"}]
    return RunConfig.model_validate(data)


def measure_collision(rows: Rows, steps: int, rounds: int, block: int) -> None:
    """Time the limit in each form and mink's limit on ``steps`` recorded states (module docstring)."""
    config = scene_config(FROM_S + steps * 1e-3)
    setup = build(config)
    trace = setup.simulate()
    period = config.control_period
    states = trace["q"][trace["t"] >= FROM_S - 1e-9]
    robot = setup.robot
    lb, ub = np.empty(robot.n), np.empty(robot.n)
    zero = np.zeros(robot.n)
    funcs: dict[str, Timed] = {}
    for form in COLLISION_FORMS:
        limit = CollisionLimit(form=form, gain=GAINS[form])
        limit.bind(robot)
        cursor = _Cursor(states)
        funcs[f"collision/{form}"] = (cursor.advance, _rows_of(limit, robot, cursor, zero, period, lb, ub))
    ours = CollisionLimit(form="discrete_cbf", gain=0.85)
    peer = mink_collision_limit(robot, robot.mj_model, ours)
    configuration = mink.Configuration(robot.mj_model)
    qpos = robot.mj_model.qpos0.copy()
    cursor = _Cursor(states)

    def prepare_mink() -> None:
        cursor.advance()
        qpos[robot.qpos_adr] = cursor.q
        configuration.update(qpos)

    funcs["mink"] = (prepare_mink, lambda: peer.compute_qp_inequalities(configuration, period))
    pairs = len(ours.geom_pairs(robot))
    for label, stats in interleaved(funcs, rounds, block).items():
        rows.add("paper_arm", robot.n, "collision_limit", label, stats, pairs=pairs)


def _rows_of(
    limit: CollisionLimit, robot: Any, cursor: _Cursor, qd: Any, period: float, lb: Any, ub: Any
) -> Callable[[], object]:
    """The timed call: ``limit``'s rows at the cursor's state."""
    return lambda: limit.box_into(robot, cursor.q, qd, period, lb, ub)


class _Cursor:
    """The recorded states, one per call of :meth:`advance`, cycling."""

    def __init__(self, states: Any) -> None:
        self.states = states
        self.k = -1
        self.q = states[0]

    def advance(self) -> None:
        self.k = (self.k + 1) % len(self.states)
        self.q = self.states[self.k]


def collision_values(rows: Rows) -> tuple[dict[str, float], dict[str, str]]:
    """``collision_limit_us`` (the damper's rows per step), each form's, and mink's, with what they time."""
    out: dict[str, float] = {}
    what: dict[str, str] = {}
    row = rows.get("paper_arm", "collision_limit", "mink")
    scene = f"paper_arm beside a post, {row['pairs'] if row else '?'} pairs"
    out["collision_limit_us"] = rows.median("paper_arm", "collision_limit", "collision/damper")
    what["collision_limit_us"] = f"{scene}: CollisionLimit rows per step (damper; kinematics included) [µs]"
    for form in COLLISION_FORMS:
        out[f"collision_limit_{form}_us"] = rows.median("paper_arm", "collision_limit", f"collision/{form}")
        what[f"collision_limit_{form}_us"] = f"{scene}: CollisionLimit rows per step ({form}) [µs]"
    out["mink_collision_limit_us"] = rows.median("paper_arm", "collision_limit", "mink")
    what["mink_collision_limit_us"] = (
        f"{scene}: mink CollisionAvoidanceLimit.compute_qp_inequalities per step (its kinematics not included) [µs]"
    )
    return out, what
