"""``labanrec replay``: move to the start pose, play the log back on the simulated arm.

As in the paper (a motion planner first took the robot to the trajectory's initial
configuration, then the recorded joint angles were replayed in order), and as carefully
as a real arm (a Panda's FCI, say) demands, on the file's arm (``--robot``):

1. The command: the log's window (``--start-offset``, ``--until``, time-scaled by
   ``--rate``) is smoothed into a 1 kHz playback command (:mod:`labanrec.motion.smoothing`:
   one zero-phase Gaussian low-pass, its width from the noise it measures), and the whole
   replay becomes one continuous command stream (:mod:`labanrec.motion.stream`): move to
   start, playback, each return and loop, return home, each phase from the state where
   the last one ended.
2. Preflight: that whole stream is checked by finite differences at 1 kHz against the
   arm's position, velocity, acceleration and jerk limits, its predicted torques
   against the torque limits, and a safety stop from every 50 ms of it. A violation
   refuses the replay (exit 1) with a report per joint and time and a fix that works
   (``--rate R``, checked before it is named). The whole stream is checked for contacts
   in MuJoCo (every 10 ms, the playback at the log's samples where those are further
   apart): one refuses the replay (exit 1; in the log's motion, with a window before it
   named), as a real Panda's self-collision avoidance would. ``--dry-run`` stops here.
3. Playback: a joint impedance with feed-forward on the arm in MuJoCo. Each joint's
   actuator applies the spring (the P gain, against the commanded position) and the
   feed-forward: the inverse dynamics of the commanded motion (Pinocchio RNEA without
   gravity, plus the rotor inertia and the URDF's joint friction and viscous damping,
   against the commanded velocity) plus D times the commanded velocity, while a damping of
   D (passive, beside the joint's own URDF damping, which the simulated arm keeps) acts on
   its velocity, so the D term acts on the velocity error. Gravity is compensated
   by MuJoCo (body gravcomp through the actuators), from the same URDF. The 1 kHz loop
   runs natively (``mujoco.rollout``), in blocks checked afterwards (:class:`PlaybackSim`),
   simulated on a worker thread while the blocks before them are checked and logged. The
   worker begins as soon as the stream is planned, while the feed-forward is made (part
   by part) and the preflight and the contact check run (:class:`SimulationAhead`);
   nothing it simulates is checked, logged or shown before they have passed, and a
   refusal drops it: the result is that of a run begun after them, bit for bit. Before
   playback begins the start tolerance (like MoveIt's allowed start tolerance) is
   checked.
4. Safety: the replay stops smoothly (a Ruckig stop to rest from the last commanded
   state) and exits 1, with the log written up to the stop, when a joint's tracking
   error exceeds ``tracking_tolerance_rad``, when the joint torque (spring + damper +
   feed-forward + gravity, before it is applied) would exceed a torque limit, when a
   measured velocity would exceed its limit, or on a collision of the robot with itself,
   the floor or the scene.

Timing: row k of the result is the measured state at t = k ms and the command applied
from that instant (the state the command of row k is compared with is the same instant's).
"""

from __future__ import annotations

import itertools
import math
import queue
import shlex
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from numbers import Real
from typing import Any, Self

import mujoco
import numpy as np
import numpy.typing as npt
from mujoco import rollout

from labanrec.errors import CheckFailed, InputError
from labanrec.io.trajectory import JointTrajectory, degrees_fix, looks_like_degrees
from labanrec.motion.smoothing import (
    CONTROL_RATE_HZ,
    DEVIATION_TOLERANCE_RAD,
    DT_S,
    SIGMA_STEP,
    PlaybackCommand,
    cleaned,
    initial_sigma_s,
    measure_noise,
    noise_deviation_allowed_rad,
    smooth_window,
)
from labanrec.motion.stream import (
    LIMIT_EPS,
    PLAN_SHARE,
    TORQUE_SHARE,
    CommandStream,
    Preflight,
    PreflightFailed,
    StreamPhase,
    Violation,
    at_rest_around,
    feed_forward,
    limit_shares,
    limit_violations,
    motion_feed_forward,
    plan_stream,
    planned_gravity,
    preflight,
    stop_ramp,
)
from labanrec.robot.arm import Arm
from labanrec.robot.model import check_within_position_limits, kinematics
from labanrec.sim import scene

__all__ = [
    "CONTROL_RATE_HZ",
    "DT_S",
    "KD_NMS_RAD",
    "KP_NM_RAD",
    "LoggedRows",
    "Phase",
    "PlaybackSim",
    "PreflightFailed",
    "ReplayOptions",
    "ReplayPlan",
    "ReplayResult",
    "RowSink",
    "SimulationAhead",
    "Violation",
    "plan_replay",
    "replay_trajectory",
    "result_from",
    "run_plan",
]

FloatArray = npt.NDArray[np.floating[Any]]

KP_NM_RAD = (900.0, 900.0, 900.0, 900.0, 300.0, 200.0, 100.0)
"""P gains of the playback joint impedance, base to tip, tuned on a 7-joint arm of 87 and
12 Nm joints (the Panda); another arm's gains come from them (:func:`impedance_gains`)."""

KD_NMS_RAD = (45.0, 45.0, 45.0, 45.0, 12.0, 8.0, 4.0)
"""D gains of the playback joint impedance (as :data:`KP_NM_RAD`)."""

REFERENCE_TAU_MAX_NM = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
"""The torque limits the reference gains were tuned for."""


def impedance_gains(arm: Arm) -> tuple[FloatArray, FloatArray]:
    """P and D gains (dof,) of the playback impedance for ``arm``: the reference gains
    resampled along its chain (base to tip), each joint's lowered by the share its torque
    limit has of the reference's there (never raised), so the spring's torque for a given
    error stays as large a share of the limit as on the reference arm."""
    dof = arm.dof
    where = np.linspace(0.0, 1.0, dof)
    ref = np.linspace(0.0, 1.0, len(KP_NM_RAD))
    kp, kd = np.interp(where, ref, KP_NM_RAD), np.interp(where, ref, KD_NMS_RAD)
    scale = np.minimum(1.0, arm.limits.tau_max_nm / np.interp(where, ref, REFERENCE_TAU_MAX_NM))
    if dof == len(KP_NM_RAD):  # a 7-joint arm: the reference gains joint by joint
        kp, kd = np.asarray(KP_NM_RAD), np.asarray(KD_NMS_RAD)
        scale = np.minimum(1.0, arm.limits.tau_max_nm / np.asarray(REFERENCE_TAU_MAX_NM))
    return kp * scale, kd * scale


FINGER_STIFFNESS_N_M = 2000.0
FINGER_DAMPING_NS_M = 20.0

CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL.value | mujoco.mjtState.mjSTATE_QFRC_APPLIED.value)
"""What each control vector of the native loop sets: the actuators' controls, then the
joint torques applied from outside (``data.qfrc_applied`` when the run starts: a push)."""

BLOCK_STEPS = 500
"""Control periods simulated per native rollout call (then checked, logged, streamed)."""

AHEAD_STEPS = 128_000
"""Control periods the native loop may simulate ahead of the checks (see
:class:`_NativeLoop`): about a second of this machine's physics, which the making of the
feed-forward and the preflight of a long log take (:class:`SimulationAhead`); held, their
states and sensors take 30 MB on the Panda (nothing is held once the checks keep up)."""

STOP_CHECK_STEPS = 5
"""The tracking error is checked every this many control periods (torques every one)."""

START_POSE_ROOM_RAD = 1e-3
"""How far inside its position limits each joint of a ``--from-pose`` must be: the arm
brought to rest there (the move to start, ``--return-home``) overshoots the command by
its tracking error, 0.1 mrad past a limit the pose sat on (the measured joint state
then left the limits, which ``labanrec doctor`` reports); ten times that."""

MOVE_TOLERANCE_RAD = 0.5
"""The tracking error that stops a move between phases."""

STOP_HOLD_S = 0.3
"""After a safety stop's ramp the command holds the stop's pose this long (the arm settles)."""

RATE_REFINEMENTS = 3
"""Halvings between the first --rate found to pass and the last refused, for a faster fix
(each plans the command again: about 1 s for a 4-minute log)."""

MAX_SIGMA_S = 0.25
"""Widest smoothing tried before the motion itself is judged beyond the limits."""


BYTES_PER_STEP = 1200
"""Memory a replay takes at its peak per commanded control period, beyond what labanrec
itself takes (0.15 GB): the plan's smoothing (its grid, spline and limit checks), then the
stream and its torques while every row is logged. Measured by the process's largest
resident size on the 5-minute log: 1160 bytes a step at --rate 1 (its first 99 s), 920 at
--rate 0.41 (the whole, 733 000 steps; 865 of them traced). A replay longer than the
memory it may take (:attr:`ReplayOptions.memory_bytes`) is refused before it plans, with
windows that fit named, instead of being killed by the system part way."""

MOVES_STEPS = 10_000
"""What the moves between phases add to the estimate (each a few seconds at most)."""


def memory_available_bytes() -> int | None:
    """The memory this machine can give a process now without swapping (Linux's
    MemAvailable), or None where it is not known (then nothing is refused for it)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


@dataclass(frozen=True)
class ReplayOptions:
    """How to replay.

    Attributes:
        rate: Playback speed factor (after ``ros2 bag play --rate``): 0.5 plays at half speed.
        start_offset_s: Skip this much of the log's beginning.
        until_s: Stop the log at this time (from its beginning), or None for all.
        loops: Play the log this many times, moving back to its start between loops.
        return_home: Move back to the home pose (or ``from_pose``) at the end.
        from_pose_rad: The configuration the robot starts from (dof,), or None for home.
        start_speed: Share of the limits for the moves to the start and back.
        start_tolerance_rad: Largest joint error allowed when playback begins.
        tracking_tolerance_rad: Largest joint tracking error before a safety stop.
        dry_run: Plan and preflight the whole command, then stop.
        memory_bytes: The most memory the replay may take (about :data:`BYTES_PER_STEP` a
            commanded control period); None: what the machine has available when it plans
            (:func:`memory_available_bytes`).
    """

    rate: float = 1.0
    start_offset_s: float = 0.0
    until_s: float | None = None
    loops: int = 1
    return_home: bool = False
    from_pose_rad: tuple[float, ...] | None = None
    start_speed: float = 0.2
    start_tolerance_rad: float = 0.01
    tracking_tolerance_rad: float = 0.05
    dry_run: bool = False
    memory_bytes: int | None = None

    def __post_init__(self) -> None:
        for name in ("rate", "start_offset_s", "until_s", "start_speed", "start_tolerance_rad",
                     "tracking_tolerance_rad"):  # fmt: skip
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, Real)):
                # "2" from a script had been a bare TypeError
                raise InputError(f"{name} must be a number (got {value!r})")
        if self.memory_bytes is not None and not (
            isinstance(self.memory_bytes, int) and self.memory_bytes > 0
        ):
            raise InputError(f"--max-memory must be > 0 (got {self.memory_bytes} bytes)")
        if not (math.isfinite(self.rate) and 0.05 <= self.rate <= 20.0):
            raise InputError(f"--rate must lie in 0.05..20 (got {self.rate})")
        if not (math.isfinite(self.start_offset_s) and self.start_offset_s >= 0):
            raise InputError(f"--start-offset must be >= 0 s (got {self.start_offset_s})")
        if self.until_s is not None and not math.isfinite(self.until_s):
            raise InputError(f"--until must be a finite time in s (got {self.until_s}; leave "
                             "it out to play to the end)")  # fmt: skip
        if self.until_s is not None and not self.until_s > self.start_offset_s:
            raise InputError(f"--until must be after --start-offset (got {self.until_s})")
        for value, option in ((self.start_tolerance_rad, "--start-tolerance"),
                              (self.tracking_tolerance_rad, "--tracking-tolerance")):  # fmt: skip
            if not (math.isfinite(value) and value > 0):  # NaN passed every comparison
                raise InputError(f"{option} must be a number of rad > 0 (got {value})")
        if not (isinstance(self.loops, int) and self.loops >= 1):
            raise InputError(f"--loop must be a whole number >= 1 (got {self.loops})")
        if not (0.01 <= self.start_speed <= PLAN_SHARE):
            raise InputError(
                f"--start-speed must lie in 0.01..{PLAN_SHARE} (got {self.start_speed})"
            )
        if self.from_pose_rad is not None:
            try:
                q = np.asarray(self.from_pose_rad, dtype=float)
            except (TypeError, ValueError):
                q = np.zeros((0, 0))
            if q.ndim != 1 or len(q) == 0 or not np.all(np.isfinite(q)):
                # () had started from home, unsaid
                raise InputError("--from-pose needs one joint angle in rad per arm joint")
            # a tuple of floats, whatever was given (a NumPy array had failed the replay)
            object.__setattr__(self, "from_pose_rad", tuple(float(v) for v in q))

    def as_dict(self) -> dict[str, object]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["from_pose_rad"] = None if self.from_pose_rad is None else list(self.from_pose_rad)
        return out


# ---------------------------------------------------------------- the playback command


def _window(trajectory: JointTrajectory, options: ReplayOptions) -> tuple[float, float]:
    t = trajectory.time_s
    end = float(t[-1]) if options.until_s is None else min(options.until_s, float(t[-1]))
    if options.start_offset_s >= end:  # to the digits that show it (14.343 past 14.343 s)
        raise InputError(f"--start-offset {options.start_offset_s:g} s is at or past the log's "
                         f"end ({float(t[-1]):.9g} s)", path=trajectory.source)  # fmt: skip
    return options.start_offset_s, end


class TooLongToReplay(InputError):
    """The whole command would need more memory than the replay may take (exit 2).

    Attributes:
        window_s: The longest stretch of the log (seconds) whose replay fits, at the rate.
    """

    def __init__(self, message: str, window_s: float, *, path: str | None = None) -> None:
        self.window_s = window_s
        super().__init__(message, path=path)


class OffTheLog(CheckFailed):
    """The command the log's measured noise needs would pass further from the log than
    its noise allows: the motion is too sharp for a smooth 1 kHz command to follow (a
    jump, or motion so fast it reads as noise) (exit 1).

    Attributes:
        fix: The command that makes it replay (a retiming, checked), or what to look at.
    """

    def __init__(self, command: PlaybackCommand, allowed_rad: FloatArray, names: tuple[str, ...],
                 fix: str, *, path: str | None = None) -> None:  # fmt: skip
        self.fix = fix
        smoothing = command.smoothing
        deviation = np.asarray(smoothing.deviation_rad)
        j = int(np.argmax(deviation - allowed_rad))
        name = names[j] if j < len(names) else f"joint {j + 1}"
        super().__init__(
            f"preflight refused the replay: the command would pass {deviation[j] * 1e3:.1f} "
            f"mrad from the log on {name} (allowed {allowed_rad[j] * 1e3:.1f} mrad: "
            f"{DEVIATION_TOLERANCE_RAD * 1e3:g} mrad and five times its noise, "
            f"{smoothing.noise_rad[j] * 1e3:.3g} mrad RMS): the log moves too sharply for a "
            "smooth 1 kHz command to follow (a jump, or motion so fast it reads as noise), "
            f"and the command would replay another motion; fix: {fix}",
            path=path,
        )


def _check_candidate(trajectory: JointTrajectory, options: ReplayOptions, *, torque: bool
                     ) -> None:  # fmt: skip
    """Check a fix's candidate as the refusal it answers needs: the playback's limits, or
    (``torque``) the whole plan with its torques; no fix of its own is searched.

    Raises:
        PreflightFailed / OffTheLog / TooLongToReplay / InputError: it does not pass.
    """
    if torque:
        plan_replay(trajectory, options, suggest=False)
    else:
        playback_command(trajectory, options, suggest=False)


def _retime_fix(trajectory: JointTrajectory, *, torque: bool = False,
                options: ReplayOptions | None = None) -> str:  # fmt: skip
    """The retiming that makes a log too fast to follow replay, checked to pass: the
    largest ``--speed`` the retimer finds feasible, a little less (``torque``: planned
    whole, its torques checked too)."""
    # lazy: the retimer imports toppra (and SciPy), which the replay does not need
    from labanrec.motion.time_law import InfeasibleRequest, RetimeRequest, retime_trajectory

    unknown = (
        "none found: check the unit of its times (labanrec import --time-unit) and that it "
        "is the arm's log"
    )
    speed = 1.0
    try:
        try:
            retimed = retime_trajectory(trajectory, RetimeRequest(speed=speed))
        except InfeasibleRequest as exc:
            if exc.largest_speed is None:
                return unknown
            speed = math.floor(exc.largest_speed * 0.95 * 1000) / 1000
            if speed <= 0:
                return unknown
            retimed = retime_trajectory(trajectory, RetimeRequest(speed=speed))
        slow = replace(trajectory, time_s=retimed.time_s, q_rad=retimed.q_rad,
                       finger_m=retimed.finger_m, gaps_s=())  # fmt: skip
        # The slowed file replayed whole, with the options that do not cut the log.
        kept = replace(options or ReplayOptions(), rate=1.0, start_offset_s=0.0, until_s=None)
        _check_candidate(slow, kept, torque=torque)
    except (InputError, CheckFailed):
        return unknown
    return (
        f"labanrec retime {shlex.quote(trajectory.source)} --speed {speed:g} -o SLOW.mcap, "
        "then replay SLOW.mcap (checked to pass)"
    )


INTERRUPTED = "interrupted (Ctrl-C or SIGTERM): brought to rest as by a safety stop"
"""The reason of a replay stopped by :func:`request_stop`."""

_stop_requested = threading.Event()
_simulating = threading.Event()


def request_stop() -> bool:
    """Ask the replay being simulated to stop as a safety stop does: at the end of the
    block running, the stop's ramp from the last commanded state, the log written up to
    its end (``labanrec replay`` on Ctrl-C or SIGTERM). False when none is simulating (it
    is planning, or done): the caller interrupts it instead."""
    if not _simulating.is_set():
        return False
    _stop_requested.set()
    return True


def _memory_budget(options: ReplayOptions) -> int | None:
    return options.memory_bytes if options.memory_bytes is not None else memory_available_bytes()


def check_memory(trajectory: JointTrajectory, options: ReplayOptions) -> None:
    """Refuse (:class:`TooLongToReplay`) a replay whose command would not fit in the memory
    it may take, naming windows of the log that do.

    Raises:
        TooLongToReplay: with the windows' length.
    """
    budget = _memory_budget(options)
    if budget is None:
        return
    start, end = _window(trajectory, options)
    play_steps = (end - start) / options.rate / DT_S
    needed = (options.loops * play_steps + MOVES_STEPS) * BYTES_PER_STEP
    if needed <= budget:
        return
    fits_steps = (budget / BYTES_PER_STEP - MOVES_STEPS) / options.loops
    window_s = math.floor(fits_steps * DT_S * options.rate * 10) / 10
    gb = 1e9
    have = (
        f"{budget / gb:.3g} GB available"
        if options.memory_bytes is None
        else f"{budget / gb:.3g} GB allowed (--max-memory)"
    )
    if window_s < 1:
        per_s = (1.0 / options.rate / DT_S * options.loops + MOVES_STEPS) * BYTES_PER_STEP
        raise TooLongToReplay(
            f"not enough memory to replay: {have}, a second of the log needs "
            f"{per_s / gb:.2f} GB at this rate",
            0.0,
            path=trajectory.source,
        )
    first_end = start + window_s

    def windowed(start_s: float, until_s: float | None) -> str:  # the user's other options kept
        return _options_text(replace(options, start_offset_s=start_s, until_s=until_s))

    last = first_end + window_s >= end
    rest = windowed(first_end, None if last else first_end + window_s) + ("" if last else ", ...")
    raise TooLongToReplay(
        f"too long to replay whole in the memory it may take: its command "
        f"({options.loops * play_steps * DT_S:.0f} s at 1 kHz) needs about {needed / gb:.3g} GB, "
        f"{have}; fix: replay it in windows of {window_s:g} s of the log, each fits: "
        f"labanrec replay {shlex.quote(trajectory.source)} {windowed(start, first_end)}, "
        f"then {rest}",
        window_s,
        path=trajectory.source,
    )


def _position_fix(trajectory: JointTrajectory, options: ReplayOptions) -> str:
    """The fix of a log that leaves the position limits: replay its longest stretch inside
    them (checked to make a command inside them), else correct the log (degrees read as
    radians are named)."""
    lim = trajectory.arm.limits
    q, t = trajectory.q_rad, trajectory.time_s
    if looks_like_degrees(q):
        return f"the log's positions look like degrees: {degrees_fix(trajectory.source)}"
    inside = np.all((q >= lim.q_min_rad) & (q <= lim.q_max_rad), axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
    runs = sorted(zip(edges[::2], edges[1::2] - 1, strict=True),
                  key=lambda r: float(t[r[0]] - t[r[1]]))  # fmt: skip
    for first, last in runs[:3]:
        # Log seconds, a margin from each end where the log leaves the limits: the
        # smoothed command must not reach them either.
        start = 0.0 if first == 0 else round(float(t[first]), 1) + 0.3
        end = None if last == len(t) - 1 else round(float(t[last]), 1) - 0.3
        if (float(t[-1]) if end is None else end) - start < 0.5:
            break
        window = replace(options, start_offset_s=start, until_s=end)
        try:
            playback_command(trajectory, window, suggest=False)
        except (PreflightFailed, InputError):
            continue
        options_text = " ".join(
            ([f"--start-offset {start:g}"] if start else [])
            + ([f"--until {end:g}"] if end is not None else [])
        )
        return (
            f"the log itself leaves the position limits; replay a window inside them "
            f"({options_text}, checked to pass) or correct the log"
        )
    return "the log itself leaves the position limits: correct the log"


def playback_command(
    trajectory: JointTrajectory, options: ReplayOptions, *, suggest: bool = True
) -> PlaybackCommand:
    """The log's window as a smooth 1 kHz command within :data:`PLAN_SHARE` of the limits.

    The smoothing widens from the one the measured noise needs while the command deviates
    from the log by at most :data:`DEVIATION_TOLERANCE_RAD`.

    Raises:
        PreflightFailed: the motion itself exceeds the limits at this rate; the fix names
            a slower ``--rate`` that was checked to work.
    """
    check_memory(trajectory, options)
    start, end = _window(trajectory, options)
    log = cleaned(trajectory)
    noise, spacing = measure_noise(log.trajectory)
    sigma = initial_sigma_s(noise, spacing, trajectory.arm.limits)
    names = trajectory.joint_names
    arm = trajectory.arm
    widest: tuple[PlaybackCommand, list[Violation]] | None = None
    first = sigma
    # The width the noise needs may leave a sample's own noise; widened to bring the log
    # within the limits, the command stays within the tolerance of it.
    noisy = noise_deviation_allowed_rad(noise)
    while True:
        command = smooth_window(log, start, end, options.rate, sigma, noise)
        found = limit_violations(command.q_rad, names, PLAN_SHARE, 0.0, arm)
        allowed = noisy if sigma == first else np.full(len(noisy), DEVIATION_TOLERANCE_RAD)
        within = bool(np.all(np.asarray(command.smoothing.deviation_rad) <= allowed))
        if not found and within:
            return command
        if not within and sigma == first:  # what the noise needs is already too far
            fix = _retime_fix(trajectory) if suggest else "a retiming"
            raise OffTheLog(command, noisy, names, fix, path=trajectory.source)
        if not within:
            break  # the motion itself exceeds the limits: widest is the last within it
        widest = (command, found)  # the smoothest command within the tolerance
        if any(v.quantity == "position" for v in found):
            fix = _position_fix(trajectory, options) if suggest else "a window inside them"
            raise PreflightFailed(found, fix, path=trajectory.source)
        wider = sigma * SIGMA_STEP
        if wider > MAX_SIGMA_S:
            break
        sigma = wider
    assert widest is not None
    fix = _rate_fix(trajectory, options, widest[0]) if suggest else "a lower --rate"
    raise PreflightFailed(widest[1], fix, path=trajectory.source)


def _contact_at(trajectory: JointTrajectory, options: ReplayOptions) -> str:
    """What the replay at ``options`` (a rate found to pass the limits) would hit and the
    window that does not, or "" (it had named a --rate "checked to pass" that then
    collided)."""
    try:
        plan = plan_replay(trajectory, options, suggest=False)
        check_collision_free(PlaybackSim(plan.start_pose_rad, plan.finger_m, plan.arm), plan,
                             trajectory, options)  # fmt: skip
    except (PreflightFailed, InputError):  # a PreflightFailed is a CheckFailed: first
        return ""
    except CheckFailed as exc:
        return exc.message
    return ""


def _rate_fix(trajectory: JointTrajectory, options: ReplayOptions, command: PlaybackCommand,
              *, torque: bool = False) -> str:  # fmt: skip
    """``labanrec replay FILE --rate R`` with the fastest R found to pass (or retime);
    ``torque``: the refusal was the torques', so each rate tried is planned whole, its
    torques checked (the playback's limits alone had named rates the torques refused)."""
    shares = limit_shares(command.q_rad, trajectory.arm)
    factor = min(
        1.0,
        PLAN_SHARE / max(shares["velocity"], 1e-9),
        math.sqrt(PLAN_SHARE / max(shares["acceleration"], 1e-9)),
        (PLAN_SHARE / max(shares["jerk"], 1e-9)) ** (1 / 3),
    )

    def fitting(rate: float) -> ReplayOptions | None:
        """The options at ``rate``, cut to the first window that fits in memory where the
        whole does not (None: not even a second of it fits)."""
        slower = replace(options, rate=rate)
        try:
            check_memory(trajectory, slower)
        except TooLongToReplay as exc:
            if exc.window_s < 1:
                return None
            return replace(slower, until_s=_window(trajectory, options)[0] + exc.window_s)
        return slower

    def passes(rate: float) -> bool:
        slower = fitting(rate)
        if slower is None:
            return False
        try:
            _check_candidate(trajectory, slower, torque=torque)
        except (PreflightFailed, OffTheLog, TooLongToReplay):  # the memory may have shrunk
            return False
        return True

    rate = options.rate * factor
    failed = options.rate  # the rate refused
    for _ in range(8):
        rate = math.floor(rate * 0.95 * 100) / 100
        if rate < 0.05:
            break
        if not passes(rate):
            failed = rate
            continue
        # The shares' estimate is a lower bound where noise, not the motion, sets them:
        # a few halvings towards the last rate refused find a faster one that passes.
        for _ in range(RATE_REFINEMENTS):
            mid = math.floor((rate + failed) / 2 * 100) / 100
            if mid <= rate or mid >= failed:
                break
            if passes(mid):
                rate = mid
            else:
                failed = mid
        chosen = fitting(rate) or replace(options, rate=rate)
        contact = _contact_at(trajectory, chosen)
        checked = f"inside the limits; at that rate {contact}" if contact else "checked to pass"
        # The command with the user's other options (the rate was checked with them).
        named = f"labanrec replay {shlex.quote(trajectory.source)} {_options_text(chosen)}"
        if chosen.until_s != options.until_s:  # the first window
            return (
                f"{named} ({checked}; the whole log at that rate needs more memory than the "
                "replay may take: the rest in windows as long)"
            )
        return f"{named} ({checked})"
    # Too fast at any rate: slowed along its path.
    return _retime_fix(trajectory, torque=torque, options=options)


# ---------------------------------------------------------------- the plan


@dataclass(frozen=True)
class ReplayPlan:
    """The whole command, checked.

    Attributes:
        stream: The command stream.
        checked: Its preflight (passed: no violations), with the limit shares it takes.
        ff_nm: Feed-forward torque (N, dof) of the stream.
        gravity_nm: Gravity torque (N, dof) of the stream.
        finger_m: (held,) the held joints' positions (the Panda's finger opening).
        start_pose_rad: (dof,) where the robot starts (and returns).
        arm: The arm.
    """

    stream: CommandStream
    checked: Preflight
    ff_nm: FloatArray
    gravity_nm: FloatArray
    finger_m: FloatArray
    start_pose_rad: FloatArray
    arm: Arm


def plan_replay(
    trajectory: JointTrajectory, options: ReplayOptions, *, suggest: bool = True
) -> ReplayPlan:
    """The playback command, the whole stream around it, and its preflight (``suggest``
    False: a refusal names no searched fix, as when a fix's candidate is checked).

    Raises:
        PreflightFailed: the stream would exceed a limit.
        InputError: unusable options or log.
    """
    planned = _plan_command(trajectory, options, suggest=suggest)
    s = planned.command
    ff, gravity = feed_forward(s.q_rad, s.dq_rad_s, s.ddq_rad_s2, planned.finger_m,
                               trajectory.arm)  # fmt: skip
    return _checked_plan(trajectory, options, planned, ff, gravity, suggest=suggest)


def _in_moves(found: Sequence[Violation], stream: CommandStream) -> bool:
    """Every violation lies in a move between phases (to the start, back to it, home, to
    rest): the playback's --rate does not change those, --start-speed does."""
    for violation in found:
        i = int(round(violation.time_s / DT_S))
        phase = next((p for p in stream.phases if p.first <= i <= p.last), None)
        if phase is None or phase.name.startswith("playback"):
            return False
    return bool(found)


def _quicker_start_speeds(options: ReplayOptions) -> list[float]:
    """The ``--start-speed`` shares a quicker, shorter stop is tried at: the tenths above
    the given one, up to :data:`PLAN_SHARE`."""
    return [k / 10 for k in range(1, 10) if options.start_speed < k / 10 <= PLAN_SHARE]


def _start_speed_fix(trajectory: JointTrajectory, options: ReplayOptions,
                     found: Sequence[Violation]) -> str:  # fmt: skip
    """The same replay with its moves slower (``--start-speed`` halved until it passes,
    each planned whole, torques checked), or, where they pass a position limit (a stop
    after ``--until`` coasting on past it), quicker (``--start-speed`` raised in tenths up
    to :data:`PLAN_SHARE`, a shorter stop); or ""."""
    share = options.start_speed
    if any(v.quantity == "position" for v in found):
        shares = _quicker_start_speeds(options)
        how = "the moves to the start and back, and the stops, quicker and shorter"
    else:
        shares = []
        while (share := math.floor(share * 50) / 100) >= 0.01:
            shares.append(share)
        how = "the moves to the start and back slower"
    for candidate in shares:
        tried = replace(options, start_speed=candidate)
        try:
            plan_replay(trajectory, tried, suggest=False)
        except (PreflightFailed, InputError):
            continue
        return (f"labanrec replay {shlex.quote(trajectory.source)} {_options_text(tried)} "
                f"({how}; checked to pass)").replace("  ", " ")  # fmt: skip
    return ""


def _options_text(options: ReplayOptions) -> str:
    """The command-line options that give ``options`` (those not at their default)."""
    default = ReplayOptions()
    out = []
    for name, flag in (("rate", "--rate"), ("start_offset_s", "--start-offset"),
                       ("until_s", "--until"), ("loops", "--loop"),
                       ("start_speed", "--start-speed"),
                       ("start_tolerance_rad", "--start-tolerance"),
                       ("tracking_tolerance_rad", "--tracking-tolerance")):  # fmt: skip
        value = getattr(options, name)
        if value != getattr(default, name):
            out.append(f"{flag} {value:g}")
    if options.from_pose_rad is not None:
        out.append("--from-pose " + ",".join(f"{v:g}" for v in options.from_pose_rad))
    if options.return_home:
        out.append("--return-home")
    if options.memory_bytes is not None:
        out.append(f"--max-memory {options.memory_bytes / 1e9:g}")
    return " ".join(out)


def _held_still_fix(gravity_nm: FloatArray, arm: Arm) -> str:
    """The fix when the arm's own weight alone needs more torque than the preflight allows
    somewhere on the stream (no --rate or retiming lowers a torque needed at rest), or ""."""
    lim = arm.limits
    over = np.abs(gravity_nm) > TORQUE_SHARE * lim.tau_max_nm
    if not over.any():
        return ""
    i, k = (int(x) for x in np.argwhere(over)[0])
    return (
        f"none by a slower replay: holding the arm still there needs {gravity_nm[i, k]:+.2f} Nm "
        f"on {arm.joint_names[k]} (its weight, at t = {i * DT_S:.3f} s); check the arm's "
        "model (its masses, its held joints) or give its torque limits (--limits)"
    )


@dataclass(frozen=True)
class _PlannedCommand:
    """The whole command stream of a replay before its torques and its preflight.

    Attributes:
        command: The stream (move to start, playback, loops, return).
        playback: The log's window as a command (the stream's playback, before the moves).
        finger_m: (held,) the held joints' positions.
        start_pose_rad: (dof,) where the robot starts (and returns).
    """

    command: CommandStream
    playback: PlaybackCommand
    finger_m: FloatArray
    start_pose_rad: FloatArray


def _plan_command(
    trajectory: JointTrajectory, options: ReplayOptions, *, suggest: bool = True
) -> _PlannedCommand:
    """The first half of :func:`plan_replay`: the start pose, the playback command and the
    stream around it.

    Raises:
        PreflightFailed: the log's motion exceeds the limits (the fix named).
        InputError: unusable options or log.
    """
    arm = trajectory.arm
    given = options.from_pose_rad
    start_pose = np.asarray(arm.home_q_rad if given is None else given, dtype=np.float64)
    if start_pose.shape != (arm.dof,):
        raise InputError(f"--from-pose needs {arm.dof} joint angles (rad) for {arm.name}, "
                         f"got {start_pose.size}")  # fmt: skip
    if not check_within_position_limits(start_pose[None, :], limits=arm.limits):
        lim = arm.limits
        j = int(np.argmax(np.maximum(lim.q_min_rad - start_pose, start_pose - lim.q_max_rad)))
        raise InputError(f"--from-pose is outside the position limits of {arm.name}: "
                         f"{arm.joint_names[j]} at {start_pose[j]:g} rad, its range "
                         f"{lim.q_min_rad[j]:g}..{lim.q_max_rad[j]:g}")  # fmt: skip
    lim = arm.limits
    room = np.minimum(start_pose - lim.q_min_rad, lim.q_max_rad - start_pose)
    if options.from_pose_rad is not None and np.min(room) < START_POSE_ROOM_RAD - LIMIT_EPS:
        j = int(np.argmin(room))
        raise InputError(
            f"--from-pose puts {arm.joint_names[j]} {room[j]:.4f} rad from its limit; a start "
            f"pose needs {START_POSE_ROOM_RAD:g} rad of room (the arm stopping there "
            "overshoots the command by its tracking error, past the limit)"
        )
    playback = playback_command(trajectory, options, suggest=suggest)
    stream = plan_stream(playback, start_pose, loops=options.loops,
                         return_home=options.return_home, share=options.start_speed,
                         arm=arm)  # fmt: skip
    held = np.array([value for _, value in arm.held_joints], dtype=np.float64)
    finger = (
        np.median(trajectory.finger_m, axis=0)
        if trajectory.finger_m.shape[1] == len(held)
        else held
    )
    return _PlannedCommand(stream, playback, finger, start_pose)


def _checked_plan(
    trajectory: JointTrajectory,
    options: ReplayOptions,
    planned: _PlannedCommand,
    ff_nm: FloatArray,
    gravity_nm: FloatArray,
    *,
    refused: Callable[[], None] | None = None,
    suggest: bool = True,
) -> ReplayPlan:
    """The second half of :func:`plan_replay`: the stream with its torques, preflighted
    (``refused`` is called on a refusal before the fix is searched for; ``suggest`` False:
    none is, as when a fix's own candidate is checked).

    Raises:
        PreflightFailed: the stream would exceed a limit (the fix named).
    """
    arm = trajectory.arm
    checked = preflight(planned.command, ff_nm, gravity_nm, trajectory.joint_names, arm)
    found = list(checked.violations)
    if found:
        if refused is not None:
            refused()
        torque = any(v.quantity == "torque" for v in found)
        if not suggest:
            fix = "a lower --rate"
        elif torque and (held := _held_still_fix(gravity_nm, arm)):
            fix = held
        elif _in_moves(found, planned.command) and (
            slower := _start_speed_fix(trajectory, options, found)
        ):
            fix = slower
        elif torque or any(v.quantity in ("jerk", "acceleration", "velocity") for v in found):
            fix = _rate_fix(trajectory, options, planned.playback, torque=torque)
        else:
            fix = "replay a window inside the position limits (--start-offset, --until)"
        raise PreflightFailed(found, fix, path=trajectory.source)
    return ReplayPlan(planned.command, checked, ff_nm, gravity_nm, planned.finger_m,
                      planned.start_pose_rad, arm)  # fmt: skip


COLLISION_CHECK_STEPS = 10
"""The preflight's contact check looks at every this many commanded samples (10 ms); the
playback's at the log's own samples when they are further apart (a contact between the
looked-at samples stops the run: the run checks every step)."""


def check_collision_free(
    sim: PlaybackSim, plan: ReplayPlan, trajectory: JointTrajectory, options: ReplayOptions
) -> None:
    """Refuse (CheckFailed) a command that would put the arm in contact: a move between
    phases, a stop's ramp, or the playback itself (the log's own motion: the message
    gives the log time and names the windows without it, see :func:`_window_fix`).

    A real arm's controller refuses such a command too (the Panda's self-collision
    avoidance reflex); in the simulation the run would make a safety stop there.

    Raises:
        CheckFailed: the stream makes contact.
        InputError: the ``--from-pose`` itself is in contact (before anything moves).
    """
    if options.from_pose_rad is not None:
        hit = scene.first_contact(sim.model, sim.data, sim.ids, plan.start_pose_rad[None, :],
                                  plan.finger_m)  # fmt: skip
        sim.reset(plan.start_pose_rad)
        if hit is not None:
            raise InputError(f"--from-pose puts the arm in contact ({hit[1]}): give a pose "
                             "out of contact", path=trajectory.source)  # fmt: skip
    found = _first_contact(sim, plan, trajectory, options)
    if found is None:
        return
    where, log_s = found
    if log_s is None:  # a move or a stop: a quicker, shorter one may keep clear
        free = _first_free(sim, trajectory, [replace(options, start_speed=s)
                                             for s in _quicker_start_speeds(options)])  # fmt: skip
        if free is None:
            raise CheckFailed(where, path=trajectory.source)
        raise CheckFailed(f"{where}: fix: labanrec replay {shlex.quote(trajectory.source)} "
                          f"{_options_text(free)} (the moves and stops quicker and shorter; "
                          "checked to make no contact)", path=trajectory.source)  # fmt: skip
    fix = _window_fix(sim, plan, trajectory, options, log_s)
    raise CheckFailed(f"{where}: {fix}", path=trajectory.source)


def _first_contact(
    sim: PlaybackSim, plan: ReplayPlan, trajectory: JointTrajectory, options: ReplayOptions
) -> tuple[str, float | None] | None:
    """The first contact the stream would make, as (what and when, its log time when in
    the playback), or None."""
    model, data, ids = sim.model, sim.data, sim.ids
    stream = plan.stream
    spacing_s = float(np.median(np.diff(trajectory.time_s))) if len(trajectory.time_s) > 1 else 0
    every = max(COLLISION_CHECK_STEPS, int(spacing_s / options.rate / DT_S))
    try:
        hit = scene.first_contact(model, data, ids, stream.playback.q_rad, plan.finger_m, every)
        if hit is not None:
            log_s = _window(trajectory, options)[0] + hit[0] * DT_S * options.rate
            return f"the log's motion would collide at {log_s:.2f} s of the log ({hit[1]})", log_s
        for phase in stream.phases:
            if phase.name.startswith("playback"):
                continue
            q = stream.q_rad[phase.first : phase.last + 1]
            hit = scene.first_contact(model, data, ids, q, plan.finger_m, COLLISION_CHECK_STEPS)
            if hit is not None:
                return (f"the {phase.name.replace('_', ' ')} would collide at "
                        f"{hit[0] * DT_S:.2f} s into it ({hit[1]})"), None  # fmt: skip
        return None
    finally:
        sim.reset(plan.start_pose_rad)


WINDOW_FIX_STEP_S = 0.25
"""How far back each ``--until`` tried for a fix lies (:func:`check_collision_free`)."""

WINDOW_FIX_TRIES = 40
"""How many ``--until`` are tried (10 s back from the contact) before the fix is left
to the user."""


def _window_fix(
    sim: PlaybackSim,
    plan: ReplayPlan,
    trajectory: JointTrajectory,
    options: ReplayOptions,
    contact_s: float,
) -> str:
    """The windows without the contact at log time ``contact_s`` to name as the fix: the
    latest ``--until`` before it, and the earliest ``--start-offset`` from where the log
    goes on without one (after its last contact in the window ends), each checked to
    plan, pass the preflight and make no contact, its moves and stops included."""
    before = [round(contact_s - 0.1 - k * WINDOW_FIX_STEP_S, 2) for k in range(WINDOW_FIX_TRIES)]
    until = _first_free(sim, trajectory, [replace(options, until_s=u) for u in before
                                          if u > options.start_offset_s + 0.1])  # fmt: skip
    fixes = [] if until is None else [f"ends before it (--until {until.until_s:g})"]
    end_s = _free_from_s(sim, plan, trajectory, options, contact_s)
    if end_s is not None:
        after = [round(end_s + 0.1 + k * WINDOW_FIX_STEP_S, 2) for k in range(WINDOW_FIX_TRIES)]
        last = trajectory.time_s[-1] if options.until_s is None else options.until_s
        start = _first_free(sim, trajectory, [replace(options, start_offset_s=a) for a in after
                                              if a < last - 0.1])  # fmt: skip
        if start is not None:
            fixes.append(f"starts where the log makes no more contact (--start-offset "
                         f"{start.start_offset_s:g})")  # fmt: skip
    if not fixes:
        return "replay a window without it (--start-offset, --until)"
    return "replay a window that " + " or ".join(fixes)


def _first_free(
    sim: PlaybackSim, trajectory: JointTrajectory, tries: list[ReplayOptions]
) -> ReplayOptions | None:
    """The first of ``tries`` whose whole replay plans, passes the preflight and makes no
    contact, or None."""
    for tried in tries:
        try:
            plan = plan_replay(trajectory, tried)
        except (CheckFailed, InputError):
            continue
        if _first_contact(sim, plan, trajectory, tried) is None:
            return tried
    return None


def _free_from_s(
    sim: PlaybackSim,
    plan: ReplayPlan,
    trajectory: JointTrajectory,
    options: ReplayOptions,
    contact_s: float,
) -> float | None:
    """The log time from which the log's own samples make no contact to the window's end,
    after the contact found at ``contact_s`` (the log's samples from 0.1 s before it: the
    command is the smoothed log): the sample after the last one in contact. None when
    the log's samples show no contact there or the last one is in contact.

    A window that starts earlier holds the log's later contact, so it is not tried (a
    take that touched itself again and again had 40 windows planned, 16 s, to find none).
    """
    t = trajectory.time_s
    last = t[-1] if options.until_s is None else options.until_s
    rows = np.flatnonzero((t >= contact_s - 0.1) & (t <= last))
    if not len(rows):
        return None
    try:  # the last sample in contact: the first one of the samples taken backwards
        hit = scene.first_contact(sim.model, sim.data, sim.ids, trajectory.q_rad[rows[::-1]],
                                  plan.finger_m)  # fmt: skip
    finally:
        sim.reset(plan.start_pose_rad)
    if hit is None or hit[0] == 0:
        return None
    return float(t[rows[-1 - hit[0]] + 1])


# ---------------------------------------------------------------- the result


@dataclass(frozen=True)
class Phase:
    """A labelled time range of the replay (seconds from its start)."""

    name: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class ReplayResult:
    """What a replay did.

    Attributes:
        completed: True when every phase ran to its end.
        reason: Why it stopped early ("" when completed).
        phases: The phases that ran.
        time_s: (N,) control periods, from 0.
        q_rad, dq_rad_s, effort_nm: Measured (N, joints) at ``time_s``, the arm's joints then
            its held ones; the effort is the joint torque applied from that instant
            (spring, damper, feed-forward, gravity).
        q_cmd_rad, dq_cmd_rad_s, tau_cmd_nm: Commanded (N, dof) at ``time_s``; the torque is
            the commanded total (spring, damper and feed-forward, gravity included).
        tracking: Tracking error over playback, aligned: rms/max per joint (rad), end
            effector (mm).
        command: The command's smoothing (noise, deviation from the log) and limit shares.
        wall_s: Wall-clock time of the simulation (from its start, while the plan is checked
            beside it, to its end).
        dry_run: True when only the plan and the preflight ran.
    """

    completed: bool
    reason: str
    phases: tuple[Phase, ...]
    time_s: FloatArray
    q_rad: FloatArray
    dq_rad_s: FloatArray
    effort_nm: FloatArray
    q_cmd_rad: FloatArray
    dq_cmd_rad_s: FloatArray
    tau_cmd_nm: FloatArray
    tracking: dict[str, Any] = field(default_factory=dict)
    command: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    dry_run: bool = False

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1]) if len(self.time_s) else 0.0

    @property
    def real_time_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else float("inf")


def tracking_error(
    q_rad: FloatArray, q_cmd_rad: FloatArray, mask: npt.NDArray[np.bool_], arm: Arm | None = None
) -> dict[str, Any]:
    """RMS and maximum tracking error per joint (rad) and at the end effector (mm), between
    the measured and the commanded state of the same instants (of ``arm``, the default
    arm when None), over the rows of ``mask`` (the playback). The joints' at every row;
    the end effector's RMS at about 2000 instants spread evenly (its forward kinematics
    at every row would cost a long replay a second), its maximum over those and the
    :data:`EE_WORST_ROWS` rows of the largest joint errors."""
    rows = np.flatnonzero(mask)
    if not len(rows):
        return {}
    dof = q_cmd_rad.shape[1]
    error = q_rad[rows, :dof] - q_cmd_rad[rows]
    kin = kinematics(arm)
    spread = rows[:: max(len(rows) // 2000, 1)]
    largest = np.max(np.abs(error), axis=1)
    k = min(EE_WORST_ROWS, len(rows))
    worst = rows[np.argpartition(largest, len(rows) - k)[len(rows) - k :]]  # no full sort
    picked = np.concatenate([spread, worst])
    ee_m = kin.ee_positions(q_rad[picked, :dof]) - kin.ee_positions(q_cmd_rad[picked])
    ee_error_mm = np.linalg.norm(ee_m, axis=1) * 1000.0
    return {
        "rms_rad": np.sqrt(np.mean(error**2, axis=0)).tolist(),
        "max_rad": np.max(np.abs(error), axis=0).tolist(),
        "ee_rms_mm": float(np.sqrt(np.mean(ee_error_mm[: len(spread)] ** 2))),
        "ee_max_mm": float(np.max(ee_error_mm)),
    }


EE_WORST_ROWS = 500
"""Rows of the largest joint tracking errors at which the end effector's is looked at too
(:func:`tracking_error`)."""


# ---------------------------------------------------------------- simulation

Chunk = Callable[[FloatArray, FloatArray, FloatArray], None]


@dataclass(frozen=True)
class LoggedRows:
    """Consecutive rows of a replay's log, as :class:`ReplayResult` holds them.

    Attributes:
        first_step: The control period of the first row (its time: ``first_step * DT_S``).
        q_rad, dq_rad_s, effort_nm: Measured (k, joints), the arm's then its held ones.
        q_cmd_rad, dq_cmd_rad_s, tau_cmd_nm: Commanded (k, dof).
    """

    first_step: int
    q_rad: FloatArray
    dq_rad_s: FloatArray
    effort_nm: FloatArray
    q_cmd_rad: FloatArray
    dq_cmd_rad_s: FloatArray
    tau_cmd_nm: FloatArray

    @property
    def time_s(self) -> FloatArray:
        return np.asarray((self.first_step + np.arange(len(self.q_rad))) * DT_S)


RowSink = Callable[[LoggedRows], None]

ControlRows = Callable[[int, int], FloatArray]
"""The native loop's control rows [a, b) of a command, (b - a, nu + nv), made as a block
needs them (:meth:`PlaybackSim._control_rows`)."""

NativeBlock = tuple[int, FloatArray, FloatArray, FloatArray]
"""A block of the native loop: its first step, the states after each of its steps, their
sensor data and the control rows it applied."""


def _add_playback_sensors(spec: mujoco.MjSpec, arm: Arm) -> None:
    """Sensors the native loop records each step: the contacts found (any pair, one
    value: at least one), then the actuator torque at each of the arm's and held joints."""
    contact = spec.add_sensor()
    contact.name = "labanrec_contacts"
    contact.type = mujoco.mjtSensor.mjSENS_CONTACT
    contact.intprm = [1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND), 1, 1]
    scene.add_joint_torque_sensors(spec, [*arm.joint_names, *arm.held_joint_names])


class _NativeLoop:
    """The native loop of a stream on a worker thread, ahead of its checks.

    ``mujoco.rollout`` releases the GIL, so the worker simulates the next block while the
    caller's thread checks and logs the last. Nothing is used that was not preflighted:
    the checks begin once the whole command has passed, and this only simulates it, at
    most :data:`AHEAD_STEPS` control periods ahead of them. A block simulated ahead of a
    stop is discarded, and the caller rewinds to the state before the stop, so the result
    is that of a loop that checks before each step, bit for bit (how the stream is cut
    into blocks changes nothing).

    The control may be supplied as it is made (:meth:`supply`: the rows up to where it is
    ready; the worker waits for the rest), so the simulation overlaps the making of the
    feed-forward and the preflight (:class:`SimulationAhead`). Blocks are
    :data:`BLOCK_STEPS` long and end at each of ``breaks`` (the stream's phases), so a
    phase is consumed as blocks of its own (:meth:`blocks`).

    :meth:`blocks` yields (first step b, states (k, nstate) after each of steps
    b..b+k-1, sensor data (k, nsensordata), control rows (k, nu + nv)); leaving the
    ``with`` block stops the worker.
    """

    def __init__(self, native: rollout.Rollout, model: mujoco.MjModel, data: mujoco.MjData,
                 steps: int, control: ControlRows, state0: FloatArray, *,
                 breaks: Sequence[int] = (), ready: int | None = None) -> None:  # fmt: skip
        self._native, self._model, self._data = native, model, data
        self._control, self._state0 = control, state0
        n = steps
        self._edges = sorted({0, n, *(int(x) for x in breaks if 0 < x < n)})
        # Under self._moved: the control rows made [0, ready), the steps checked
        # [0, taken) and whether the worker is to stop.
        self._moved = threading.Condition()
        self._ready = n if ready is None else ready
        self._taken = 0
        self._halt = False
        self._out: queue.SimpleQueue[NativeBlock | BaseException | None]
        self._out = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._simulate, name="labanrec-native-loop",
                                        daemon=True)  # fmt: skip
        self._started = self._closed = False

    def supply(self, stop: int) -> None:
        """The control rows up to ``stop`` are made: the worker may simulate them."""
        with self._moved:
            self._ready = max(self._ready, stop)
            self._moved.notify_all()

    def _next(self, b: int, hi: int) -> int:
        """The length of the block from step ``b`` (its segment ending at ``hi``), once it
        may be simulated; 0: stopped meanwhile."""
        with self._moved:
            k = max(1, min(hi - b, BLOCK_STEPS, AHEAD_STEPS))
            while not self._halt and (self._ready < b + k or b + k > self._taken + AHEAD_STEPS):
                self._moved.wait()
            if self._halt:
                return 0
            return k

    def _simulate(self) -> None:
        model, control, state = self._model, self._control, self._state0
        nstate = len(state)
        try:
            for lo, hi in itertools.pairwise(self._edges):
                b = lo
                while b < hi:
                    k = self._next(b, hi)
                    if not k:
                        return
                    rows = control(b, b + k)
                    states = np.empty((1, k, nstate))
                    sensors = np.empty((1, k, model.nsensordata))
                    self._native.rollout([model], [self._data], state[None, :], rows[None],
                                         control_spec=CONTROL_SPEC, skip_checks=True, nstep=k,
                                         state=states, sensordata=sensors)  # fmt: skip
                    state = states[0, k - 1]
                    self._out.put((b, states[0], sensors[0], rows))
                    b += k
            self._out.put(None)
        except BaseException as exc:  # handed to the caller's thread
            self._out.put(exc)

    def blocks(self, first: int, stop: int) -> Iterator[NativeBlock]:
        """The blocks of steps [first, stop), in order (the next ones the loop has)."""
        if stop <= first:
            return
        expected = first
        while (item := self._out.get()) is not None:
            if isinstance(item, BaseException):
                raise item
            assert item[0] == expected, "the native loop's blocks are consumed in order"
            yield item
            expected = item[0] + len(item[1])
            with self._moved:
                self._taken = expected
                self._moved.notify_all()
            if expected >= stop:
                return

    def start(self) -> None:
        if not self._started:
            self._started = True
            self._thread.start()

    def close(self) -> None:
        """Stop the worker (whatever it simulated past what was consumed is dropped)."""
        if self._started and not self._closed:
            self._closed = True
            with self._moved:
                self._halt = True
                self._moved.notify_all()
            self._thread.join()

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class SimulationAhead(_NativeLoop):
    """A command stream simulated ahead of its plan's checks (:meth:`PlaybackSim.ahead`).

    The native loop starts from the arm's state when this is made and simulates the
    stream as far as its control rows are made (:meth:`supply_feed_forward`, as the
    feed-forward is computed), while the caller's thread finishes the plan: the
    feed-forward, the preflight, the contact check. Nothing it simulates is checked,
    logged, shown or handed out before :func:`run_plan` takes it, which happens only once
    the plan has passed; a refusal leaves the ``with`` block, which stops it and drops
    what it simulated. On a real arm nothing would move before the preflight passed;
    here nothing that was simulated is kept before it did, and the result is the one a
    run begun after the checks gives, bit for bit (tests/test_replay_limits.py).

    Attributes:
        ff_nm: The stream's feed-forward (N, dof), filled as it is supplied.
        state0: The arm's state the simulation began from.
    """

    def __init__(self, native: rollout.Rollout, model: mujoco.MjModel, data: mujoco.MjData,
                 steps: int, control: ControlRows, state0: FloatArray, ff_nm: FloatArray, *,
                 breaks: Sequence[int], supplied: bool) -> None:  # fmt: skip
        super().__init__(native, model, data, steps, control, state0, breaks=breaks,
                         ready=None if supplied else 0)  # fmt: skip
        self.ff_nm, self.state0 = ff_nm, state0

    def supply_feed_forward(self, first: int, ff_nm: FloatArray) -> None:
        """The feed-forward of samples [first, first + len(ff_nm)): the worker may
        simulate them."""
        stop = first + len(ff_nm)
        self.ff_nm[first:stop] = ff_nm
        self.supply(stop)


class _RowLog:
    """Every row a :class:`PlaybackSim` logs, in arrays grown as the run needs (reserved for
    the whole stream before it runs): the result and the blocks handed out are views of
    them, so a replay holds each row once (before, the blocks and their concatenation
    held it twice: a one-hour replay peaked at 5.4 GB)."""

    def __init__(self, width: int, dof: int) -> None:
        self.width, self.dof = width, dof
        self.q_rad = np.empty((0, width))
        self.dq_rad_s = np.empty((0, width))
        self.effort_nm = np.empty((0, width))
        self.q_cmd_rad = np.empty((0, dof))
        self.dq_cmd_rad_s = np.empty((0, dof))

    def reserve(self, rows: int, *, exact: bool = False) -> None:
        """Room for ``rows`` rows from row 0 (grown by a quarter at least unless ``exact``,
        so runs called one after another copy the rows a bounded number of times)."""
        have = len(self.q_rad)
        if rows <= have:
            return
        size = rows if exact else max(rows, have + have // 4)
        for name in ("q_rad", "dq_rad_s", "effort_nm", "q_cmd_rad", "dq_cmd_rad_s"):
            old = getattr(self, name)
            new = np.empty((size, old.shape[1]))
            new[:have] = old
            setattr(self, name, new)

    def rows(self, first: int, stop: int) -> LoggedRows:
        """Rows ``[first, stop)`` (views)."""
        effort = self.effort_nm[first:stop]
        return LoggedRows(first, self.q_rad[first:stop], self.dq_rad_s[first:stop], effort,
                          self.q_cmd_rad[first:stop], self.dq_cmd_rad_s[first:stop],
                          effort[:, : self.dof])  # fmt: skip


class PlaybackSim:
    """The arm in MuJoCo under the playback impedance, logging every control period.

    The impedance is MuJoCo's own: each arm joint's actuator applies ``ctrl - kp q`` (an
    affine bias), ``ctrl`` carrying ``kp q_cmd + kd dq_cmd`` plus the feed-forward, and the
    damper ``- kd dq`` is added to the joint's own damping (passive, integrated implicitly;
    the URDF's, which the feed-forward compensates), so spring, damper and feed-forward are
    one joint torque that needs no Python per step: the 1 kHz loop runs natively
    (:func:`mujoco.rollout.rollout`, :data:`BLOCK_STEPS` control periods a call, on a worker
    thread up to :data:`AHEAD_STEPS` control periods ahead: :class:`_NativeLoop`). The checks of
    each step (torque, contact, tracking, velocity) are made on each block's states
    afterwards; a stop before step ``i`` rewinds the arm to the state it had there, so the
    result is the one a check before every step gives. Each row logs the measured state at
    the step's start and the command applied from it (the same instant); ``on_rows`` gets
    each block's rows once its checks have passed (a log written as the replay runs).
    """

    def __init__(self, q0: FloatArray, finger_m: FloatArray, arm: Arm | None = None,
                 on_rows: RowSink | None = None):  # fmt: skip
        self.arm = kinematics(arm).arm
        self.on_rows = on_rows
        # The arm and what it can hit, alone: no teaching hand (its spring tendon, with no
        # force in a replay, cost a sixteenth of each step) and none of the markers (lines,
        # waypoints), which collide with nothing.
        spec = scene.build_spec([], arm=self.arm, lines=[], teaching_hand=False)
        _add_playback_sensors(spec, self.arm)
        self.model = model = spec.compile()
        self.ids = ids = scene.scene_ids(model, self.arm)
        self.dof = dof = self.arm.dof
        # The arm's joints, then the held ones, are consecutive in qpos, qvel and the
        # actuators: the loop works on slices of them.
        joints = list(ids.arm_qpos) + list(ids.finger_qpos)
        first = joints[0]
        dofs = [int(model.jnt_dofadr[model.dof_jntid[a]]) for a in joints] if joints else []
        actuators = list(ids.arm_actuators)
        if (joints != list(range(first, first + len(joints))) or dofs != joints
                or actuators != list(range(actuators[0], actuators[0] + dof))):  # fmt: skip
            raise InputError(f"the MuJoCo scene of {self.arm.name} does not keep its joints "
                             "in chain order; labanrec cannot replay it")  # fmt: skip
        self._joints = slice(first, first + len(joints))
        self.arm_joints = slice(first, first + dof)
        self._ctrl = slice(actuators[0], actuators[0] + dof)
        self.width = len(joints)
        self.data = mujoco.MjData(model)
        self._probe = mujoco.MjData(model)  # where a step's contacts are looked into
        arm_dofs = [int(model.dof_jntid[a]) for a in ids.arm_qpos]
        fingers = [int(model.dof_jntid[a]) for a in ids.finger_qpos]
        model.jnt_stiffness[fingers] = FINGER_STIFFNESS_N_M
        model.dof_damping[list(ids.finger_qpos)] = FINGER_DAMPING_NS_M
        model.qpos_spring[list(ids.finger_qpos)] = finger_m
        # Each held joint is held by its own spring, so a coupling between held joints (the
        # Panda's fingers, one a mimic of the other) is redundant here: off, it costs the
        # physics nothing (about a sixth of a step's time on the Panda; the fingers then agree to
        # 0.06 mm instead of 0.04 mm).
        held = {int(model.dof_jntid[a]) for a in ids.finger_qpos}
        for e in range(model.neq):
            if (model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
                    and {int(model.eq_obj1id[e]), int(model.eq_obj2id[e])} <= held):  # fmt: skip
                model.eq_active0[e] = 0
                self.data.eq_active[e] = 0
        # The native loop's own: the caller's thread sets self.data between phases (and
        # looks into contacts on it) while the worker simulates the next one.
        self._native_data = mujoco.MjData(model)
        lim = self.arm.limits
        kp, kd = impedance_gains(self.arm)
        arm_act = list(ids.arm_actuators)
        model.actuator_biastype[arm_act] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_biasprm[arm_act, :3] = np.stack([np.zeros(dof), -kp, np.zeros(dof)], axis=1)
        # The damper: passive, integrated implicitly, on top of the joint's own (the URDF's
        # viscous damping, part of the arm's physics as in a recording).
        model.dof_damping[list(ids.arm_qpos)] += kd
        model.actuator_ctrllimited[arm_act] = 0  # ctrl carries kp q_cmd: no control range
        # Spring + damper + feed-forward + gravity is held within the torque limits by the
        # checks; the actuators' own range is only a backstop, with room for what the
        # passive damper takes back (kd dq) and for gravity (the joints' range adds it again).
        room = 2.0 * lim.tau_max_nm + kd * lim.dq_max_rad_s
        model.actuator_forcerange[arm_act] = np.stack([-room, room], axis=1)
        room_joint = room + lim.tau_max_nm
        model.jnt_actfrcrange[arm_dofs] = np.stack([-room_joint, room_joint], axis=1)
        self.finger_m = finger_m
        self.kd = kd
        self.kp = kp
        self._state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._rollout = rollout.Rollout(nthread=0)  # on this thread: one arm, in order
        self._nstate = mujoco.mj_stateSize(model, self._state_spec)
        # The state vector: time, qpos, qvel, ... (mjSTATE_FULLPHYSICS's order).
        self._qpos = slice(1 + first, 1 + first + self.width)
        self._qvel = slice(1 + model.nq + first, 1 + model.nq + first + self.width)
        self._log_rows = _RowLog(self.width, dof)
        self.steps = 0
        self.reset(q0)

    def reserve(self, steps: int) -> None:
        """Room in the log for ``steps`` more control periods (a whole stream, before it
        runs: then it is logged without a copy)."""
        self._log_rows.reserve(self.steps + steps, exact=True)

    def reset(self, q0: FloatArray) -> None:
        """The arm at rest in ``q0``."""
        finger = float(self.finger_m[0]) if len(self.finger_m) else 0.0
        scene.set_arm_configuration(self.model, self.data, self.ids, q0, finger)

    def _state(self) -> FloatArray:
        state = np.empty(self._nstate)
        mujoco.mj_getState(self.model, self.data, state, self._state_spec)
        return state

    def _set_state(self, state: FloatArray) -> None:
        mujoco.mj_setState(self.model, self.data, state, self._state_spec)
        mujoco.mj_forward(self.model, self.data)

    def _control_rows(self, q_cmd: FloatArray, dq_cmd: FloatArray, ff_nm: FloatArray
                      ) -> ControlRows:  # fmt: skip
        """The native loop's control rows [a, b) (b - a, nu + nv) of commanded states, made
        as each block needs them: the actuators' ``kp q_cmd + kd dq_cmd + ff``, then the
        joint torques applied from outside now (held through the run: a push)."""
        model, kp, kd, ctrl = self.model, self.kp, self.kd, self._ctrl
        held = self.data.qfrc_applied.copy()

        def rows(a: int, b: int) -> FloatArray:
            control = np.zeros((b - a, model.nu + model.nv))
            control[:, ctrl] = kp * q_cmd[a:b] + kd * dq_cmd[a:b] + ff_nm[a:b]
            control[:, model.nu :] = held
            return control

        return rows

    def ahead(self, stream: CommandStream, ff_nm: FloatArray | None = None) -> SimulationAhead:
        """The whole ``stream`` simulated from the arm's state now, on the native loop's
        worker, while its feed-forward is made (``ff_nm`` None: supplied part by part,
        :meth:`SimulationAhead.supply_feed_forward`) and the plan is checked;
        :func:`run_plan` checks, logs and hands out its blocks, phase by phase, once the
        plan has passed."""
        n = len(stream.q_rad)
        ff = np.empty((n, self.dof)) if ff_nm is None else ff_nm
        state0 = self._state()
        control = self._control_rows(stream.q_rad, stream.dq_rad_s, ff)
        return SimulationAhead(self._rollout, self.model, self._native_data, n, control, state0,
                               ff, breaks=[p.first for p in stream.phases],
                               supplied=ff_nm is not None)  # fmt: skip

    def restore(self, state: FloatArray) -> None:
        """The arm back in a state taken before (MuJoCo's full physics state)."""
        self._set_state(state.copy())

    def run(
        self,
        q_cmd: FloatArray,
        dq_cmd: FloatArray,
        ff_nm: FloatArray,
        gravity_nm: FloatArray,
        tolerance_rad: float | None,
        progress: Callable[[int], None] | None = None,
        on_chunk: Chunk | None = None,
    ) -> tuple[int, str]:
        """Track a command; returns (steps run, "" or the reason for a safety stop).

        With ``tolerance_rad`` None nothing is monitored (the ramp of a safety stop).
        ``on_chunk`` gets (time s, measured q (k, joints), commanded q (k, dof)) after every
        block (a live viewer: ``labanrec replay --rerun``).
        """
        control = self._control_rows(q_cmd, dq_cmd, ff_nm)
        with _NativeLoop(self._rollout, self.model, self._native_data, len(q_cmd), control,
                         self._state()) as loop:  # fmt: skip
            return self.track(loop, 0, q_cmd, dq_cmd, gravity_nm, tolerance_rad, progress,
                              on_chunk)  # fmt: skip

    def track(
        self,
        loop: _NativeLoop,
        first: int,
        q_cmd: FloatArray,
        dq_cmd: FloatArray,
        gravity_nm: FloatArray,
        tolerance_rad: float | None,
        progress: Callable[[int], None] | None = None,
        on_chunk: Chunk | None = None,
    ) -> tuple[int, str]:
        """:meth:`run` on steps [first, first + len(q_cmd)) of ``loop`` (a
        :class:`SimulationAhead`'s phase), from the arm's state now (the loop's before step
        ``first``)."""
        n = len(q_cmd)
        state = self._state()
        # The measured rows go straight into the log (rows past a stop are written over by
        # what runs next, never handed out).
        log, s0 = self._log_rows, self.steps
        log.reserve(s0 + n)
        q, dq = log.q_rad[s0 : s0 + n], log.dq_rad_s[s0 : s0 + n]
        reason, done = "", n
        for at, states, sensors, control in loop.blocks(first, first + n):
            b, k = at - first, len(states)
            before = np.vstack([state[None, :], states[: k - 1]])  # the state before each
            q[b : b + k], dq[b : b + k] = before[:, self._qpos], before[:, self._qvel]
            stop = -1
            if tolerance_rad is not None:
                # The joint torque before step i: control - kp q - kd dq + gravity
                # (spring, damper, feed-forward, gravity).
                total = control[:, self._ctrl] + gravity_nm[b : b + k]
                stop, reason = self._first_stop(b, k, q, dq, total, q_cmd, sensors[:, 0],
                                                tolerance_rad)  # fmt: skip
            if stop >= 0:
                done = stop
                state = before[stop - b]
            else:
                state = states[k - 1]
            end = min(b + k, done)
            if end > b:
                self._log(s0 + b, sensors[: end - b, 1 : 1 + self.width], q_cmd[b:end],
                          dq_cmd[b:end])  # fmt: skip
            if progress is not None:
                progress(self.steps + b)
            if on_chunk is not None and end > b:
                on_chunk((self.steps + np.arange(b, end)) * DT_S, q[b:end], q_cmd[b:end])
            if stop >= 0:
                break
            if tolerance_rad is not None and _stop_requested.is_set():  # not the ramp's
                done, reason = end, INTERRUPTED
                break
        self._set_state(state.copy())
        self.steps += done
        return done, reason

    def _first_stop(self, b: int, k: int, q: FloatArray, dq: FloatArray, total: FloatArray,
                    q_cmd: FloatArray, contacts: FloatArray, tolerance_rad: float
                    ) -> tuple[int, str]:  # fmt: skip
        """The first step of the block [b, b + k) that a check stops before and the reason,
        or (-1, ""); ``total`` (k, dof) the block's commanded torque with gravity."""
        dof, lim = self.dof, self.arm.limits
        qa, dqa = q[b : b + k, :dof], dq[b : b + k, :dof]
        tau = total - self.kp * qa - self.kd * dqa
        flagged = np.any(np.abs(tau) > lim.tau_max_nm, axis=1) | (contacts > 0)
        checked = (np.arange(b, b + k) % STOP_CHECK_STEPS) == 0
        far = np.max(np.abs(qa - q_cmd[b : b + k]), axis=1) > tolerance_rad
        fast = np.any(np.abs(dqa) > lim.dq_max_rad_s, axis=1)
        flagged |= checked & (far | fast)
        for j in map(int, np.flatnonzero(flagged)):
            i = b + j
            reason = self._check(i, tau[j], qa[j], dqa[j], q_cmd[i], tolerance_rad,
                                 bool(contacts[j] > 0), q[i])  # fmt: skip
            if reason:
                return i, reason
        return -1, ""

    def _check(self, i: int, tau: FloatArray, q_arm: FloatArray, dq_arm: FloatArray,
               q_cmd: FloatArray, tolerance_rad: float, contact: bool, q_all: FloatArray
               ) -> str:  # fmt: skip
        """The reason to stop before step ``i`` is applied, or "": ``tau`` the joint torque it
        would apply, ``q_arm``, ``dq_arm`` the arm's state there, ``q_all`` all joints."""
        lim = self.arm.limits
        at = f"t = {(self.steps + i) * DT_S:.3f} s"
        if (np.abs(tau) > lim.tau_max_nm).any():
            k = int(np.argmax(np.abs(tau) / lim.tau_max_nm))
            return (
                f"torque limit: {self.arm.joint_names[k]} would need {tau[k]:+.2f} Nm (spring, "
                f"damper, feed-forward and gravity) beyond its {lim.tau_max_nm[k]:g} Nm at {at}"
            )
        if contact:
            # On data of its own: the native loop may be simulating the next block on
            # self.data meanwhile.
            self._probe.qpos[self._joints] = q_all
            mujoco.mj_forward(self.model, self._probe)
            hit = scene.colliding(self.model, self._probe, self.ids)
            if hit:
                return f"collision at {at}: {hit}"
        if i % STOP_CHECK_STEPS == 0:
            error = float(np.max(np.abs(q_arm - q_cmd)))
            if error > tolerance_rad:
                # in mrad, to the digits that tell the error from the tolerance (":.4f"
                # had printed 0.0001 rad beyond 0.00012 rad)
                return (f"tracking error {error * 1000:.4g} mrad beyond the tolerance "
                        f"{tolerance_rad * 1000:.4g} mrad at {at}")  # fmt: skip
            if np.any(np.abs(dq_arm) > lim.dq_max_rad_s):
                return f"velocity limit reached at {at}"
        return ""

    def _log(self, step: int, act: FloatArray, qc: FloatArray, dqc: FloatArray) -> None:
        """Rows from control period ``step`` on, whose measured state is in the log already:
        the joint torque applied from it (``act``: the arm's actuators, spring, feed-forward
        and gravity; then its damper, and the held joints' springs) and the command; handed
        to ``on_rows`` too."""
        dof, log, stop = self.dof, self._log_rows, step + len(act)
        q, dq = log.q_rad[step:stop], log.dq_rad_s[step:stop]
        effort = log.effort_nm[step:stop]
        effort[:] = act
        effort[:, :dof] -= self.kd * dq[:, :dof]
        effort[:, dof:] += FINGER_STIFFNESS_N_M * (self.finger_m - q[:, dof:]) - (
            FINGER_DAMPING_NS_M * dq[:, dof:]
        )
        log.q_cmd_rad[step:stop] = qc
        log.dq_cmd_rad_s[step:stop] = dqc
        if self.on_rows is not None:
            self.on_rows(log.rows(step, stop))

    def logged(self) -> LoggedRows:
        """Every row logged so far, from control period 0 (views of the log)."""
        return self._log_rows.rows(0, self.steps)


# ---------------------------------------------------------------- the replay


def _empty_result(plan: ReplayPlan) -> ReplayResult:
    arm = plan.arm
    empty9, empty7 = np.zeros((0, len(arm.message_joint_names))), np.zeros((0, arm.dof))
    phases = tuple(Phase(p.name, p.start_s, p.end_s) for p in plan.stream.phases)
    return ReplayResult(True, "", phases, np.zeros(0), empty9, empty9, empty9, empty7, empty7,
                        empty7, command=command_report(plan),
                        dry_run=True)  # fmt: skip


def command_report(plan: ReplayPlan, q_cmd: FloatArray | None = None) -> dict[str, Any]:
    """The smoothing (noise, deviation from the log), the limit shares of the command
    ``q_cmd`` (None: the whole planned stream, whose shares the preflight measured) and the
    planned torque's share of the torque limits."""
    if q_cmd is None:
        shares = plan.checked.limit_shares
    else:
        shares = limit_shares(at_rest_around(q_cmd), plan.arm)
    return {
        "smoothing": plan.stream.playback.smoothing.as_dict(),
        "limit_shares": shares,
        "planned_torque_share": plan.checked.torque_share,
    }


def _start_tolerance(sim: PlaybackSim, stream: CommandStream, phase: StreamPhase,
                     tolerance_rad: float) -> str:  # fmt: skip
    error = float(np.max(np.abs(sim.data.qpos[sim.arm_joints] - stream.q_rad[phase.first])))
    if error > tolerance_rad:
        return (
            f"start tolerance: {error:.4f} rad from the first commanded configuration "
            f"(allowed {tolerance_rad} rad)"
        )
    return ""


def run_plan(
    sim: PlaybackSim,
    plan: ReplayPlan,
    options: ReplayOptions,
    progress: Callable[[float, float], None] | None = None,
    on_chunk: Chunk | None = None,
    *,
    ahead: SimulationAhead | None = None,
) -> tuple[list[Phase], str]:
    """Run the stream phase by phase; on a stop, the ramp from the last commanded state.

    ``ahead``: the stream already simulating (:meth:`PlaybackSim.ahead`, begun from the
    arm's state then, its control supplied as it was made); None: begun now."""
    stream = plan.stream
    total_s = len(stream.q_rad) * DT_S
    report = None if progress is None else (lambda i: progress(i * DT_S, total_s))
    bounds = [(p.name, p.first, p.last) for p in stream.phases]
    bounds[-1] = (bounds[-1][0], bounds[-1][1], len(stream.q_rad) - 1)
    # The whole stream, and a safety stop's ramp (from the velocity limit to rest at the
    # acceleration and jerk limits: 0.29-0.53 s on the built-in arms; then the hold),
    # logged without a copy (a longer ramp grows the log: one copy).
    sim.reserve(len(stream.q_rad) + int((2.0 + STOP_HOLD_S) * CONTROL_RATE_HZ))
    own = ahead is None
    running = sim.ahead(stream, plan.ff_nm) if ahead is None else ahead
    _stop_requested.clear()
    _simulating.set()  # from here a stop request is a safety stop (request_stop)
    try:
        running.start()  # (one begun already goes on)
        return _run_phases(sim, plan, options, bounds, report, on_chunk, running)
    finally:
        if own:
            running.close()
        _simulating.clear()
        _stop_requested.clear()


def _run_phases(
    sim: PlaybackSim,
    plan: ReplayPlan,
    options: ReplayOptions,
    bounds: list[tuple[str, int, int]],
    report: Callable[[int], None] | None,
    on_chunk: Chunk | None,
    ahead: SimulationAhead,
) -> tuple[list[Phase], str]:
    """:func:`run_plan`'s phases, each the blocks of its steps from ``ahead``, and the
    safety stop after a reason to stop."""
    stream = plan.stream
    sim.restore(ahead.state0)  # where the simulation ahead began
    phases: list[Phase] = []
    reason, last_applied = "", 0
    for name, first, last in bounds:
        playing = name.startswith("playback")
        if playing:
            reason = _start_tolerance(sim, stream, stream.phases[len(phases)],
                                      options.start_tolerance_rad)  # fmt: skip
            if reason:
                break
        # Samples [first, last) of the phase; the last sample of the stream is run as well.
        stop = last + 1 if last == len(stream.q_rad) - 1 else last
        sl = slice(first, stop)
        start_s = sim.steps * DT_S
        tolerance = options.tracking_tolerance_rad if playing else MOVE_TOLERANCE_RAD
        done, reason = sim.track(ahead, first, stream.q_rad[sl], stream.dq_rad_s[sl],
                                 plan.gravity_nm[sl], tolerance, report, on_chunk)  # fmt: skip
        last_applied = first + done - 1
        phases.append(Phase(name, start_s, sim.steps * DT_S))
        if reason:
            break
    if reason:
        ahead.close()  # its worker simulates on the data the ramp is run on
        _safety_stop(sim, plan, max(last_applied, 0), on_chunk)
        phases.append(Phase("safety_stop", phases[-1].end_s if phases else 0.0,
                            sim.steps * DT_S))  # fmt: skip
    return phases, reason


def _safety_stop(sim: PlaybackSim, plan: ReplayPlan, index: int, on_chunk: Chunk | None) -> None:
    """Bring the arm to rest from the last commanded state (a Ruckig stop, then held)."""
    q, dq, ddq, _ = stop_ramp(*plan.stream.state(index), arm=plan.arm)
    hold = int(STOP_HOLD_S * CONTROL_RATE_HZ)
    q = np.vstack([q, np.repeat(q[-1:], hold, axis=0)])  # held at rest
    dq = np.vstack([dq, np.zeros((hold, plan.arm.dof))])
    ddq = np.vstack([ddq, np.zeros((hold, plan.arm.dof))])
    ff, gravity = feed_forward(q, dq, ddq, plan.finger_m, plan.arm)
    sim.run(q, dq, ff, gravity, None, on_chunk=on_chunk)


def replay_trajectory(
    trajectory: JointTrajectory,
    options: ReplayOptions = ReplayOptions(),
    *,
    progress: Callable[[float, float], None] | None = None,
    on_chunk: Chunk | None = None,
    on_rows: RowSink | None = None,
) -> ReplayResult:
    """Plan and preflight the whole command, then run it on the simulated arm (the
    trajectory's: its limits, its MuJoCo scene and collision geometry).

    The physics begins while the command's torques are made and checked (see
    :class:`SimulationAhead`): nothing is checked, logged or streamed before the plan
    has passed, and a refusal drops what was simulated.

    ``on_chunk`` streams what is simulated as it goes (see :meth:`PlaybackSim.run`);
    ``on_rows`` gets the logged rows block by block, in order, as they are final.

    Raises:
        PreflightFailed: the command would exceed a limit (nothing is logged).
        CheckFailed: the command would put the arm in contact (see
            :func:`check_collision_free`).
        InputError: unusable options or log.
    """
    if options.dry_run:
        plan = plan_replay(trajectory, options)
        sim = PlaybackSim(plan.start_pose_rad, plan.finger_m, plan.arm, on_rows)
        check_collision_free(sim, plan, trajectory, options)
        return _empty_result(plan)
    planned = _plan_command(trajectory, options)
    sim = PlaybackSim(planned.start_pose_rad, planned.finger_m, trajectory.arm, on_rows)
    wall0 = time.perf_counter()
    # The stream is simulated while its torques are made and checked (SimulationAhead:
    # nothing of it is used before the checks pass; a refusal drops it).
    with sim.ahead(planned.command) as ahead:
        ff, gravity = _feed_forward_ahead(planned, ahead, trajectory.arm)
        plan = _checked_plan(trajectory, options, planned, ff, gravity, refused=ahead.close)
        del planned  # its playback before the moves (the plan keeps the stream's): not run
        check_collision_free(sim, plan, trajectory, options)
        phases, reason = run_plan(sim, plan, options, progress, on_chunk, ahead=ahead)
    wall = time.perf_counter() - wall0
    return result_from(sim, plan, phases, reason, wall)


FEED_FORWARD_ROWS = 2048
"""Samples of the stream whose feed-forward is made at once while the simulation ahead
waits for it (each a Pinocchio call of a few milliseconds that holds the GIL, which the
native loop's worker needs between its blocks). On one thread: the worker has the other
core (two threads more would take a third of its speed)."""


def _feed_forward_ahead(
    planned: _PlannedCommand, ahead: SimulationAhead, arm: Arm
) -> tuple[FloatArray, FloatArray]:
    """:func:`feed_forward` of the planned stream, each part handed to ``ahead`` as it is
    made (the same rows: the feed-forward is made sample by sample)."""
    s = planned.command
    for first in range(0, len(s.q_rad), FEED_FORWARD_ROWS):
        part = slice(first, first + FEED_FORWARD_ROWS)
        ahead.supply_feed_forward(first, motion_feed_forward(s.q_rad[part], s.dq_rad_s[part],
                                                s.ddq_rad_s2[part], planned.finger_m, arm,
                                                threads=1))  # fmt: skip
    return ahead.ff_nm, planned_gravity(s.q_rad, planned.finger_m, arm)


def result_from(
    sim: PlaybackSim, plan: ReplayPlan, phases: list[Phase], reason: str, wall_s: float
) -> ReplayResult:
    """The result of a run: what was logged, the aligned tracking over the playback."""
    rows = sim.logged()
    time_s = rows.time_s
    mask = np.zeros(len(time_s), dtype=bool)
    for phase in phases:
        if phase.name.startswith("playback"):
            mask[int(round(phase.start_s / DT_S)) : int(round(phase.end_s / DT_S))] = True
    return ReplayResult(
        completed=not reason,
        reason=reason,
        phases=tuple(phases),
        time_s=time_s,
        q_rad=rows.q_rad,
        dq_rad_s=rows.dq_rad_s,
        effort_nm=rows.effort_nm,
        q_cmd_rad=rows.q_cmd_rad,
        dq_cmd_rad_s=rows.dq_cmd_rad_s,
        tau_cmd_nm=rows.tau_cmd_nm,
        tracking=tracking_error(rows.q_rad, rows.q_cmd_rad, mask, plan.arm),
        # Completed, the logged command is the whole planned stream.
        command=command_report(plan, None if not reason else rows.q_cmd_rad),
        wall_s=wall_s,
    )
