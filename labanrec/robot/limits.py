"""Joint limits of an arm: one frozen record per arm, in SI units per joint."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.floating[Any]]

LIMIT_FIELDS: tuple[str, ...] = (
    "q_min_rad",
    "q_max_rad",
    "dq_max_rad_s",
    "ddq_max_rad_s2",
    "dddq_max_rad_s3",
    "tau_max_nm",
    "dtau_max_nm_s",
)
"""The names of the limits, as in :class:`JointLimits` and in a limits file."""


def frozen_array(values: npt.ArrayLike) -> FloatArray:
    """A read-only float64 copy of ``values``."""
    array = np.array(values, dtype=np.float64)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of an arm's joints (radians, seconds, newton-metres).

    Attributes:
        q_min_rad: Lower position limits, shape (dof,).
        q_max_rad: Upper position limits, shape (dof,).
        dq_max_rad_s: Velocity limits, shape (dof,).
        ddq_max_rad_s2: Acceleration limits, shape (dof,).
        dddq_max_rad_s3: Jerk limits, shape (dof,).
        tau_max_nm: Torque limits, shape (dof,).
        dtau_max_nm_s: Torque-rate limit, shape (dof,).
    """

    q_min_rad: FloatArray
    q_max_rad: FloatArray
    dq_max_rad_s: FloatArray
    ddq_max_rad_s2: FloatArray
    dddq_max_rad_s3: FloatArray
    tau_max_nm: FloatArray
    dtau_max_nm_s: FloatArray

    @property
    def dof(self) -> int:
        """The number of joints."""
        return int(self.q_min_rad.shape[0])

    def as_dict(self) -> dict[str, list[float]]:
        """The limits as plain lists, for metadata records."""
        return {name: getattr(self, name).tolist() for name in LIMIT_FIELDS}

    def stricter(self, other: JointLimits) -> JointLimits:
        """Each limit the stricter of these and ``other``'s (the same joints)."""
        return JointLimits(
            q_min_rad=frozen_array(np.maximum(self.q_min_rad, other.q_min_rad)),
            q_max_rad=frozen_array(np.minimum(self.q_max_rad, other.q_max_rad)),
            **{name: frozen_array(np.minimum(getattr(self, name), getattr(other, name)))
               for name in LIMIT_FIELDS[2:]},
        )  # fmt: skip

    def same_as(self, other: JointLimits) -> bool:
        """Every limit equal to ``other``'s."""
        return all(np.array_equal(getattr(self, n), getattr(other, n)) for n in LIMIT_FIELDS)
