"""How each joint of an MJCF arm is torque-driven, whatever actuators the file declares.

The simulated plant is driven by one joint torque per joint. Published arm models come with
other actuators: position servos (``<position kp=… kv=…>``), velocity servos, affine
``<general>`` actuators, motors with a gear. :func:`joint_drives` decides, joint by joint, what
the plant does with them and which torque range ``[τ_lo, τ_hi]`` [N m] the joint's input has:

* a gear-1 torque motor (fixed gain 1, no bias, no activation dynamics) is kept; its range is
  the intersection of the ``ctrlrange`` (when ``ctrllimited``), the ``forcerange`` (when
  ``forcelimited``) and the joint's ``actuatorfrcrange`` (when ``actuatorfrclimited``), the
  clamps MuJoCo applies to it;
* any other actuator on a single joint is replaced by a torque input: its range is
  ``gear · forcerange`` (when ``forcelimited``) intersected with the joint's
  ``actuatorfrcrange`` (when ``actuatorfrclimited``), or unbounded when neither is given. For a
  motor-like actuator (fixed gain ``k``, no bias, no dynamics) the ``ctrlrange`` is a torque
  bound too and enters as ``gear · k · ctrlrange``; a servo's ``ctrlrange`` is a set-point range
  (an angle or a speed) and does not;
* a joint without actuator gets a torque input bounded by its ``actuatorfrcrange`` (or none).

What cannot be driven joint by joint is refused: actuators with a tendon, site, slider-crank or
body transmission (which act on several joints or on none directly) and joints driven by more
than one actuator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from redqp.errors import ModelError

#: What the plant does with a joint's actuator.
DriveAction = Literal[
    "kept torque motor",
    "replaced position servo",
    "replaced velocity servo",
    "replaced affine servo",
    "replaced geared motor",
    "replaced actuator",
    "added torque input",
]

_JOINT_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
_TRANSMISSION_NAMES = {
    int(mujoco.mjtTrn.mjTRN_TENDON): ("tendon", mujoco.mjtObj.mjOBJ_TENDON),
    int(mujoco.mjtTrn.mjTRN_SITE): ("site", mujoco.mjtObj.mjOBJ_SITE),
    int(mujoco.mjtTrn.mjTRN_SLIDERCRANK): ("slider-crank", mujoco.mjtObj.mjOBJ_SITE),
    int(mujoco.mjtTrn.mjTRN_BODY): ("body", mujoco.mjtObj.mjOBJ_BODY),
}
_ACCEPTED = (
    "accepted: at most one actuator per joint, with a joint transmission (motor, position, velocity "
    "or general on that joint)"
)


@dataclass(frozen=True)
class JointDrive:
    """How one joint is driven and the range of its torque input.

    Attributes:
        joint: Joint name.
        action: What the plant does with the file's actuator (see :data:`DriveAction`).
        actuator: Name of the file's actuator on the joint (``None`` when it has none).
        detail: The replaced actuator's parameters, e.g. ``"kp=3500 kv=0"`` (may be empty).
        lower: Lowest torque the input delivers [N m] (``-inf``: unbounded).
        upper: Highest torque the input delivers [N m] (``inf``: unbounded).
        source: Where the range comes from: MJCF attributes joined by ``" ∩ "``, or ``"none"``.
    """

    joint: str
    action: DriveAction
    actuator: str | None
    detail: str
    lower: float
    upper: float
    source: str

    @property
    def limit(self) -> float:
        """The symmetric torque bound ``max(|τ_lo|, |τ_hi|)`` [N m] (``inf`` when unbounded)."""
        return max(abs(self.lower), abs(self.upper))

    def describe(self) -> str:
        """One line, e.g. ``"elbow: replaced position servo 'elbow' kp=3500 kv=0; ±150 N m (forcerange)"``."""
        what = self.action if self.actuator is None else f"{self.action} {self.actuator!r}"
        if self.detail:
            what += f" {self.detail}"
        if self.source == "none":
            bound = "unbounded (no forcerange or actuatorfrcrange)"
        elif -self.lower == self.upper:
            bound = f"±{self.upper:g} N m ({self.source})"
        else:
            bound = f"[{self.lower:g}, {self.upper:g}] N m ({self.source})"
        return f"{self.joint}: {what}; {bound}"

    def as_record(self) -> dict[str, Any]:
        """A JSON-ready mapping (unbounded sides are ``None``) for a run's metadata."""
        return {
            "joint": self.joint,
            "action": self.action,
            "actuator": self.actuator,
            "detail": self.detail,
            "lower": self.lower if np.isfinite(self.lower) else None,
            "upper": self.upper if np.isfinite(self.upper) else None,
            "source": self.source,
        }


#: The ``action`` of the record of a joint frozen out of the model (:mod:`redqp.robots.freeze`).
FROZEN_ACTION = "frozen: removed with what depends on it (not in robot.joints)"


def frozen_record(joint: str) -> dict[str, Any]:
    """The record, shaped as :meth:`JointDrive.as_record`, of a frozen joint: no actuator, no torque input."""
    return {"joint": joint, "action": FROZEN_ACTION, "actuator": None, "detail": "", "lower": None, "upper": None,
            "source": ""}  # fmt: skip


def joint_drives(
    model: mujoco.MjModel, joint_ids: Sequence[int] | NDArray[np.integer], joint_names: Sequence[str]
) -> tuple[JointDrive, ...]:
    """The drive of each joint of ``joint_ids`` (in that order), by the rules of this module.

    Raises:
        ModelError: For an actuator without a joint transmission, or a joint with two actuators.
    """
    on_joint: dict[int, list[int]] = {int(j): [] for j in joint_ids}
    for a in range(model.nu):
        trn = int(model.actuator_trntype[a])
        if trn not in _JOINT_TRANSMISSIONS:
            kind, obj = _TRANSMISSION_NAMES.get(trn, (mujoco.mjtTrn(trn).name, None))
            target = "" if obj is None else f" {mujoco.mj_id2name(model, obj, model.actuator_trnid[a, 0])!r}"
            raise ModelError(
                f"actuator {_name(model, a)!r} has a {kind} transmission (on {kind}{target}), which cannot be "
                f"torque-driven joint by joint; {_ACCEPTED}"
            )
        on_joint.setdefault(int(model.actuator_trnid[a, 0]), []).append(a)
    drives = []
    for jid, jname in zip(joint_ids, joint_names, strict=True):
        acts = on_joint[int(jid)]
        if len(acts) > 1:
            names = ", ".join(repr(_name(model, a)) for a in acts)
            raise ModelError(f"joint {jname!r} is driven by {len(acts)} actuators ({names}); {_ACCEPTED}")
        drives.append(_drive(model, int(jid), jname, acts[0] if acts else None))
    return tuple(drives)


def _name(model: mujoco.MjModel, actuator: int) -> str:
    return model.actuator(actuator).name or f"actuator {actuator}"


def _drive(model: mujoco.MjModel, jid: int, jname: str, a: int | None) -> JointDrive:
    """Classify the actuator ``a`` of joint ``jid`` (``None``: no actuator) and bound its torque."""
    ranges: list[tuple[str, float, float]] = []
    if model.jnt_actfrclimited[jid]:
        lo, hi = model.jnt_actfrcrange[jid]
        ranges.append(("actuatorfrcrange", float(lo), float(hi)))
    if a is None:
        return _bounded(jname, "added torque input", None, "", ranges)
    gear = float(model.actuator_gear[a, 0])
    gain = float(model.actuator_gainprm[a, 0])
    bias = model.actuator_biasprm[a, :3]
    motor_like = (
        model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
    )
    if model.actuator_forcelimited[a]:
        ranges.insert(0, ("forcerange", *_scaled(gear, model.actuator_forcerange[a])))
    if motor_like and model.actuator_ctrllimited[a]:
        ranges.insert(0, ("ctrlrange", *_scaled(gear * gain, model.actuator_ctrlrange[a])))
    gear_text = "" if gear == 1.0 else f" gear={gear:g}"
    affine_servo = (
        model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
        and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
        and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
    )
    action: DriveAction
    if motor_like and gear == 1.0 and gain == 1.0:
        action, detail = "kept torque motor", ""
    elif motor_like:
        action, detail = "replaced geared motor", f"gear={gear:g}" + ("" if gain == 1.0 else f" gain={gain:g}")
    elif affine_servo and bias[0] == 0.0 and bias[1] == -gain:
        action, detail = "replaced position servo", f"kp={gain:g} kv={0.0 - bias[2]:g}{gear_text}"
    elif affine_servo and bias[0] == 0.0 and bias[1] == 0.0 and bias[2] == -gain:
        action, detail = "replaced velocity servo", f"kv={gain:g}{gear_text}"
    elif affine_servo:
        terms = ", ".join(f"{b:g}" for b in bias)
        action, detail = "replaced affine servo", f"gain={gain:g} bias=({terms}){gear_text}"
    else:
        kinds = (
            mujoco.mjtGain(model.actuator_gaintype[a]).name.removeprefix("mjGAIN_").lower(),
            mujoco.mjtBias(model.actuator_biastype[a]).name.removeprefix("mjBIAS_").lower(),
            mujoco.mjtDyn(model.actuator_dyntype[a]).name.removeprefix("mjDYN_").lower(),
        )
        action, detail = "replaced actuator", "gaintype={} biastype={} dyntype={}".format(*kinds) + gear_text
    return _bounded(jname, action, _name(model, a), detail, ranges)


def _scaled(factor: float, bounds: np.ndarray) -> tuple[float, float]:
    """``factor · [lo, hi]`` as an ordered pair (a negative gear swaps the ends)."""
    lo, hi = sorted((factor * float(bounds[0]), factor * float(bounds[1])))
    return lo, hi


def _bounded(
    jname: str, action: DriveAction, actuator: str | None, detail: str, ranges: list[tuple[str, float, float]]
) -> JointDrive:
    """The drive whose range is the intersection of ``ranges`` (unbounded when empty)."""
    lower = max((lo for _, lo, _ in ranges), default=-np.inf)
    upper = min((hi for _, _, hi in ranges), default=np.inf)
    source = " ∩ ".join(name for name, _, _ in ranges) or "none"
    return JointDrive(jname, action, actuator, detail, lower, upper, source)
