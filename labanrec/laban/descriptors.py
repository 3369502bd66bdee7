"""Computable descriptors of expressive motion, from forward kinematics (Pinocchio).

Each function names its source (shared/reference/laban-descriptors.md). ``x(t)`` is the
end-effector (tool centre point) position; ``v``, ``a``, ``j`` its derivatives,
estimated with Savitzky-Golay filters on a uniform grid (:data:`FEATURE_RATE_HZ`).

The posture descriptors take three landmarks of the arm's chain (:func:`landmarks`): the
shoulder (joint 2's origin), the wrist (joint ``dof - 1``'s: the Panda's and xArm 7's
joint 6, the UR5's wrist 2) and the elbow half-way between them in the chain (joint 4 of a
7-DoF arm, the UR5's elbow joint 3), so that any arm's posture is measured the same way.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from labanrec.errors import InputError
from labanrec.io.trajectory import JointTrajectory
from labanrec.robot.arm import Arm
from labanrec.robot.model import kinematics as arm_kinematics

FloatArray = npt.NDArray[np.floating[Any]]

FEATURE_RATE_HZ = 100.0
"""The uniform grid the descriptors are computed on, whatever the input rate."""


def landmarks(dof: int) -> tuple[int, int, int]:
    """Indices of the shoulder, elbow and wrist joints among an arm's ``dof`` joints."""
    if dof < 4:
        raise ValueError(f"posture descriptors need an arm of at least 4 joints, not {dof}")
    shoulder, wrist = 1, dof - 2
    return shoulder, (shoulder + wrist) // 2, wrist


def arm_reach_m(arm: Arm) -> float:
    """Shoulder to wrist distance with the elbow straight: the upper arm (shoulder to
    elbow origin) plus the forearm (elbow to wrist origin), at the zero configuration."""
    shoulder, elbow, wrist = landmarks(arm.dof)
    origins = arm_kinematics(arm).joint_positions(np.zeros(arm.dof))
    upper = np.linalg.norm(origins[elbow] - origins[shoulder])
    fore = np.linalg.norm(origins[wrist] - origins[elbow])
    return float(upper + fore)


@dataclass(frozen=True)
class Kinematics:
    """End-effector kinematics and posture on a uniform grid.

    Attributes:
        time_s: Grid times (N,).
        position_m: Tool-centre-point positions (N, 3), base frame.
        smooth_position_m: The positions low-passed (:data:`MOVEMENT_BAND_HZ`, then
            Savitzky-Golay, 0.15 s), for path lengths: sample noise and tremor would
            otherwise add length.
        velocity_m_s: (N, 3).
        rest_speed_m_s: The speed (N,) of the positions low-passed at
            :data:`REST_BAND_HZ`, which a hand's tremor does not reach: where rests are
            looked for.
        acceleration_m_s2: (N, 3).
        jerk_m_s3: (N, 3).
        tool_axis: Unit tool axis (end-effector z) (N, 3).
        reach_ratio: Shoulder-to-wrist distance / its maximum (N,): how far the arm is
            stretched (1 = elbow straight; laban-descriptors.md, :func:`arm_reach_m`).
        chain_straightness: Base-to-TCP distance / summed link-origin segments (N,).
        arm_elevation_deg: Elevation of the shoulder to wrist direction
            (:func:`landmarks`) above the horizontal (N,): the arm raised (+) or lowered.
        wrist_bend_deg: Angle between that shoulder-to-wrist direction and the tool
            axis (N,): 0 when the hand continues the arm in one line, 90 when it is
            bent square to it.
        chain_curl_deg: Summed turning angles of the chain base, shoulder, elbow,
            wrist, tool centre point (N,): 0 straight, about 180 when it curls into a
            semicircle.
        q_rad: The joint samples on the grid (N, dof).
        finger_m: The held joints' samples (N, 0 or held).
    """

    time_s: FloatArray
    position_m: FloatArray
    smooth_position_m: FloatArray
    velocity_m_s: FloatArray
    rest_speed_m_s: FloatArray
    acceleration_m_s2: FloatArray
    jerk_m_s3: FloatArray
    tool_axis: FloatArray
    reach_ratio: FloatArray
    chain_straightness: FloatArray
    arm_elevation_deg: FloatArray
    wrist_bend_deg: FloatArray
    chain_curl_deg: FloatArray
    q_rad: FloatArray
    finger_m: FloatArray

    @functools.cached_property
    def speed_m_s(self) -> FloatArray:
        """The end effector's speed (N,), computed once (each movement's report slices it:
        a one-hour log has a thousand movements)."""
        return np.linalg.norm(self.velocity_m_s, axis=1)

    def between(self, start_s: float, end_s: float) -> Kinematics:
        """The grid samples at ``start_s <= t <= end_s`` (times kept: the same clock)."""
        keep = (self.time_s >= start_s - 1e-9) & (self.time_s <= end_s + 1e-9)
        return Kinematics(**{f.name: getattr(self, f.name)[keep] for f in fields(self)})

    @property
    def dt_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0])

    @property
    def tool_radial(self) -> FloatArray:
        """Radial component of the tool axis (+ pointing away from the base)."""
        radial = self.position_m[:, :2]
        norm = np.linalg.norm(radial, axis=1, keepdims=True)
        unit = np.divide(radial, norm, out=np.zeros_like(radial), where=norm > 1e-6)
        return np.sum(self.tool_axis[:, :2] * unit, axis=1)

    @property
    def tool_tilt_out_deg(self) -> FloatArray:
        """Tool axis angle from straight down, in the vertical plane through the base and
        the end effector: 0 facing down, + tilted outwards (90 horizontal, pointing away
        from the base), - tilted back towards the base."""
        return np.degrees(np.arctan2(self.tool_radial, -self.tool_axis[:, 2]))


MOVEMENT_BAND_HZ = 6.0
"""The end-effector path is low-passed here (zero-phase Butterworth, 2nd order run forwards
and backwards) before its speed, acceleration and jerk are taken: voluntary arm motion
lies mostly below it, physiological tremor at and above it (6 to 12 Hz, Lakie et al.
2015, J Physiol 593:4411); low-passing limb kinematics at about 6 Hz is common practice
in biomechanics (Winter, Biomechanics and Motor Control of Human Movement, 4th ed. 2009,
ch. 3). Lower cut-offs smooth away the via points of quick Free movements (0.2 s
strokes). The posture descriptors use the unfiltered samples."""

REST_BAND_HZ = 3.0
"""Rests (the stops between movements, :func:`labanrec.laban.segmentation.stop_speed`)
are looked for on the path low-passed here (the same filter): a hand's tremor at the
bottom of its band (6 Hz, Lakie et al. 2015) keeps 1/17 of its speed there, 1/4 at
:data:`MOVEMENT_BAND_HZ`. Measured: a 0.5 mm RMS per axis tremor at 6-8 Hz (the size
:mod:`labanrec.laban.hand_noise` documents) moved faster than the stop speed (15 mm/s)
at the 6 Hz band and merged movements across their rests; a rest is at least 0.3 s
(the stop's minimum duration), far longer than this filter's smear (about 0.05 s)."""


def _low_pass(x: FloatArray, cutoff_hz: float, rate_hz: float) -> FloatArray:
    """Zero-phase 2nd-order Butterworth low-pass (applied forwards and backwards)."""
    if len(x) <= 15:
        return x.copy()
    # scipy.signal takes seconds to import: a command that streams to Rerun never filters
    # lazy: start-up cost (scipy.signal)
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, cutoff_hz, fs=rate_hz, output="sos")
    return np.asarray(sosfiltfilt(sos, x, axis=0))


def _savgol(x: FloatArray, window_s: float, order: int, deriv: int, dt: float) -> FloatArray:

    n = len(x)
    window = int(round(window_s / dt)) | 1
    window = max(min(window, n - 1 if (n - 1) % 2 else n - 2), order + 2 | 1)
    if n <= window:
        if deriv == 0:
            return x.copy()
        return np.gradient(x, dt, axis=0) if deriv == 1 else np.zeros_like(x)
    # lazy: start-up cost (scipy.signal)
    from scipy.signal import savgol_filter

    return savgol_filter(x, window, order, deriv=deriv, delta=dt, axis=0, mode="interp")


MAX_FEATURE_SAMPLES = 2_000_000
"""The most grid samples :func:`kinematics` takes (5.6 hours at :data:`FEATURE_RATE_HZ`,
about 2.4 GB): its grid spans the whole log, so a log with a long pause in its logging
(a day's) had taken 12 GB for 14 s of motion, or been killed."""


def kinematics(trajectory: JointTrajectory, rate_hz: float = FEATURE_RATE_HZ) -> Kinematics:
    """Forward kinematics and derivatives of a trajectory, on a uniform grid.

    Raises:
        InputError: a log longer than :data:`MAX_FEATURE_SAMPLES` on the grid.
    """
    if trajectory.duration_s * rate_hz > MAX_FEATURE_SAMPLES:
        gaps = [b - a for a, b in trajectory.gaps_s]
        paused = f"; the longest pause in its logging is {max(gaps):.0f} s" if gaps else ""
        raise InputError(f"spans {trajectory.duration_s:.0f} s, more than the "
                         f"{MAX_FEATURE_SAMPLES / rate_hz / 3600:.1f} h measured in one piece"
                         f"{paused}: cut it into takes", path=trajectory.source)  # fmt: skip
    uniform = trajectory.resampled(rate_hz)
    robot_arm = trajectory.arm
    shoulder, elbow, wrist = landmarks(robot_arm.dof)
    n = len(uniform.time_s)
    poses = arm_kinematics(robot_arm).chain_poses(uniform.q_rad)  # all samples at once
    position, origins = poses.ee_position_m, poses.joint_origin_m
    axis = np.ascontiguousarray(poses.ee_rotation[:, :, 2])
    arm = origins[:, wrist] - origins[:, shoulder]
    arm_length = np.linalg.norm(arm, axis=1)
    cos_bend = np.sum(arm * axis, axis=1) / arm_length
    points = np.concatenate([np.zeros((n, 1, 3)), origins, position[:, None]], axis=1)
    links = np.sum(np.linalg.norm(np.diff(points, axis=1), axis=2), axis=1)
    chain_points = np.concatenate(
        [np.zeros((n, 1, 3)), origins[:, [shoulder, elbow, wrist]], position[:, None]], axis=1
    )
    dt = 1.0 / rate_hz
    voluntary = _low_pass(position, MOVEMENT_BAND_HZ, rate_hz)
    resting = _low_pass(position, REST_BAND_HZ, rate_hz)
    return Kinematics(
        time_s=uniform.time_s,
        position_m=position,
        smooth_position_m=_savgol(voluntary, 0.15, 3, 0, dt),
        velocity_m_s=_savgol(voluntary, 0.11, 3, 1, dt),
        rest_speed_m_s=np.linalg.norm(_savgol(resting, 0.11, 3, 1, dt), axis=1),
        acceleration_m_s2=_savgol(voluntary, 0.21, 3, 2, dt),
        jerk_m_s3=_savgol(voluntary, 0.31, 4, 3, dt),
        tool_axis=axis,
        reach_ratio=arm_length / arm_reach_m(robot_arm),
        chain_straightness=np.linalg.norm(position, axis=1) / links,
        arm_elevation_deg=np.degrees(np.arctan2(arm[:, 2], np.hypot(arm[:, 0], arm[:, 1]))),
        wrist_bend_deg=np.degrees(np.arccos(np.clip(cos_bend, -1.0, 1.0))),
        chain_curl_deg=_turning_deg(chain_points),
        q_rad=uniform.q_rad,
        finger_m=uniform.finger_m,
    )


def _turning_deg(points: FloatArray) -> FloatArray:
    """Summed angles between consecutive segments of polylines (M, K, 3), degrees (M,)."""
    segments = np.diff(points, axis=1)
    norms = np.linalg.norm(segments, axis=2, keepdims=True)
    unit = np.divide(segments, norms, out=np.zeros_like(segments), where=norms > 1e-9)
    cosines = np.clip(np.sum(unit[:, 1:] * unit[:, :-1], axis=2), -1.0, 1.0)
    turning = np.arccos(cosines)
    # a zero-length segment has no direction: it adds no turn
    turning[(norms[:, 1:, 0] <= 1e-9) | (norms[:, :-1, 0] <= 1e-9)] = 0.0
    return np.degrees(np.sum(turning, axis=1))


def path_length_m(position_m: FloatArray) -> float:
    """Length of a sampled path."""
    return float(np.sum(np.linalg.norm(np.diff(position_m, axis=0), axis=1)))


def straightness(position_m: FloatArray) -> float:
    """Straightness index D/L in (0, 1]: Euclidean start-end distance over path length.

    Batschelet 1981 (trajr's TrajStraightness); the inverse of Larboulette & Gibet's
    space effort E_S = L / D. Euclidean distance, not Manhattan.
    """
    length = path_length_m(position_m)
    if length <= 1e-9:
        return 1.0
    return float(np.linalg.norm(position_m[-1] - position_m[0]) / length)


def max_deviation_ratio(position_m: FloatArray) -> float:
    """Largest distance from the start-end chord, over the chord length."""
    chord = position_m[-1] - position_m[0]
    length = float(np.linalg.norm(chord))
    if length <= 1e-9:
        return 0.0
    u = chord / length
    offset = position_m - position_m[0]
    deviation = offset - np.outer(offset @ u, u)
    return float(np.max(np.linalg.norm(deviation, axis=1)) / length)


def time_effort(acceleration_m_s2: FloatArray) -> float:
    """Larboulette & Gibet 2015 time effort E_T = (1/N) sum ||a(t_i)|| (m/s^2)."""
    return float(np.mean(np.linalg.norm(acceleration_m_s2, axis=1)))


def flow_effort(jerk_m_s3: FloatArray) -> float:
    """Larboulette & Gibet 2015 flow effort E_F = (1/N) sum ||j(t_i)|| (m/s^3)."""
    return float(np.mean(np.linalg.norm(jerk_m_s3, axis=1)))


def weight_effort(velocity_m_s: FloatArray) -> float:
    """Larboulette & Gibet 2015 / Glowinski et al. 2011: E_W = max_i ||v(t_i)||^2 (m^2/s^2).

    A kinetic-energy proxy of the end effector (unit mass). Reported, never used for the
    Weight label: for a fixed path it scales with 1/T^2 and measures Time again.
    """
    return float(np.max(np.sum(velocity_m_s**2, axis=1)))


def ldlj(jerk_m_s3: FloatArray, dt_s: float, amplitude_m: float) -> float:
    """Log dimensionless jerk, LDLJ = -ln(T^5 / A^2 * integral ||j||^2 dt) (Hogan & Sternad 2009).

    ``A`` is the movement amplitude (here its path length). Higher (less negative) is
    smoother.
    """
    duration = dt_s * (len(jerk_m_s3) - 1)
    integral = float(np.sum(np.sum(jerk_m_s3**2, axis=1)) * dt_s)
    if amplitude_m <= 1e-9 or integral <= 0 or duration <= 0:
        return 0.0
    return float(-np.log(duration**5 / amplitude_m**2 * integral))


def sparc(
    speed_m_s: FloatArray,
    rate_hz: float,
    *,
    padlevel: int = 4,
    cutoff_hz: float = 10.0,
    amplitude_threshold: float = 0.05,
) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al. 2015, SPARC).

    The arc length of the normalised Fourier magnitude spectrum of the speed, from 0 Hz
    to an adaptive cut-off: the highest frequency up to ``cutoff_hz`` at which the
    magnitude is still above ``amplitude_threshold``. Negative; closer to zero is
    smoother. Defaults as in the paper (fc = 10 Hz, threshold 0.05, zero padding 4).
    """
    n = len(speed_m_s)
    if n < 4 or float(np.max(np.abs(speed_m_s))) <= 1e-12:
        return 0.0
    nfft = int(2 ** (np.ceil(np.log2(n)) + padlevel))
    frequency = np.arange(nfft) * rate_hz / nfft
    magnitude = np.abs(np.fft.fft(speed_m_s, nfft))
    magnitude = magnitude / magnitude.max()
    keep = frequency <= cutoff_hz
    frequency, magnitude = frequency[keep], magnitude[keep]
    above = np.flatnonzero(magnitude >= amplitude_threshold)
    last = int(above[-1]) + 1 if len(above) else len(magnitude)
    frequency, magnitude = frequency[:last], magnitude[:last]
    if len(frequency) < 2:
        return 0.0
    df = np.diff(frequency) / (frequency[-1] - frequency[0])
    dm = np.diff(magnitude)
    return float(-np.sum(np.sqrt(df**2 + dm**2)))


def curvature(velocity_m_s: FloatArray, acceleration_m_s2: FloatArray) -> FloatArray:
    """Curvature k = ||v x a|| / ||v||^3 (1/m) (Larboulette & Gibet 2015; Samadani 2013)."""
    speed = np.linalg.norm(velocity_m_s, axis=1)
    cross = np.linalg.norm(np.cross(velocity_m_s, acceleration_m_s2), axis=1)
    return np.divide(cross, speed**3, out=np.zeros_like(speed), where=speed > 1e-3)
