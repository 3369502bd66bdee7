"""Tremor and noise of a human hand, to test that the labels measure the motion.

A hand-guided arm carries its teacher's physiological tremor. Published sizes:

- Postural hand tremor of 97 healthy people: peak acceleration 0.0015 to 0.035 g at a
  modal 7 Hz, 6 Hz over 70 years (Wade, Gresty & Findley 1982, Arch Neurol 39:358),
  i.e. up to about 0.18 mm peak displacement.
- Physiological finger tremor about 30 um at rest, 4 to 5 times that with the arm
  extended in front, more under mental stress (Growdon et al. 2000, Electromyogr Clin
  Neurophysiol 40:295).
- The tip of a hand-held instrument: up to about 250 um RMS per axis (Riviere's group,
  tremor in microsurgery, PMC3032442).
- Its spectrum peaks between 6 and 12 Hz (Lakie et al. 2015, J Physiol 593:4411).

:data:`TREMOR_RMS_M` is twice the largest of these, in the 6 to 12 Hz band;
:data:`SENSOR_NOISE_RAD` is a white joint-angle noise far above an encoder's. The tests and
``benchmarks/label_matrix.py`` add both to recordings and synthetic paths and require
every label to stay.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from labanrec.robot.arm import Arm
from labanrec.robot.model import kinematics

FloatArray = npt.NDArray[np.floating[Any]]

TREMOR_RMS_M = 0.0005
"""End-effector tremor (RMS, per joint-driven axis) added in the robustness tests."""

TREMOR_BAND_HZ = (6.0, 12.0)
"""The band of physiological tremor (Lakie et al. 2015)."""

SENSOR_NOISE_RAD = 1e-4
"""White noise on every joint angle."""

LEVER_M = 0.8
"""Shoulder-to-wrist reach of the Panda: a joint-angle change of ``x / LEVER_M`` moves the
end effector by about ``x``."""


def tremor_rad(
    time_s: npt.ArrayLike,
    *,
    rms_m: float = TREMOR_RMS_M,
    band_hz: tuple[float, float] = TREMOR_BAND_HZ,
    joints: int = 7,
    seed: int = 0,
    components: int = 24,
) -> FloatArray:
    """A band-limited tremor (N, joints) in joint angles: per joint, a sum of sinusoids at
    random frequencies in ``band_hz`` with random phases and amplitudes, scaled to an RMS
    of ``rms_m / LEVER_M`` rad."""
    t = np.asarray(time_s, dtype=np.float64)
    rng = np.random.default_rng(seed)
    out = np.zeros((len(t), joints))
    for j in range(joints):
        frequency = rng.uniform(band_hz[0], band_hz[1], components)
        phase = rng.uniform(0.0, 2 * np.pi, components)
        amplitude = rng.rayleigh(1.0, components)
        signal = np.sin(2 * np.pi * np.outer(t, frequency) + phase) @ amplitude
        rms = float(np.sqrt(np.mean(signal**2)))
        out[:, j] = signal / rms * rms_m / LEVER_M if rms > 0 else 0.0
    return out


def with_hand_noise(
    time_s: npt.ArrayLike,
    q_rad: npt.ArrayLike,
    *,
    rms_m: float = TREMOR_RMS_M,
    noise_rad: float = SENSOR_NOISE_RAD,
    seed: int = 0,
) -> FloatArray:
    """Joint samples with tremor and white sensor noise added (a new array)."""
    q = np.array(q_rad, dtype=np.float64)
    arm = q[:, :7]
    arm += tremor_rad(time_s, rms_m=rms_m, joints=arm.shape[1], seed=seed)
    arm += np.random.default_rng(seed + 1).normal(0.0, noise_rad, arm.shape)
    return q


def hand_tremor_rad(
    time_s: npt.ArrayLike,
    q_rad: npt.ArrayLike,
    *,
    rms_m: float = TREMOR_RMS_M,
    band_hz: tuple[float, float] = TREMOR_BAND_HZ,
    frequency_hz: float | None = None,
    seed: int = 0,
    arm: Arm | None = None,
) -> FloatArray:
    """A tremor of the hand itself, in joint angles (N, dof): the end effector displaced
    along each base axis by ``rms_m`` RMS (a sum of sinusoids in ``band_hz``, or one at
    ``frequency_hz``), mapped to the joints through the position Jacobian's
    pseudo-inverse at each sample (the hand moves; the arm follows it; the Jacobian by
    central differences of the batched forward kinematics, 1e-6 rad)."""
    t = np.asarray(time_s, dtype=np.float64)
    q = np.asarray(q_rad, dtype=np.float64)
    rng = np.random.default_rng(seed)
    displacement = np.zeros((len(t), 3))
    for axis in range(3):
        if frequency_hz is not None:
            signal = np.sin(2 * np.pi * frequency_hz * t + rng.uniform(0.0, 2 * np.pi))
        else:
            frequency = rng.uniform(band_hz[0], band_hz[1], 24)
            phase = rng.uniform(0.0, 2 * np.pi, 24)
            signal = np.sin(2 * np.pi * np.outer(t, frequency) + phase) @ rng.rayleigh(1.0, 24)
        rms = float(np.sqrt(np.mean(signal**2)))
        displacement[:, axis] = signal / rms * rms_m if rms > 0 else 0.0
    kin = kinematics(arm)
    dof = kin.arm.dof
    arm_q = q[:, :dof]
    step = 1e-6
    jacobian = np.empty((len(t), 3, dof))
    for j in range(dof):
        nudge = np.zeros(dof)
        nudge[j] = step
        jacobian[:, :, j] = (kin.ee_positions(arm_q + nudge) - kin.ee_positions(arm_q - nudge)
                             ) / (2 * step)  # fmt: skip
    return np.einsum("nij,nj->ni", np.linalg.pinv(jacobian), displacement)
