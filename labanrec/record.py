"""``labanrec record``: a teaching session written to MCAP, block by block.

The layout written here is the recording contract (schemas/README.md):

=========================  ==============================  =========================
topic                      type                            rate
=========================  ==============================  =========================
/joint_states              sensor_msgs/msg/JointState      ``rate_hz`` (physics rate)
/robot_description         std_msgs/msg/String             once, at t = 0
/tf_static                 tf2_msgs/msg/TFMessage          once, at t = 0
/tf                        tf2_msgs/msg/TFMessage          ``TF_RATE_HZ``
/virtual_hand/pose         geometry_msgs/msg/PoseStamped   ``HAND_RATE_HZ``
/virtual_hand/wrench       geometry_msgs/msg/WrenchStamped ``HAND_RATE_HZ``
/waypoints                 geometry_msgs/msg/PoseArray     once, at t = 0
/scene/markers             visualization_msgs/MarkerArray  once, at t = 0
=========================  ==============================  =========================

plus the metadata record ``labanrec.session``. Times are simulated time from the start
of the take (t = 0 is the first instant at the start pose); ``header.stamp`` equals the
log time. Each block of simulation is written as it is made, to a temporary file beside
the target that is renamed when the take is finished; Ctrl-C finishes the file with
what was recorded so far.
"""

from __future__ import annotations

import platform
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from labanrec import __version__, robot, scene
from labanrec.errors import InputError
from labanrec.expressions import Expression
from labanrec.mcapfile import RecordingWriter
from labanrec.session import SimBlock, TeachingSession
from labanrec.teach_controller import DEFAULT_GAINS
from labanrec.teaching import TEACHING_TABLE
from labanrec.transforms import link_transforms, tf_message, urdf_joints
from labanrec.workspace import LINE_ORDER, LINES

PHYSICS_RATE_HZ = int(round(1.0 / scene.PHYSICS_TIMESTEP_S))
TF_RATE_HZ = 50
HAND_RATE_HZ = 100
BASE_FRAME = robot.BASE_FRAME
SESSION_METADATA = "labanrec.session"
SESSION_SCHEMA_VERSION = 1


@dataclass(frozen=True)
class RecordConfig:
    """What to record and where.

    Attributes:
        expression: The expression to teach.
        output: The MCAP file to write.
        seed: Seeds the teacher's variability.
        rate_hz: /joint_states rate; must divide the 1000 Hz physics rate.
        force: Overwrite an existing output.
    """

    expression: Expression
    output: Path
    seed: int = 0
    rate_hz: int = PHYSICS_RATE_HZ
    force: bool = False

    def __post_init__(self) -> None:
        rate = self.rate_hz
        if isinstance(rate, bool) or not isinstance(rate, int):
            raise InputError(f"invalid rate {rate!r}: give a whole number of Hz")
        if not 10 <= rate <= PHYSICS_RATE_HZ or PHYSICS_RATE_HZ % rate != 0:
            raise InputError(
                f"invalid rate {rate} Hz: it must divide the {PHYSICS_RATE_HZ} Hz physics rate "
                "and lie in 10..1000 Hz (e.g. 1000, 500, 250, 100)"
            )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"invalid seed {self.seed!r}: give a non-negative integer")


@dataclass(frozen=True)
class RecordResult:
    """What a recording wrote.

    Attributes:
        path: The file.
        duration_s: Simulated seconds recorded.
        planned_duration_s: Length of the full take.
        messages: Messages written.
        completed: False when the take was interrupted.
        wall_s: Wall-clock seconds.
    """

    path: Path
    duration_s: float
    planned_duration_s: float
    messages: int
    completed: bool
    wall_s: float

    @property
    def real_time_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else float("inf")


def _stamp(time_s: float) -> dict[str, int]:
    ns = int(round(time_s * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _point(p: Any) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _markers() -> dict[str, object]:
    """Lines A, B, C as visualization_msgs/Marker line strips plus their labels."""
    markers: list[dict[str, object]] = []
    for k, line in enumerate(LINES.values()):
        color = dict(zip("rgba", map(float, line.rgba), strict=True))
        header = {"stamp": _stamp(0.0), "frame_id": BASE_FRAME}
        markers.append(
            {
                "header": header,
                "ns": "lines",
                "id": k,
                "type": 4,  # LINE_STRIP
                "action": 0,
                "pose": {"orientation": {"w": 1.0}},
                "scale": {"x": 0.012},
                "color": color,
                "points": [_point(line.start_m), _point(line.end_m)],
                "frame_locked": True,
            }
        )
        markers.append(
            {
                "header": header,
                "ns": "labels",
                "id": k,
                "type": 9,  # TEXT_VIEW_FACING
                "action": 0,
                "pose": {"position": _point(np.asarray(line.end_m) + [0, 0, 0.05]),
                         "orientation": {"w": 1.0}},
                "scale": {"z": 0.06},
                "color": color,
                "text": line.name,
                "frame_locked": True,
            }
        )  # fmt: skip
    return {"markers": markers}


def session_metadata(session: TeachingSession, config: RecordConfig) -> dict[str, object]:
    """The ``labanrec.session`` metadata: everything needed to know and redo the take."""
    import pinocchio

    expression = session.expression
    return {
        "schema_version": SESSION_SCHEMA_VERSION,
        "expression": expression.as_dict(),
        "waypoints": {
            "order": list(LINE_ORDER),
            "positions_m": expression.waypoints_m.tolist(),
            "lines": {
                name: {"start_m": list(line.start_m), "end_m": list(line.end_m)}
                for name, line in LINES.items()
            },
        },
        "robot": {
            "name": "franka_emika_panda",
            "urdf": "example-robot-data: robots/panda_description/urdf/panda.urdf",
            "joint_names": list(robot.JOINT_NAMES),
            "arm_joint_names": list(robot.ARM_JOINT_NAMES),
            "ee_frame": robot.EE_FRAME,
            "base_frame": BASE_FRAME,
            "limits": robot.PANDA_LIMITS.as_dict(),
            "home_q_rad": robot.HOME_Q_RAD.tolist(),
            "start_q_rad": session.q_start_rad.tolist(),
        },
        "rates": {
            "physics_hz": PHYSICS_RATE_HZ,
            "joint_states_hz": config.rate_hz,
            "tf_hz": TF_RATE_HZ,
            "hand_hz": HAND_RATE_HZ,
            "control_hz": DEFAULT_GAINS.control_rate_hz,
        },
        "seed": config.seed,
        "planned_duration_s": session.duration_s,
        "teaching": TEACHING_TABLE.as_dict(),
        "controller": DEFAULT_GAINS.as_dict(),
        "hand_spring": {
            "stiffness_n_m": scene.HAND_STIFFNESS_N_M,
            "damping_n_s_m": scene.HAND_DAMPING_N_S_M,
        },
        "plan_events": session.plan.as_dict(),
        "time_base": "simulated time from the start of the take",
        "versions": {
            "labanrec": __version__,
            "mujoco": mujoco.__version__,
            "pinocchio": str(pinocchio.__version__),
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
    }


class _BlockWriter:
    """Writes each simulated block: joint states, transforms and the hand."""

    def __init__(self, writer: RecordingWriter, rate_hz: int, dt_s: float) -> None:
        self.writer = writer
        self.joint_decimation = int(round(1.0 / (rate_hz * dt_s)))
        self.tf_decimation = int(round(1.0 / (TF_RATE_HZ * dt_s)))
        self.hand_decimation = int(round(1.0 / (HAND_RATE_HZ * dt_s)))
        self.dt_s = dt_s
        joints = urdf_joints()
        self.moving = tuple(j for j in joints if not j.is_fixed)
        self.fixed = tuple(j for j in joints if j.is_fixed)
        self.recorded_s = 0.0

    def static(self, q0: np.ndarray) -> None:
        writer = self.writer
        writer.write("/robot_description", "std_msgs/msg/String", {"data": robot.urdf_text()}, 0)
        writer.channel("/tf_static", "tf2_msgs/msg/TFMessage", latched=True)
        trans, rot = link_transforms(q0[None, :], self.fixed)
        writer.write("/tf_static", "tf2_msgs/msg/TFMessage",
                     tf_message(0, self.fixed, trans[0], rot[0]), 0)  # fmt: skip
        trans, rot = link_transforms(q0[None, :], self.moving)
        writer.write("/tf", "tf2_msgs/msg/TFMessage", tf_message(0, self.moving, trans[0], rot[0]), 0)
        writer.write("/scene/markers", "visualization_msgs/msg/MarkerArray", _markers(), 0)

    def waypoints(self, waypoints_m: np.ndarray) -> None:
        poses = [{"position": _point(p), "orientation": {"w": 1.0}} for p in waypoints_m]
        message = {"header": {"stamp": _stamp(0.0), "frame_id": BASE_FRAME}, "poses": poses}
        self.writer.write("/waypoints", "geometry_msgs/msg/PoseArray", message, 0)

    def block(self, block: SimBlock, step0: int) -> None:
        steps = step0 + 1 + np.arange(len(block))
        stamps_ns = np.round(block.time_s * 1e9).astype(np.int64)
        pick = steps % self.joint_decimation == 0
        self.writer.write_joint_states(
            "/joint_states",
            stamps_ns[pick],
            robot.JOINT_NAMES,
            block.q_rad[pick],
            block.dq_rad_s[pick],
            block.effort[pick],
        )
        tf_pick = np.flatnonzero(steps % self.tf_decimation == 0)
        if len(tf_pick):
            trans, rot = link_transforms(block.q_rad[tf_pick], self.moving)
            for k, i in enumerate(tf_pick):
                message = tf_message(int(stamps_ns[i]), self.moving, trans[k], rot[k])
                self.writer.write("/tf", "tf2_msgs/msg/TFMessage", message, int(stamps_ns[i]))
        for i in np.flatnonzero(steps % self.hand_decimation == 0):
            stamp = int(stamps_ns[i])
            sec, nanosec = divmod(stamp, 1_000_000_000)
            header = {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": BASE_FRAME}
            pose = {"position": _point(block.hand_m[i]), "orientation": {"w": 1.0}}
            self.writer.write("/virtual_hand/pose", "geometry_msgs/msg/PoseStamped",
                              {"header": header, "pose": pose}, stamp)  # fmt: skip
            wrench = {"force": _point(block.hand_force_n[i]), "torque": _point((0.0, 0.0, 0.0))}
            self.writer.write("/virtual_hand/wrench", "geometry_msgs/msg/WrenchStamped",
                              {"header": header, "wrench": wrench}, stamp)  # fmt: skip
        self.recorded_s = float(block.time_s[-1])


def record(
    config: RecordConfig,
    *,
    progress: Callable[[float, float], None] | None = None,
    session: TeachingSession | None = None,
) -> RecordResult:
    """Run a headless teaching session and write it to ``config.output``.

    Args:
        config: What to record.
        progress: Called with (simulated seconds done, total) after each block.
        session: A prepared session (a fresh one is made when None).

    Returns:
        What was written. ``completed`` is False when a KeyboardInterrupt stopped the
        take; the file is then finished with the messages up to that point and the
        interrupt is re-raised as :class:`RecordingInterrupted`.
    """
    import time

    wall0 = time.perf_counter()
    writer = RecordingWriter(config.output, force=config.force)
    if session is None:
        try:
            session = TeachingSession(config.expression, seed=config.seed)
        except BaseException:
            writer.abort()
            raise
    blocks = _BlockWriter(writer, config.rate_hz, session.dt_s)
    completed = False
    try:
        with writer:
            writer.add_metadata(SESSION_METADATA, session_metadata(session, config))
            q0 = np.concatenate([session.q_start_rad, [robot.FINGER_OPENING_M] * 2])
            blocks.static(q0)
            blocks.waypoints(np.asarray(session.plan.waypoints_m))
            step0 = 0
            for block in session.run():
                blocks.block(block, step0)
                step0 += len(block)
                if progress is not None:
                    progress(blocks.recorded_s, session.duration_s)
            completed = True
    except KeyboardInterrupt:
        raise RecordingInterrupted(
            RecordResult(
                path=config.output,
                duration_s=blocks.recorded_s,
                planned_duration_s=session.duration_s,
                messages=writer.message_count,
                completed=False,
                wall_s=time.perf_counter() - wall0,
            )
        ) from None
    return RecordResult(
        path=config.output,
        duration_s=blocks.recorded_s,
        planned_duration_s=session.duration_s,
        messages=writer.message_count,
        completed=completed,
        wall_s=time.perf_counter() - wall0,
    )


class RecordingInterrupted(KeyboardInterrupt):
    """A recording stopped by Ctrl-C; the file holds what was recorded.

    Attributes:
        result: What was written.
    """

    def __init__(self, result: RecordResult) -> None:
        super().__init__(f"interrupted after {result.duration_s:.2f} s")
        self.result = result
