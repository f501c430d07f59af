"""Scenes of the collision tests: the paper's arm with contacts on, beside a round post."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from redqp.config.schema import RunConfig
from redqp.experiments import paper_run
from redqp.robots.paper_arm import paper_arm_xml

#: Where the joint-limit experiment's circle starts (IK (15) at φ = 135°, elbow up) [deg].
Q0_DEG = [355.71148762, 13.80751044, 125.48100194]
#: A post that link 2 sweeps through about 5 s into the circle under eq. (10) at α = 0: x, y, radius [m].
POST = (0.55, 0.30, 0.03)


def arm_with_posts(*posts: tuple[float, float, float]) -> str:
    """The paper arm's MJCF with its links' contacts on and vertical posts (cylinders) at ``x, y`` of ``radius``."""
    xml = paper_arm_xml().replace('<flag contact="disable"/>', "")
    xml = xml.replace('contype="0" conaffinity="0" rgba="0.7', 'contype="1" conaffinity="1" rgba="0.7')
    bodies = "".join(
        f'<body name="post{k}" pos="{x} {y} 0"><geom name="post{k}" type="cylinder" size="{r} 0.1"/></body>'
        for k, (x, y, r) in enumerate(posts)
    )
    return xml.replace("</worldbody>", bodies + "</worldbody>")


def scene_run(path: Path, method: str, limits: list[dict[str, Any]] | None = None, **settings: Any) -> RunConfig:
    """The joint-limit experiment's circle (α = 0) on the arm of file ``path``; ``settings`` by dotted key."""
    data = paper_run("joint_limits", 0.0, "pseudoinverse").model_dump()
    data["robot"] = {"mjcf": str(path), "task": "planar", "site": "ee"}
    data["initial"] = {"q_deg": Q0_DEG}
    data["outer"]["method"] = method
    data["outer"]["limits"] = limits or []
    for key, value in settings.items():
        *parents, last = key.split(".")
        node = data
        for parent in parents:
            node = node[parent]
        node[last] = value
    return RunConfig.model_validate(data)
