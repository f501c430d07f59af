"""Scenes of the collision tests: the paper's arm on the joint-limit experiment's circle, beside a round post."""

from __future__ import annotations

from typing import Any

from redqp.config.schema import RunConfig
from redqp.experiments import paper_run

#: A post (a vertical cylinder) that link 3 sweeps into from about 3 s on the circle under eq. (10)
#: at α = 0: centre x, y and radius [m].
POST = (0.55, 0.30, 0.03)
#: Where the circle starts (IK (15) at φ = 135°, elbow up, as the experiment's `initial.ik`) [deg].
Q0_DEG = [355.71148762, 13.80751044, 125.48100194]


def post(x: float, y: float, radius: float, name: str = "post", **extra: Any) -> dict[str, Any]:
    """A vertical cylinder obstacle through the arm's plane at ``x, y`` [m]."""
    return {"name": name, "type": "cylinder", "fromto": [x, y, -0.1, x, y, 0.1], "radius": radius, **extra}


def scene_run(
    method: str, limits: list[dict[str, Any]] | None = None, *, obstacles: Any = None, **settings: Any
) -> RunConfig:
    """The joint-limit experiment (α = 0) beside ``obstacles`` (default the post); ``settings`` by dotted key."""
    data = paper_run("joint_limits", 0.0, "pseudoinverse").model_dump()
    data["scene"] = {"obstacles": [post(*POST)] if obstacles is None else obstacles}
    data["outer"]["method"] = method
    data["outer"]["limits"] = limits or []
    for key, value in settings.items():
        *parents, last = key.split(".")
        node = data
        for parent in parents:
            node = node.setdefault(parent, {})
        node[last] = value
    return RunConfig.model_validate(data)
