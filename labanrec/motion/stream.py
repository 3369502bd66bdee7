"""The replay's whole command: one continuous 1 kHz stream, and the preflight that checks it.

A real arm (the Panda's FCI) checks every command it receives, at 1 kHz, whatever phase
of the replay it belongs to. So the replay is planned as one stream of commanded states (position,
velocity, acceleration), sample 0 being the start pose at rest:

``move_to_start`` (Ruckig, from rest to the playback's first state), ``playback`` (the
smoothed log, :mod:`labanrec.motion.smoothing`), for ``--loop N`` a ``return_to_start_k``
(Ruckig, from the playback's last state to its first) and the next playback,
``return_home`` (Ruckig, to the start pose at rest) and, when the stream would otherwise
end in motion (``--until`` in the middle of a movement), ``come_to_rest`` (a Ruckig stop).
Every phase starts in the state where the last one ended, so the stream is C2; each Ruckig
motion is a single-target calculation (never Ruckig's intermediate waypoints, which its
free edition sends to a cloud service) with the jerk, acceleration and velocity limits
of the phase.

The preflight (:func:`preflight`) checks the whole stream before anything runs, by finite
differences at 1 kHz as a real robot would see it (from rest before it, to rest after it):
positions inside the limits, velocity, acceleration and jerk within :data:`CHECK_SHARE`
of the limits; the torque the controller would command for a perfectly tracked stream
(feed-forward plus gravity) within :data:`TORQUE_SHARE`; and a safety stop from every
:data:`STOP_PROBE_S` of the stream (the ramp a stop would command: it can be planned, stays
inside the position limits, and joins the stream within the limits). The phases are
planned within :data:`PLAN_SHARE` of the limits, so the check has headroom.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
from ruckig import (
    ControlInterface,
    DurationDiscretization,
    InputParameter,
    Result,
    Ruckig,
    Trajectory,
)

from labanrec.errors import CheckFailed, InputError
from labanrec.io.trajectory import default_arm
from labanrec.motion.ruckig_calls import calculate
from labanrec.motion.smoothing import CONTROL_RATE_HZ, DT_S, PlaybackCommand
from labanrec.motion.spline import CubicSpline
from labanrec.robot.arm import Arm
from labanrec.robot.limits import JointLimits
from labanrec.robot.model import kinematics
from labanrec.sim import scene

FloatArray = npt.NDArray[np.floating[Any]]

PLAN_SHARE = 0.9
"""Every phase is planned within this share of the velocity, acceleration and jerk limits."""

CHECK_SHARE = 0.95
"""The preflight refuses a stream beyond this share of the limits (finite differences)."""

TORQUE_SHARE = 0.9
"""Feed-forward plus gravity of the stream may take this share of the torque limits."""

STOP_PROBE_S = 0.05
"""The preflight plans a safety stop from every this many seconds of the stream."""

STOP_JOIN_STEPS = 6
"""Steps of each probed stop ramp checked by finite differences where it joins the stream.

A finite difference mixes stream and ramp only up to the ramp's third sample (the jerk's
spans four samples); differences of the ramp's own samples are averages of its
derivatives, which Ruckig holds within :data:`PLAN_SHARE` of the limits, under
:data:`CHECK_SHARE`, and its positions are checked by their extrema."""

REST_RAD_S = 1e-6
"""A stream ending slower than this (and with no acceleration to speak of) is at rest."""


@dataclass(frozen=True)
class Violation:
    """A limit the command would exceed."""

    joint: str
    quantity: str
    time_s: float
    value: float
    limit: float
    share: float = 1.0
    """The share of the arm's limit that ``limit`` is (the preflight holds the command
    within 0.9 or 0.95 of the limits)."""

    def __str__(self) -> str:
        bound = (
            f"its limit {self.limit:.4g}"
            if self.share >= 1.0
            # "beyond its limit 9" had been said of a limit of 10 held to 0.9 of it
            else f"{self.limit:.4g}, {self.share:g} of its limit {self.limit / self.share:.4g}"
        )
        return (
            f"{self.joint}: {self.quantity} {self.value:+.4g} beyond {bound} "
            f"at t = {self.time_s:.3f} s"
        )


class PreflightFailed(CheckFailed):
    """The command would drive the arm beyond its limits (exit 1).

    Attributes:
        violations: The first violation of each joint and quantity.
        fix: The command that makes it feasible.
    """

    def __init__(
        self, violations: Sequence[Violation], fix: str, *, path: str | None = None
    ) -> None:
        self.violations = tuple(violations)
        self.fix = fix
        worst = "; ".join(str(v) for v in self.violations[:3])
        more = f" (+{len(self.violations) - 3} more)" if len(self.violations) > 3 else ""
        super().__init__(
            f"preflight refused the replay: {worst}{more} (the playback is held within "
            f"{PLAN_SHARE} of the arm's limits, the whole command within {CHECK_SHARE}); "
            f"fix: {fix}",
            path=path,
        )


# ---------------------------------------------------------------- limits by finite differences


def finite_differences(q: FloatArray, axis: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Velocity, acceleration and jerk of 1 kHz samples (along ``axis``) by finite
    differences."""
    v = np.diff(q, axis=axis) / DT_S
    a = np.diff(v, axis=axis) / DT_S
    return v, a, np.diff(a, axis=axis) / DT_S


LIMIT_EPS = 1e-9
"""A value this close to its bound is within it (floating-point round-off)."""


def onto_position_limits(q: FloatArray, lim: JointLimits) -> FloatArray:
    """``q`` (N, dof) with every value past a position limit by no more than
    :data:`LIMIT_EPS` set onto it, in place: a Ruckig move that ends at a limit lands
    there give or take 1e-14 rad, which the robot's controller would judge outside.
    Further is left for the preflight to refuse."""
    for bound, past in ((lim.q_max_rad, q > lim.q_max_rad), (lim.q_min_rad, q < lim.q_min_rad)):
        if past.any():
            rounding = past & (np.abs(q - bound) <= LIMIT_EPS)
            q[rounding] = np.broadcast_to(bound, q.shape)[rounding]
    return q


def _limit_checks(
    q: FloatArray, lim: JointLimits, share: float, axis: int = 0
) -> tuple[tuple[FloatArray, FloatArray, FloatArray, str, int], ...]:
    """(values, low, high, quantity, finite-difference order) of every limit checked on
    samples ``q`` (along ``axis``): positions within the limits, velocity, acceleration and
    jerk within ``share`` of them."""
    v, a, j = finite_differences(q, axis)
    return (
        (q, lim.q_min_rad, lim.q_max_rad, "position", 0),
        (v, -share * lim.dq_max_rad_s, share * lim.dq_max_rad_s, "velocity", 1),
        (a, -share * lim.ddq_max_rad_s2, share * lim.ddq_max_rad_s2, "acceleration", 2),
        (j, -share * lim.dddq_max_rad_s3, share * lim.dddq_max_rad_s3, "jerk", 3),
    )


def at_rest_around(q: FloatArray) -> FloatArray:
    """The samples with the robot at rest before and after them (three held samples)."""
    return np.vstack([np.repeat(q[:1], 3, axis=0), q, np.repeat(q[-1:], 3, axis=0)])


def _arm(arm: Arm | None) -> Arm:
    return default_arm() if arm is None else arm


def _largest_share(values: FloatArray, limit: FloatArray) -> float:
    """The largest share of ``limit`` (per joint) that ``values`` (N, dof) take; 0 for none."""
    return float(np.max(np.abs(values) / limit)) if len(values) else 0.0


def limit_shares(q: FloatArray, arm: Arm | None = None) -> dict[str, float]:
    """Largest share of each limit of ``arm`` (the default arm when None) the samples take
    (finite differences at 1 kHz)."""
    lim = _arm(arm).limits
    v, a, j = finite_differences(q)
    return {
        "velocity": _largest_share(v, lim.dq_max_rad_s),
        "acceleration": _largest_share(a, lim.ddq_max_rad_s2),
        "jerk": _largest_share(j, lim.dddq_max_rad_s3),
    }


def limit_violations(
    q: FloatArray,
    names: Sequence[str],
    share: float,
    time0_s: float = 0.0,
    arm: Arm | None = None,
) -> list[Violation]:
    """The first sample of each joint and quantity beyond ``share`` of its limit (the
    limits of ``arm``, the default arm when None).

    ``q`` (N, dof) at 1 kHz, its first sample at ``time0_s``; the finite differences are
    stamped at the sample they end on.
    """
    return limit_report(q, names, share, time0_s, arm)[0]


def limit_report(
    q: FloatArray,
    names: Sequence[str],
    share: float,
    time0_s: float = 0.0,
    arm: Arm | None = None,
) -> tuple[list[Violation], dict[str, float]]:
    """:func:`limit_violations` and :func:`limit_shares` of ``q``, from one set of finite
    differences."""
    lim = _arm(arm).limits
    limit = {"velocity": lim.dq_max_rad_s, "acceleration": lim.ddq_max_rad_s2,
             "jerk": lim.dddq_max_rad_s3}  # fmt: skip
    out: list[Violation] = []
    shares: dict[str, float] = {}
    for values, lo, hi, quantity, offset in _limit_checks(q, lim, share):
        if quantity in limit:  # as limit_shares computes them
            shares[quantity] = _largest_share(values, limit[quantity])
            if shares[quantity] <= share:  # inside: |values| <= share * limit (lo = -hi)
                continue
        bad = (values < lo - LIMIT_EPS) | (values > hi + LIMIT_EPS)
        for k in map(int, np.flatnonzero(np.any(bad, axis=0))):
            i = int(np.flatnonzero(bad[:, k])[0])
            value = float(values[i, k])
            bound = float(hi[k] if value > hi[k] else lo[k])
            out.append(Violation(names[k], quantity, time0_s + (i + offset) * DT_S, value, bound,
                                 share if quantity in limit else 1.0))  # fmt: skip
    return out, shares


# ---------------------------------------------------------------- Ruckig motions


def _sample(trajectory: Any, most: int | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Samples k = 1..n of a Ruckig trajectory (n periods; the last is its final state),
    or only the first ``most``."""
    n = int(round(trajectory.duration * CONTROL_RATE_HZ))
    n = n if most is None else min(n, most)
    dof = int(trajectory.degrees_of_freedom)
    q, dq, ddq = np.empty((n, dof)), np.empty((n, dof)), np.empty((n, dof))
    for k in range(n):
        q[k], dq[k], ddq[k] = trajectory.at_time(min((k + 1) * DT_S, trajectory.duration))
    return q, dq, ddq


def _covering(share_limit: FloatArray, cap: FloatArray, *values: FloatArray) -> FloatArray:
    """``share_limit`` raised where a boundary state needs more, within ``cap``."""
    largest = np.abs(values[0]) if len(values) == 1 else np.max(np.abs(np.vstack(values)), axis=0)
    need = largest * 1.001 + 1e-9
    return np.asarray(np.minimum(np.maximum(share_limit, need), np.maximum(cap, need)))


def ruckig_move(
    start: tuple[FloatArray, FloatArray, FloatArray],
    target: tuple[FloatArray, FloatArray, FloatArray],
    share: float,
    arm: Arm | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A jerk-limited move of the arm's joints between two states (position, velocity,
    acceleration), within the limits of ``arm`` (the default arm when None).

    Planned at ``share`` of the limits, raised per joint where a boundary state moves
    faster (within :data:`PLAN_SHARE`); if that cannot be planned, at :data:`PLAN_SHARE`.
    Returns samples k = 1..n (the last is ``target`` exactly; none when start = target).
    """
    lim = _arm(arm).limits
    dof = lim.dof
    (q0, v0, a0), (q1, v1, a1) = start, target
    last: Result | str | None = None
    for s in dict.fromkeys((share, PLAN_SHARE)):
        otg = Ruckig(dof, DT_S)
        inp = InputParameter(dof)
        inp.duration_discretization = DurationDiscretization.Discrete  # ends on a period
        inp.current_position, inp.current_velocity = q0.tolist(), v0.tolist()
        inp.current_acceleration = a0.tolist()
        inp.target_position, inp.target_velocity = q1.tolist(), v1.tolist()
        inp.target_acceleration = a1.tolist()
        cap_v, cap_a = PLAN_SHARE * lim.dq_max_rad_s, PLAN_SHARE * lim.ddq_max_rad_s2
        jerk = s * lim.dddq_max_rad_s3
        # The velocity a boundary state reaches anyway, its acceleration brought to zero.
        v0_, v1_ = np.abs(v0) + a0**2 / (2 * jerk), np.abs(v1) + a1**2 / (2 * jerk)
        inp.max_velocity = _covering(s * lim.dq_max_rad_s, cap_v, v0_, v1_).tolist()
        inp.max_acceleration = _covering(s * lim.ddq_max_rad_s2, cap_a, a0, a1).tolist()
        inp.max_jerk = jerk.tolist()
        trajectory = Trajectory(dof)
        last = calculate(otg, inp, trajectory)
        if last in (Result.Working, Result.Finished):
            return _sample(trajectory)
    raise InputError(
        f"a move between two phases of the replay cannot be planned within the limits "
        f"({last}); try another --start-offset or --until, or a lower --rate"
    )


def _stop_limits(dq: FloatArray, ddq: FloatArray, share: float,
                 arm: Arm) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The velocity and acceleration limits a stop from commanded states is planned
    within (one state (dof,) or many (N, dof)): the arm's velocity limits and ``share`` of
    its acceleration limits, each raised where the state itself is faster."""
    lim = arm.limits
    cap = PLAN_SHARE * lim.ddq_max_rad_s2
    return (_covering(lim.dq_max_rad_s, lim.dq_max_rad_s, dq),
            _covering(share * lim.ddq_max_rad_s2, cap, ddq))  # fmt: skip


def _stop_input(inp: InputParameter, q: FloatArray, dq: FloatArray, ddq: FloatArray,
                share: float, arm: Arm) -> None:  # fmt: skip
    """Set ``inp`` (a velocity-interface InputParameter) to stop from a commanded state."""
    lim = arm.limits
    dof = lim.dof
    inp.control_interface = ControlInterface.Velocity
    inp.duration_discretization = DurationDiscretization.Discrete
    inp.current_position, inp.current_velocity = q.tolist(), dq.tolist()
    inp.current_acceleration = ddq.tolist()
    inp.target_velocity = inp.target_acceleration = [0.0] * dof
    velocity, acceleration = _stop_limits(dq, ddq, share, arm)
    inp.max_velocity, inp.max_acceleration = velocity.tolist(), acceleration.tolist()
    inp.max_jerk = (share * lim.dddq_max_rad_s3).tolist()


def _calculate_stop(otg: Ruckig, inp: InputParameter, trajectory: Trajectory) -> None:
    """Plan the stop of ``inp`` into ``trajectory``, or InputError."""
    result = calculate(otg, inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise InputError(f"a safety stop cannot be planned from this state ({result})")


def stop_ramp(
    q: FloatArray, dq: FloatArray, ddq: FloatArray, share: float = PLAN_SHARE,
    most: int | None = None, arm: Arm | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, Any]:  # fmt: skip
    """A stop from a commanded state to rest (Ruckig velocity interface), sampled.

    Planned within ``share`` (a safety stop: :data:`PLAN_SHARE`) of the jerk limit and of
    the acceleration limit (raised to the state's own acceleration where it is higher,
    within :data:`PLAN_SHARE`). Returns the samples k = 1..n (the last at rest) and the
    Ruckig trajectory.
    """
    robot_arm = _arm(arm)
    dof = robot_arm.dof
    otg, inp, trajectory = Ruckig(dof, DT_S), InputParameter(dof), Trajectory(dof)
    _stop_input(inp, q, dq, ddq, share, robot_arm)
    _calculate_stop(otg, inp, trajectory)
    q_stop, dq_stop, ddq_stop = _sample(trajectory, most)
    return onto_position_limits(q_stop, robot_arm.limits), dq_stop, ddq_stop, trajectory


# ---------------------------------------------------------------- the stream


@dataclass(frozen=True)
class StreamPhase:
    """A phase: it starts in the state of sample ``first`` and ends on sample ``last``."""

    name: str
    first: int
    last: int

    @property
    def start_s(self) -> float:
        return self.first * DT_S

    @property
    def end_s(self) -> float:
        return self.last * DT_S


@dataclass(frozen=True)
class CommandStream:
    """The whole command, sample 0 the start pose at rest, 1 kHz.

    Attributes:
        q_rad, dq_rad_s, ddq_rad_s2: (N, dof).
        phases: The phases, in order, each ending where the next starts.
        playback: The playback command (the smoothed log's window) as commanded: views of
            the stream's first playback phase (held once; its first row is the move to
            start's last, at the smoothed first row within Ruckig's rounding).
    """

    q_rad: FloatArray
    dq_rad_s: FloatArray
    ddq_rad_s2: FloatArray
    phases: tuple[StreamPhase, ...]
    playback: PlaybackCommand

    @property
    def time_s(self) -> FloatArray:
        return np.arange(len(self.q_rad)) * DT_S

    def state(self, i: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        return self.q_rad[i].copy(), self.dq_rad_s[i].copy(), self.ddq_rad_s2[i].copy()


def plan_stream(
    playback: PlaybackCommand,
    start_pose_rad: FloatArray,
    *,
    loops: int,
    return_home: bool,
    share: float,
    arm: Arm | None = None,
) -> CommandStream:
    """Chain the phases into one stream, each from the state where the last one ended
    (within the limits of ``arm``, the default arm when None)."""
    zero = np.zeros(len(start_pose_rad))
    p_first = (playback.q_rad[0], playback.dq_rad_s[0], playback.ddq_rad_s2[0])
    p_last = (playback.q_rad[-1], playback.dq_rad_s[-1], playback.ddq_rad_s2[-1])
    parts: list[tuple[FloatArray, FloatArray, FloatArray]] = [
        (start_pose_rad[None, :].copy(), zero[None, :].copy(), zero[None, :].copy())
    ]
    phases: list[StreamPhase] = []
    count = 1

    def add(name: str, samples: tuple[FloatArray, FloatArray, FloatArray]) -> None:
        nonlocal count
        parts.append(samples)
        phases.append(StreamPhase(name, count - 1, count - 1 + len(samples[0])))
        count += len(samples[0])

    body = (playback.q_rad[1:], playback.dq_rad_s[1:], playback.ddq_rad_s2[1:])
    add("move_to_start", ruckig_move((start_pose_rad, zero, zero), p_first, share, arm))
    for k in range(loops):
        if k > 0:
            add(f"return_to_start_{k}", ruckig_move(p_last, p_first, share, arm))
        add("playback" if loops == 1 else f"playback_{k + 1}", body)
    if return_home:
        add("return_home", ruckig_move(p_last, (start_pose_rad, zero, zero), share, arm))
    elif np.max(np.abs(p_last[1])) > REST_RAD_S or np.max(np.abs(p_last[2])) > 1e3 * REST_RAD_S:
        q, dq, ddq, _ = stop_ramp(*p_last, share=share, arm=arm)
        add("come_to_rest", (q, dq, ddq))
    q = onto_position_limits(np.concatenate([p[0] for p in parts]), _arm(arm).limits)
    dq = np.concatenate([p[1] for p in parts])
    ddq = np.concatenate([p[2] for p in parts])
    rows = slice(phases[1].first, phases[1].last + 1)  # the first playback, after the move
    commanded = replace(playback, q_rad=q[rows], dq_rad_s=dq[rows], ddq_rad_s2=ddq[rows])
    return CommandStream(q, dq, ddq, tuple(phases), commanded)


# ---------------------------------------------------------------- torques


GRAVITY_EVERY = 8
"""The gravity torque of the commanded states is computed at every this many samples (and
the last) and interpolated between them by a cubic spline. Only the torque checks use it
(MuJoCo compensates gravity itself, at the measured state); the configurations move
smoothly, so it is within 3e-4 Nm of every sample's RNEA on the 4-minute log (within
2e-5 Nm every 4th), far below what a tracking error of 0.1 mrad moves it."""


FRICTION_VELOCITY_RAD_S = 0.01
"""The feed-forward's friction term is the joint's Coulomb friction times
``tanh(dq / FRICTION_VELOCITY_RAD_S)``: the full friction against the commanded motion
from about 0.03 rad/s, changing sign smoothly through a reversal (a continuous command, its
torque rate well inside a drive's). Measured on the xArm 7 (1 Nm a joint): 0.01 rad/s gave
the any-arm motion 0.067 mrad RMS and 0.30 mrad at most; 0.003 and 0.001 rad/s 0.15 and
0.49-0.56 mrad (the faster switch rings at the reversals)."""


def feed_forward(
    q: FloatArray, dq: FloatArray, ddq: FloatArray, finger_m: FloatArray, arm: Arm | None = None
) -> tuple[FloatArray, FloatArray]:
    """The feed-forward (:func:`motion_feed_forward`) and the gravity torque
    (:func:`planned_gravity`) of commanded states (N, dof) each."""
    return motion_feed_forward(q, dq, ddq, finger_m, arm), planned_gravity(q, finger_m, arm)


def motion_feed_forward(
    q: FloatArray,
    dq: FloatArray,
    ddq: FloatArray,
    finger_m: FloatArray,
    arm: Arm | None = None,
    *,
    threads: int | None = None,
) -> FloatArray:
    """Inverse dynamics without gravity (Pinocchio RNEA on the model of ``arm``, the
    default arm when None) plus the rotor inertia, the joints' Coulomb friction (see
    :data:`FRICTION_VELOCITY_RAD_S`; none on the Panda) and their viscous damping (the
    URDF's ``<dynamics damping>`` times the commanded velocity), of commanded states
    (N, dof) each; the held joints (``finger_m``) held still. Sample by sample: a part of
    a stream gets the rows the whole would. ``threads``: the RNEA's (None: as many as
    the batch takes, see :data:`~labanrec.robot.kinematics.BATCH_THREADS`)."""
    robot_arm = _arm(arm)
    kin = kinematics(robot_arm)
    held = finger_m if len(finger_m) == len(robot_arm.held_joint_names) else None
    motion = (
        kin.arm_motion_torque_nm(q, dq, ddq, held)
        if threads is None
        else kin.arm_motion_torque_nm(q, dq, ddq, held, threads=threads)
    )
    ff = motion + scene.ARM_ARMATURE_KG_M2 * ddq
    friction = kin.arm_friction_nm
    if np.any(friction):
        ff += friction * np.tanh(np.asarray(dq) / FRICTION_VELOCITY_RAD_S)
    damping = kin.arm_damping_nm_s_rad
    if np.any(damping):
        ff += damping * np.asarray(dq)
    return ff


def planned_gravity(q: FloatArray, finger_m: FloatArray, arm: Arm | None = None) -> FloatArray:
    """The gravity torque (N, dof) of commanded configurations (see :data:`GRAVITY_EVERY`),
    the held joints (``finger_m``) held still."""
    robot_arm = _arm(arm)
    kin = kinematics(robot_arm)
    held = finger_m if len(finger_m) == len(robot_arm.held_joint_names) else None
    rows = np.arange(0, len(q), GRAVITY_EVERY)
    if len(q) and rows[-1] != len(q) - 1:
        rows = np.append(rows, len(q) - 1)
    sampled = kin.arm_gravity_nm(q[rows], held)
    if len(rows) < 2:
        return np.repeat(sampled, len(q), axis=0)
    return CubicSpline.through(rows.astype(np.float64), sampled)(
        np.arange(len(q), dtype=np.float64), 0
    )


# ---------------------------------------------------------------- the preflight


def _stop_probe_violations(
    stream: CommandStream, names: Sequence[str], arm: Arm | None
) -> list[Violation]:
    """The violations of the first probed safety stop that has any (see :func:`preflight`).

    Every probe's stop is planned (one Ruckig object reused; the inputs of all probes
    prepared at once, as :func:`_stop_input` sets them) and its first
    :data:`STOP_JOIN_STEPS` samples joined to the stream; the stops' position extrema and
    the joins are checked together (the joins by finite differences), and the first
    probe with a problem is spelled out.
    """
    robot_arm = _arm(arm)
    dof = robot_arm.dof
    every = max(int(round(STOP_PROBE_S * CONTROL_RATE_HZ)), 1)
    at = np.arange(3, len(stream.q_rad), every)
    at = at[np.max(np.abs(stream.dq_rad_s[at]), axis=1) >= REST_RAD_S] if len(at) else at
    q, dq, ddq = stream.q_rad[at], stream.dq_rad_s[at], stream.ddq_rad_s2[at]
    otg, inp, trajectory = Ruckig(dof, DT_S), InputParameter(dof), Trajectory(dof)
    if len(at):
        _stop_input(inp, q[0], dq[0], ddq[0], PLAN_SHARE, robot_arm)  # the fixed fields
    velocity_limits, acceleration_limits = _stop_limits(dq, ddq, PLAN_SHARE, robot_arm)
    states = zip(q.tolist(), dq.tolist(), ddq.tolist(), velocity_limits.tolist(),
                 acceleration_limits.tolist(), strict=True)  # fmt: skip
    # joins[k]: the four commanded samples up to probe k, then its stop's first samples
    # (held at rest after a short one).
    joins = np.empty((len(at), 4 + STOP_JOIN_STEPS, dof))
    joins[:, :4] = stream.q_rad[at[:, None] + np.arange(-3, 1)]
    lowest, highest = np.empty((len(at), dof)), np.empty((len(at), dof))
    for k, (q_k, dq_k, ddq_k, v_max, a_max) in enumerate(states):
        inp.current_position, inp.current_velocity, inp.current_acceleration = q_k, dq_k, ddq_k
        inp.max_velocity, inp.max_acceleration = v_max, a_max
        try:
            _calculate_stop(otg, inp, trajectory)
        except InputError as exc:
            # Everything probed before it is checked first: the earliest problem is told.
            found = _first_probe_problem(at[:k], joins[:k], lowest[:k], highest[:k], names,
                                         robot_arm)  # fmt: skip
            if found:
                return found
            return [Violation(names[0], f"safety stop ({exc.message})", at[k] * DT_S, 0, 0)]
        for j, extrema in enumerate(trajectory.position_extrema):
            lowest[k, j], highest[k, j] = extrema.min, extrema.max
        steps = min(int(round(trajectory.duration * CONTROL_RATE_HZ)), STOP_JOIN_STEPS)
        for m in range(steps):  # _sample's instants, in place: 25 ms less than calling it
            joins[k, 4 + m] = trajectory.at_time(min((m + 1) * DT_S, trajectory.duration))[0]
        joins[k, 4 + steps :] = joins[k, 3 + steps]
    return _first_probe_problem(at, joins, lowest, highest, names, robot_arm)


def _first_probe_problem(at: npt.NDArray[np.intp], joins: FloatArray, lowest: FloatArray,
                         highest: FloatArray, names: Sequence[str], arm: Arm
                         ) -> list[Violation]:  # fmt: skip
    """The violations of the first probe (stream index ``at[k]``) whose stop leaves the
    position limits (``lowest``, ``highest``: its extrema) or whose join to the stream
    exceeds a limit, or none."""
    if not len(at):
        return []
    lim = arm.limits
    outside = (lowest < lim.q_min_rad) | (highest > lim.q_max_rad)
    bad = np.any(outside, axis=1)
    for values, lo, hi, _, _ in _limit_checks(joins, lim, CHECK_SHARE, axis=1):
        bad |= np.any((values < lo - LIMIT_EPS) | (values > hi + LIMIT_EPS), axis=(1, 2))
    if not np.any(bad):
        return []
    k = int(np.flatnonzero(bad)[0])
    i = int(at[k])
    out: list[Violation] = []
    for j in map(int, np.flatnonzero(outside[k])):
        low = bool(lowest[k, j] < lim.q_min_rad[j])
        value = float(lowest[k, j] if low else highest[k, j])
        limit = float(lim.q_min_rad[j] if low else lim.q_max_rad[j])
        out.append(Violation(names[j], "safety-stop position", i * DT_S, value, limit))
    return out + _join_violations(joins[k], i, names, arm)


def _join_violations(join: FloatArray, i: int, names: Sequence[str], arm: Arm) -> list[Violation]:
    found = limit_violations(join, names, CHECK_SHARE, (i - 3) * DT_S, arm)
    return [Violation(v.joint, f"safety-stop {v.quantity}", v.time_s, v.value, v.limit)
            for v in found]  # fmt: skip


@dataclass(frozen=True)
class Preflight:
    """What the preflight found on a whole stream.

    Attributes:
        violations: Every limit the stream would exceed (the first time, per joint and
            quantity); empty when it passed.
        limit_shares: The largest share of the velocity, acceleration and jerk limits the
            stream takes, at rest before and after it (finite differences at 1 kHz).
        torque_share: The largest share of a torque limit the planned torque (feed-forward
            and gravity) takes.
    """

    violations: tuple[Violation, ...]
    limit_shares: dict[str, float]
    torque_share: float


def preflight(
    stream: CommandStream,
    ff_nm: FloatArray,
    gravity_nm: FloatArray,
    names: Sequence[str],
    arm: Arm | None = None,
) -> Preflight:
    """Every limit of ``arm`` (the default arm when None) the whole stream would exceed
    (the first time, per joint and quantity), and the shares of the limits it takes."""
    lim = _arm(arm).limits
    # The robot rests before the stream and after it (the stream ends at rest).
    out, shares = limit_report(at_rest_around(stream.q_rad), names, CHECK_SHARE, -3 * DT_S, arm)
    torque = np.abs(ff_nm + gravity_nm)
    bad = torque > TORQUE_SHARE * lim.tau_max_nm
    for k in map(int, np.flatnonzero(np.any(bad, axis=0))):
        i = int(np.flatnonzero(bad[:, k])[0])
        out.append(Violation(names[k], "torque", i * DT_S, float(torque[i, k]),
                             float(TORQUE_SHARE * lim.tau_max_nm[k]), TORQUE_SHARE))  # fmt: skip
    if not out:
        out = _stop_probe_violations(stream, names, arm)
    torque_share = _largest_share(torque, lim.tau_max_nm)
    return Preflight(tuple(out), shares, torque_share)
