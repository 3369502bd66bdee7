"""Checks of a teaching recording against the protocol and the arm's limits.

Read back from the file (not from the simulation), so they check what every later
stage will read: the end effector passes each waypoint in the order A, B, C, A; every
joint stays inside the position, velocity and acceleration limits (the acceleration by
finite differences of the recorded positions, as a replay's preflight judges it); the
last joint (joint 7, Strong Weight) stays still; the arm touches neither itself nor the
floor at any recorded sample (MuJoCo's collision detection on the arm's collision meshes:
a taught take that does would be refused by ``labanrec replay``, as a real arm's
self-collision avoidance would stop it). The arm is the one given, or the built-in arm
whose joints the file carries (the Panda's first).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from labanrec import robot
from labanrec.errors import RecordingFormatError
from labanrec.io import mcapfile
from labanrec.io.trajectory import trajectory_from_arrays
from labanrec.laban.annotate import posture_form
from labanrec.laban.segmentation import waypoint_approaches
from labanrec.laban.thresholds import DEFAULT_THRESHOLDS
from labanrec.robot.arm import Arm
from labanrec.robot.arms import BUILTIN_ARMS, builtin_arm
from labanrec.robot.workspace import LINE_ORDER
from labanrec.sim import scene

WAYPOINT_TOLERANCE_M = 0.02
"""The end effector must pass within this distance of each waypoint."""

J7_TOLERANCE_DEG = 1.0
"""The last joint (joint 7) must move less than this (Strong Weight; under Light Weight
the hand turns it, and it is not checked)."""


@dataclass(frozen=True)
class TeachingReport:
    """What :func:`check_recording` measured.

    Attributes:
        path: The recording.
        duration_s: Recorded time.
        waypoint_errors_m: Closest approach to each waypoint, in order (A, B, C, A).
        waypoint_times_s: When each closest approach happened (increasing when in order).
        j7_range_deg: Range of the last joint (joint 7 of a 7-DoF arm).
        position_margin_rad: Smallest distance to a position limit (negative = violated).
        velocity_ratio: Largest |dq| / dq_max over the arm joints.
        acceleration_ratio: Largest |ddq| / ddq_max over the arm joints, by finite
            differences of the recorded positions at their times (what a replay's
            preflight judges).
        acceleration_joint: The joint where it is largest.
        strong: The take's expression has Strong Weight (the last joint held still).
        contact: The first contact of the robot at a recorded sample ("" when none).
        contact_s: When it happened (None when none).
        form: The Shape Form the take's expression asks for ("" when it does not say).
        form_read: The form its posture reads, as annotate labels it, and why (the
            descriptor, its value and threshold).
        form_share: The share of samples whose posture shows the asked form.
    """

    path: Path
    duration_s: float
    waypoint_errors_m: tuple[float, ...]
    waypoint_times_s: tuple[float, ...]
    j7_range_deg: float
    position_margin_rad: float
    velocity_ratio: float
    acceleration_ratio: float = 0.0
    acceleration_joint: str = ""
    strong: bool = True
    contact: str = ""
    contact_s: float | None = None
    form: str = ""
    form_read: tuple[str, str] = ("", "")
    form_share: float = 1.0

    @property
    def in_order(self) -> bool:
        return all(
            b > a for a, b in zip(self.waypoint_times_s, self.waypoint_times_s[1:], strict=False)
        )

    @property
    def violations(self) -> list[str]:
        """Every check that failed, as text."""
        out = []
        for name, error in zip(LINE_ORDER, self.waypoint_errors_m, strict=True):
            if error > WAYPOINT_TOLERANCE_M:
                out.append(f"waypoint {name} missed by {error * 1000:.1f} mm")
        if not self.in_order:
            out.append("waypoints not passed in the order A, B, C, A")
        if self.strong and self.j7_range_deg >= J7_TOLERANCE_DEG:
            out.append(f"joint 7 moved {self.j7_range_deg:.2f} deg")
        if self.position_margin_rad < 0:
            out.append(f"position limit exceeded by {-self.position_margin_rad:.4f} rad")
        if self.velocity_ratio > 1.0:
            out.append(f"velocity limit exceeded ({self.velocity_ratio:.2f} of the limit)")
        if self.contact:
            out.append(f"{self.contact} at {self.contact_s:.2f} s (a replay refuses it)")
        held = DEFAULT_THRESHOLDS.static_min_form_share
        if self.form and self.form_read[0] != self.form:
            out.append(f"Shape Form {self.form} not held: the posture reads {self.form_read[0]} "
                       f"({self.form_read[1]}); the form cannot hold these waypoints")  # fmt: skip
        elif self.form and self.form_share < held:
            out.append(f"Shape Form {self.form} held {self.form_share:.0%} of the take "
                       f"(a held form: {held:.0%})")  # fmt: skip
        if self.acceleration_ratio > 1.0:
            out.append(f"acceleration limit exceeded ({self.acceleration_ratio:.2f} of "
                       f"{self.acceleration_joint}'s; labanrec replay names the --rate that "
                       "keeps it)")  # fmt: skip
        return out


def _arm_of(names: tuple[str, ...] | list[str], path: Path) -> Arm:
    """The built-in arm whose joints all appear in a JointState's names."""
    for name in BUILTIN_ARMS:
        arm = builtin_arm(name)
        if set(arm.joint_names) <= set(names):
            return arm
    raise RecordingFormatError("/joint_states carries the joints of no built-in arm "
                               f"({', '.join(BUILTIN_ARMS)}); give the arm", path=path)  # fmt: skip


def check_recording(path: str | Path, arm: Arm | None = None) -> TeachingReport:
    """Measure a recording against the teaching protocol and ``arm``'s limits (the
    built-in arm whose joints the file carries when None).

    Raises:
        RecordingFormatError: unreadable file, no ``labanrec.session`` waypoints, or the
            joints of no known arm.
    """
    path = Path(path)
    _, batch = mcapfile.read_joint_states(path)
    if arm is None:
        arm = _arm_of(list(batch.names), path)
    missing = [name for name in arm.joint_names if name not in batch.names]
    if missing:
        raise RecordingFormatError(f"/joint_states has no joint {missing[0]!r}", path=path)
    session = mcapfile.read_metadata(path).get("labanrec.session")
    if not session or not isinstance(session.get("waypoints"), dict):
        raise RecordingFormatError("no labanrec.session metadata with waypoints", path=path)
    waypoints = np.asarray(session["waypoints"]["positions_m"], dtype=np.float64)  # type: ignore[index]
    index = [batch.names.index(n) for n in arm.joint_names]
    q = batch.position[:, index]
    t_s = (batch.stamps_ns - batch.stamps_ns[0]) / 1e9
    ee = robot.kinematics(arm).ee_positions(q)
    # B, then C after B, then the first A before B and the last A after C.
    found, closest = waypoint_approaches(ee, waypoints)
    errors = [float(d) for d in closest]
    times = [float(t_s[i]) for i in found]
    limits = arm.limits
    margin = float(np.min(np.minimum(q - limits.q_min_rad, limits.q_max_rad - q)))
    dq = batch.velocity[:, index] if batch.velocity.shape[1] else np.gradient(q, t_s, axis=0)
    velocity_ratio = float(np.max(np.abs(dq) / limits.dq_max_rad_s))
    ddq = np.gradient(np.gradient(q, t_s, axis=0), t_s, axis=0) if len(q) > 2 else 0.0 * q
    shares = np.max(np.abs(ddq), axis=0) / limits.ddq_max_rad_s2
    worst = int(np.argmax(shares))
    contact = _first_contact(arm, q, _held_positions(arm, batch.names, batch.position))
    form = _form_of(session)
    form_read, form_share = ("", ""), 1.0
    if form:
        read = posture_form(trajectory_from_arrays(t_s, q, arm=arm))
        why = f"{read.descriptor}: {read.measured:.1f}, threshold {read.threshold:g}"
        form_read = (str(read.value), why)
        form_share = float(read.details["share"]) if read.value == form else 0.0
    return TeachingReport(
        path=path,
        duration_s=float(t_s[-1]),
        waypoint_errors_m=tuple(errors),
        waypoint_times_s=tuple(times),
        j7_range_deg=float(np.degrees(np.ptp(q[:, -1]))),
        position_margin_rad=margin,
        velocity_ratio=velocity_ratio,
        acceleration_ratio=float(shares[worst]),
        acceleration_joint=arm.joint_names[worst],
        strong=_weight_of(session) != "light",
        contact="" if contact is None else contact[1],
        contact_s=None if contact is None else float(t_s[contact[0]]),
        form=form,
        form_read=form_read,
        form_share=form_share,
    )


def _held_positions(
    arm: Arm, names: tuple[str, ...] | list[str], position: np.ndarray
) -> np.ndarray:
    """The held joints' recorded positions (N, h), or their held values (h,) when the
    file does not carry them all."""
    if all(name in names for name in arm.held_joint_names):
        return position[:, [list(names).index(name) for name in arm.held_joint_names]]
    return np.array([value for _, value in arm.held_joints], dtype=np.float64)


def _first_contact(arm: Arm, q_rad: np.ndarray, held_m: np.ndarray) -> tuple[int, str] | None:
    """The first recorded sample at which the robot touches itself or the scene (the
    arm's MuJoCo scene without the teaching hand), or None."""
    model = scene.build_spec([], arm=arm, lines=[], teaching_hand=False).compile()
    ids = scene.scene_ids(model, arm)
    return scene.first_contact(model, mujoco.MjData(model), ids, q_rad, held_m)


def _form_of(session: dict[str, object]) -> str:
    """The Shape Form of the session's expression ("" when it does not say)."""
    expression = session.get("expression")
    shape = expression.get("shape") if isinstance(expression, dict) else None
    form = shape.get("form") if isinstance(shape, dict) else None
    return str(form) if isinstance(form, str) else ""


def _weight_of(session: dict[str, object]) -> str:
    """The Weight of the session's expression ("strong" when it does not say)."""
    expression = session.get("expression")
    effort = expression.get("effort") if isinstance(expression, dict) else None
    return str(effort.get("weight", "strong")) if isinstance(effort, dict) else "strong"
