"""Freezing the joints a run does not control: a gripper's fingers, say, on a published arm file.

Published arm files often carry more degrees of freedom than the arm's hinges: the Franka Panda
of MuJoCo Menagerie has two slide joints for its fingers, coupled by a tendon, an equality and a
tendon actuator. A run controls the joints named in ``robot.joints``; every other joint is
*frozen*: removed from the model, so that its body becomes a rigid part of its parent at the
joint's reference position (``qpos0``: for the Panda, fingers closed). Whatever depended on a
frozen joint goes with it: tendons through it, actuators on it or on such a tendon, equality
constraints and sensors naming it; keyframes keep the entries of the remaining joints and
actuators. The masses stay, so the arm's dynamics keep the hand's weight.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from redqp.errors import ModelError

#: Size of a joint in ``qpos`` and ``qvel`` by joint type.
_QPOS_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 7, mujoco.mjtJoint.mjJNT_BALL: 4}
_QVEL_SIZE = {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}


def frozen_joints(model: mujoco.MjModel, keep: Sequence[str]) -> list[str]:
    """Names of the joints of ``model`` not in ``keep``, in model order.

    Raises:
        ModelError: A name of ``keep`` is not a joint of the model.
    """
    names = [model.joint(j).name for j in range(model.njnt)]
    unknown = [name for name in keep if name not in names]
    if unknown:
        raise ModelError(f"joint {unknown[0]!r} not found in the MJCF model; available joints: {names}")
    return [name for name in names if name not in keep]


def freeze(spec: mujoco.MjSpec, model: mujoco.MjModel, frozen: Sequence[str]) -> None:
    """Remove the joints ``frozen`` from ``spec`` with everything that depends on them.

    Args:
        spec: The spec ``model`` was compiled from, edited in place (compile it again afterwards).
        model: ``spec`` compiled: it says which tendons, actuators, equalities and sensors refer to
            the frozen joints, and where their entries sit in the keyframes.
        frozen: Names of the joints to freeze (see :func:`frozen_joints`).
    """
    if not frozen:
        return
    joint_ids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in frozen}
    tendons = {
        t
        for t in range(model.ntendon)
        for w in range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t])
        if model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT and model.wrap_objid[w] in joint_ids
    }
    actuators = [
        a
        for a in range(model.nu)
        if (model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] in joint_ids)
        or (model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_TENDON and model.actuator_trnid[a, 0] in tendons)
    ]
    equalities = [
        e
        for e in range(model.neq)
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
        and (model.eq_obj1id[e] in joint_ids or model.eq_obj2id[e] in joint_ids)
    ]
    sensors = [
        s
        for s in range(model.nsensor)
        if (model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_JOINT and model.sensor_objid[s] in joint_ids)
        or (model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_TENDON and model.sensor_objid[s] in tendons)
        or (model.sensor_objtype[s] == mujoco.mjtObj.mjOBJ_ACTUATOR and model.sensor_objid[s] in actuators)
    ]
    # delete by position in the spec's lists, which follow the compiled model's order
    for items, indices in (
        (spec.sensors, sensors),
        (spec.actuators, actuators),
        (spec.equalities, equalities),
        (spec.tendons, sorted(tendons)),
        (spec.joints, sorted(joint_ids)),
    ):
        doomed = [items[i] for i in indices]
        for element in doomed:
            spec.delete(element)
    _trim_keyframes(spec, model, joint_ids, set(actuators))  # (delete checks the keyframes' old sizes)


def _trim_keyframes(spec: mujoco.MjSpec, model: mujoco.MjModel, joints: set[int], actuators: set[int]) -> None:
    """Keep, in every keyframe, the ``qpos``/``qvel``/``ctrl`` entries of the remaining joints and actuators."""
    qpos_keep = np.ones(model.nq, dtype=bool)
    qvel_keep = np.ones(model.nv, dtype=bool)
    for j in joints:
        kind = mujoco.mjtJoint(model.jnt_type[j])
        start, size = model.jnt_qposadr[j], _QPOS_SIZE.get(kind, 1)
        qpos_keep[start : start + size] = False
        start, size = model.jnt_dofadr[j], _QVEL_SIZE.get(kind, 1)
        qvel_keep[start : start + size] = False
    ctrl_keep = np.array([a not in actuators for a in range(model.nu)], dtype=bool)
    for index, key in enumerate(spec.keys):
        for field, keep in (("qpos", qpos_keep), ("qvel", qvel_keep), ("ctrl", ctrl_keep)):
            values = np.asarray(getattr(key, field), dtype=float)
            if values.size == 0:
                continue
            if values.size != keep.size:
                raise ModelError(
                    f"keyframe {key.name or index!r} has {values.size} {field} entries, the model {keep.size}"
                )
            setattr(key, field, values[keep].tolist())
        if np.asarray(key.act).size:  # activations of removed actuators cannot be told apart: drop them all
            key.act = []
