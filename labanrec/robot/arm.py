"""What labanrec knows of an arm: its URDF, joints, frames, limits and home pose.

An :class:`Arm` is a frozen description; it does no computation. Its kinematics come from
:class:`labanrec.robot.kinematics.ArmKinematics`; the built-in arms and the arms read from
a URDF (with a limits file) from :mod:`labanrec.robot.arms`.

The joints of an arm are the movable joints on the chain from the URDF's root to the
end-effector frame, in chain order: they are what labanrec plans, commands and measures.
Any other movable joint of the URDF (the Panda's fingers) is *held* at a fixed position,
logged in /joint_states after the arm's joints.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labanrec.robot.limits import FloatArray, JointLimits


@dataclass(frozen=True, eq=False)
class Arm:
    """One robot arm. Compared and hashed by identity (its arrays are not hashable), so
    that a model built once per arm can be cached (:func:`labanrec.robot.kinematics`).

    Attributes:
        name: ``panda``, ``fr3``, ``xarm7``, ``ur5``, or the name of a URDF's ``<robot>``.
        urdf_text: The URDF as logged on /robot_description (``package://`` paths kept).
        urdf_path: The file it was read from (relative meshes resolve beside it), or None.
        joint_names: The arm's joints, base to tip (``dof`` of them).
        held_joints: The URDF's other movable joints and the position each is held at.
        ee_frame: The end-effector frame (tool centre point), a URDF link or frame name.
        base_frame: The URDF's root link, the frame of every position labanrec reports.
        limits: The joints' limits (position, velocity, acceleration, jerk, torque).
        home_q_rad: The home pose, shape (dof,).
        limits_source: Where the limits come from (cited in ``labanrec info`` and docs).
    """

    name: str
    urdf_text: str
    urdf_path: Path | None
    joint_names: tuple[str, ...]
    held_joints: tuple[tuple[str, float], ...]
    ee_frame: str
    base_frame: str
    limits: JointLimits
    home_q_rad: FloatArray
    limits_source: str

    @property
    def dof(self) -> int:
        """The number of arm joints."""
        return len(self.joint_names)

    @property
    def held_joint_names(self) -> tuple[str, ...]:
        """The names of the held joints, in URDF order."""
        return tuple(name for name, _ in self.held_joints)

    @property
    def message_joint_names(self) -> tuple[str, ...]:
        """The joint order of labanrec's /joint_states: the arm's, then the held ones."""
        return self.joint_names + self.held_joint_names


@functools.cache
def held_joint_ranges(arm: Arm) -> FloatArray:
    """(held, 2): each held joint's position range (lower, upper) from the URDF's
    ``<limit>``, ``(-inf, inf)`` where the URDF gives none (a continuous joint) or its text
    cannot be read (the Panda's fingers: 0 to 0.04 m each)."""
    ranges = np.tile([-math.inf, math.inf], (len(arm.held_joints), 1))
    try:
        root = ET.fromstring(arm.urdf_text)
    except ET.ParseError:
        return ranges
    by_name = {joint.get("name"): joint for joint in root.iter("joint")}
    for k, name in enumerate(arm.held_joint_names):
        joint = by_name.get(name)
        limit = None if joint is None or joint.get("type") == "continuous" else joint.find("limit")
        if limit is None:
            continue
        for column, key in enumerate(("lower", "upper")):
            try:
                value = float(limit.get(key, "nan"))
            except ValueError:
                continue
            if math.isfinite(value):
                ranges[k, column] = value
    ranges.setflags(write=False)
    return ranges
