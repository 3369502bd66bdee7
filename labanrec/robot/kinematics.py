"""Forward kinematics and Jacobians of an :class:`~labanrec.robot.arm.Arm` (Pinocchio).

The Pinocchio model is built from the arm's URDF text, every movable joint included; the
held joints (the Panda's fingers) sit at their held positions in :meth:`ArmKinematics.full_q`.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np
import numpy.typing as npt

from labanrec.errors import InputError
from labanrec.robot.arm import Arm
from labanrec.robot.limits import FloatArray

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
_REVOLUTE = {f"JointModelR{name}": axis for name, axis in _AXES.items()}
_PRISMATIC = {f"JointModelP{name}": axis for name, axis in _AXES.items()}
# Threads of Pinocchio's batched RNEA (each sample is computed alone, so the torques are
# the same bit for bit whatever the count): this machine's cores, at most four.
BATCH_THREADS = max(1, min(4, os.cpu_count() or 1))


@dataclasses.dataclass(frozen=True)
class ChainPoses:
    """Forward kinematics of joint samples, in the base frame.

    Attributes:
        ee_position_m: The end-effector frame's origin, shape (N, 3), metres.
        ee_rotation: The end-effector frame's rotation, shape (N, 3, 3) (columns: its axes).
        joint_origin_m: The arm joints' origins, shape (N, dof, 3), metres.
    """

    ee_position_m: FloatArray
    ee_rotation: FloatArray
    joint_origin_m: FloatArray


@dataclasses.dataclass(frozen=True)
class _ChainJoint:
    """One joint of the chain from the root to the end-effector frame, as the matrix
    ``factors`` (k, 3) whose product with the parent's rotation gives, column by column,
    the joint's origin offset and what its own motion acts on.

    With ``t``, ``R`` its placement in the parent and ``a`` its unit axis: a revolute
    joint's factors are ``[t, R Q]^T``, ``Q`` a rotation whose third column is ``a``, so
    that it turns about the third column by ``cos q``, ``sin q`` (two columns mixed); the
    ``Q^T`` it leaves over is carried into the next joint's factors (``carry``). A
    prismatic joint's are ``[t, R a, R]^T``, a fixed one's (a held joint, the frame)
    ``[t, R]^T``. ``column`` is the arm joint's index in the samples, -1 for a fixed one."""

    kind: str
    column: int
    factors: FloatArray


def _basis(axis: FloatArray) -> FloatArray:
    """A rotation (3, 3) whose third column is the unit ``axis`` (exact for x, y, z)."""
    axis = axis / np.linalg.norm(axis)
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, axis)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(axis, u), axis])


def _chain_joint(
    kind: str, column: int, placement: Any, axis: FloatArray, carry: FloatArray
) -> tuple[_ChainJoint, FloatArray]:
    """The joint's factors (:class:`_ChainJoint`), and the rotation it carries over."""
    rotation = np.asarray(placement.rotation, dtype=np.float64)
    translation = np.asarray(placement.translation, dtype=np.float64)[:, None]
    leftover: FloatArray = np.eye(3)
    if kind == "R":
        basis = _basis(axis)
        parts = [translation, rotation @ basis]
        leftover = basis.T
    elif kind == "P":
        parts = [translation, (rotation @ axis)[:, None], rotation]
    else:
        parts = [translation, rotation]
    factors = np.ascontiguousarray((carry @ np.hstack(parts)).T)
    return _ChainJoint(kind=kind, column=column, factors=factors), leftover


class ArmKinematics:
    """Pinocchio model of one arm. Not thread safe: it owns one ``pinocchio.Data``.

    Attributes:
        arm: The arm.
        model: The Pinocchio model (all movable joints of the URDF).
        data: Its data.
        ee_frame_id: The end-effector frame's index.
        arm_idx_q: The configuration index of each arm joint, shape (dof,).
        arm_idx_v: The velocity index of each arm joint, shape (dof,).
    """

    def __init__(self, arm: Arm) -> None:
        # lazy: start-up cost (info and doctor read limits without Pinocchio)
        import pinocchio as pin

        self._pin = pin
        self.arm = arm
        where = str(arm.urdf_path) if arm.urdf_path is not None else f"robot {arm.name!r}"
        try:
            self.model: Any = pin.buildModelFromXML(arm.urdf_text)
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"Pinocchio cannot build the URDF: {exc}", path=where) from None
        self.data: Any = self.model.createData()
        if not self.model.existFrame(arm.ee_frame):
            raise InputError(f"the URDF has no frame {arm.ee_frame!r}", path=where)
        self.ee_frame_id: int = int(self.model.getFrameId(arm.ee_frame))
        self.arm_idx_q = self._indices(arm.joint_names, where, velocity=False)
        self.arm_idx_v = self._indices(arm.joint_names, where, velocity=True)
        held_idx = self._indices(arm.held_joint_names, where, velocity=False)
        self._q_template = np.asarray(pin.neutral(self.model), dtype=np.float64)
        for index, (_, value) in zip(held_idx, arm.held_joints, strict=True):
            self._q_template[index] = value
        self._q_template[self.arm_idx_q] = arm.home_q_rad
        self._chain = self._batched_chain()
        self._arm_models: dict[tuple[float, ...] | None, tuple[Any, npt.NDArray[Any]]] = {}
        self._weightless: dict[tuple[float, ...] | None, Any] = {}

    def _batched_chain(self) -> tuple[_ChainJoint, ...] | None:
        """The joints from the root to the end-effector frame's joint, for
        :meth:`chain_poses`; None where one is of a type it does not handle or an arm
        joint is not on the chain (then the per-sample Pinocchio loop is used)."""
        pin, model = self._pin, self.model
        columns = {int(model.getJointId(name)): j for j, name in enumerate(self.arm.joint_names)}
        path = []
        joint_id = int(model.frames[self.ee_frame_id].parentJoint)
        while joint_id != 0:
            path.append(joint_id)
            joint_id = int(model.parents[joint_id])
        path.reverse()
        if not set(columns) <= set(path):
            return None
        data = model.createData()
        pin.forwardKinematics(model, data, self._q_template)
        chain = []
        carry: FloatArray = np.eye(3)
        for joint_id in path:
            joint = model.joints[joint_id]
            name = joint.shortname()
            if name in _REVOLUTE or name in _PRISMATIC:
                axis = np.asarray(_REVOLUTE.get(name, _PRISMATIC.get(name)), dtype=np.float64)
            elif name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                axis = np.array(joint.extract().axis, dtype=np.float64)
            else:
                return None
            placement = model.jointPlacements[joint_id]
            if joint_id not in columns:
                # not an arm joint: held at its template value, a constant placement
                kind, placement = "fixed", data.liMi[joint_id]
            else:
                kind = "R" if name in _REVOLUTE or "Revolute" in name else "P"
            joint_factors, carry = _chain_joint(
                kind, columns.get(joint_id, -1), placement, axis, carry
            )
            chain.append(joint_factors)
        frame = model.frames[self.ee_frame_id].placement
        chain.append(_chain_joint("fixed", -1, frame, np.zeros(3), carry)[0])
        return tuple(chain)

    def _indices(self, names: tuple[str, ...], where: str, *, velocity: bool) -> npt.NDArray[Any]:
        out = []
        for name in names:
            if not self.model.existJointName(name):
                raise InputError(f"the URDF has no movable joint {name!r}", path=where)
            joint = self.model.joints[self.model.getJointId(name)]
            if joint.nq != 1 or joint.nv != 1:
                raise InputError(f"joint {name!r} has {joint.nq} coordinates; labanrec reads "
                                 "revolute and prismatic joints only", path=where)  # fmt: skip
            out.append(joint.idx_v if velocity else joint.idx_q)
        return np.asarray(out, dtype=np.int64)

    @property
    def dof(self) -> int:
        """The number of arm joints."""
        return self.arm.dof

    def full_q(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """Pinocchio's configuration from the arm's joint angles (held joints held)."""
        q = self._q_template.copy()
        q[self.arm_idx_q] = np.asarray(q_arm_rad, dtype=np.float64)[: self.dof]
        return q

    def _held_template(self, held_q: npt.ArrayLike | None) -> FloatArray:
        """Pinocchio's configuration with the held joints at ``held_q`` (else their held
        positions), the arm at home."""
        template = self._q_template.copy()
        if held_q is not None:
            held = [self.model.joints[self.model.getJointId(name)].idx_q
                    for name in self.arm.held_joint_names]  # fmt: skip
            template[held] = held_q
        return template

    def _states(
        self, q_rad: FloatArray, held_q: FloatArray | None
    ) -> tuple[FloatArray, FloatArray]:
        """Pinocchio's configurations (nq, N) for arm states (N, dof), the held joints at
        ``held_q`` (else their held positions), and zero velocities (nv, N)."""
        n = len(q_rad)
        template = self._held_template(held_q)
        full_q = np.repeat(template[:, None], n, axis=1)  # samples as columns
        full_q[self.arm_idx_q] = np.asarray(q_rad).T
        return full_q, np.zeros((self.model.nv, n))

    def inverse_dynamics_nm(
        self,
        q_rad: FloatArray,
        dq_rad_s: FloatArray,
        ddq_rad_s2: FloatArray,
        held_q: FloatArray | None = None,
    ) -> FloatArray:
        """Joint torques (N, nv) of the whole model for arm states (N, dof) each, the held
        joints held still (at ``held_q``, else their held positions): the RNEA, gravity
        included. Pinocchio's batched RNEA (its C++ loop over the samples, on
        :data:`BATCH_THREADS` threads)."""
        full_q, full_v = self._states(q_rad, held_q)
        full_a = np.zeros_like(full_v)
        full_v[self.arm_idx_v], full_a[self.arm_idx_v] = (
            np.asarray(dq_rad_s).T,
            np.asarray(ddq_rad_s2).T,
        )
        return self._rnea(full_q, full_v, full_a)

    def gravity_nm(self, q_rad: FloatArray, held_q: FloatArray | None = None) -> FloatArray:
        """The gravity torques (N, nv) alone at arm configurations (N, dof), as
        :meth:`inverse_dynamics_nm` holds the held joints (the RNEA at rest)."""
        full_q, zero = self._states(q_rad, held_q)
        return self._rnea(full_q, zero, zero)

    def arm_motion_torque_nm(
        self,
        q_rad: FloatArray,
        dq_rad_s: FloatArray,
        ddq_rad_s2: FloatArray,
        held_q: FloatArray | None = None,
        *,
        threads: int = BATCH_THREADS,
    ) -> FloatArray:
        """The arm joints' columns (N, dof) of :meth:`inverse_dynamics_nm` less those of
        :meth:`gravity_nm`, for arm states (N, dof) each, the held joints held still: one
        RNEA pass on the arm-only model with its gravity set to zero (the RNEA is linear
        in it), on up to ``threads`` threads (the same torques on any number)."""
        return self._arm_rnea(held_q, q_rad, dq_rad_s, ddq_rad_s2, gravity=False,
                              threads=threads)  # fmt: skip

    @property
    def arm_friction_nm(self) -> FloatArray:
        """The arm joints' Coulomb friction (dof,), from the URDF's ``<dynamics
        friction>`` (Pinocchio's ``model.friction``; MuJoCo simulates it as each joint's
        ``frictionloss``)."""
        return np.asarray(self.model.friction, dtype=np.float64)[self.arm_idx_v].copy()

    @property
    def arm_damping_nm_s_rad(self) -> FloatArray:
        """The arm joints' viscous damping (dof,), from the URDF's ``<dynamics damping>``
        (Pinocchio's ``model.damping``; MuJoCo simulates it as each joint's ``damping``)."""
        return np.asarray(self.model.damping, dtype=np.float64)[self.arm_idx_v].copy()

    def arm_gravity_nm(self, q_rad: FloatArray, held_q: FloatArray | None = None) -> FloatArray:
        """The arm joints' columns (N, dof) of :meth:`gravity_nm` at arm configurations
        (N, dof), the held joints held, on the arm-only model."""
        return self._arm_rnea(held_q, q_rad)

    def _arm_rnea(
        self,
        held_q: FloatArray | None,
        q_rad: FloatArray,
        dq_rad_s: FloatArray | None = None,
        ddq_rad_s2: FloatArray | None = None,
        *,
        gravity: bool = True,
        threads: int = BATCH_THREADS,
    ) -> FloatArray:
        """The batched RNEA (N, dof) of the arm-only model (:meth:`_arm_model`) at arm
        states (N, dof) each, at rest where no velocity or acceleration is given, without
        gravity when ``gravity`` is False.

        The arm-only model has every joint but the arm's locked where it is held
        (Pinocchio's ``buildReducedModel``): the whole model's torques to about 1e-13 Nm,
        with the Panda's two finger joints gone from each pass (a quarter less work).
        """
        held = None if held_q is None else tuple(map(float, held_q))
        model, order = self._arm_model(held)
        if not gravity:
            if held not in self._weightless:
                weightless = model.copy()
                weightless.gravity.linear[:] = 0.0
                self._weightless[held] = weightless
            model = self._weightless[held]
        q = np.empty((model.nq, len(q_rad)))
        q[order] = np.asarray(q_rad).T
        v, a = np.zeros_like(q), np.zeros_like(q)
        if dq_rad_s is not None:
            v[order] = np.asarray(dq_rad_s).T
        if ddq_rad_s2 is not None:
            a[order] = np.asarray(ddq_rad_s2).T
        return np.ascontiguousarray(self._rnea(q, v, a, model, threads)[:, order])

    def _arm_model(self, held_q: tuple[float, ...] | None) -> tuple[Any, npt.NDArray[Any]]:
        """The model with every joint but the arm's locked (the held ones at ``held_q``,
        else their held positions; the rest where :meth:`full_q` holds them), and the
        index of each arm joint in its configuration (one per joint: revolute and
        prismatic only). Built once per ``held_q``."""
        if held_q not in self._arm_models:
            pin, model = self._pin, self.model
            template = self._held_template(held_q)
            arm_ids = {int(model.getJointId(name)) for name in self.arm.joint_names}
            locked = [j for j in range(1, model.njoints) if j not in arm_ids]
            reduced = pin.buildReducedModel(model, locked, template) if locked else model
            order = np.asarray([reduced.joints[reduced.getJointId(name)].idx_q
                                for name in self.arm.joint_names], dtype=np.int64)  # fmt: skip
            self._arm_models[held_q] = (reduced, order)
        return self._arm_models[held_q]

    def _rnea(self, full_q: FloatArray, full_v: FloatArray, full_a: FloatArray,
              model: Any = None, threads: int = BATCH_THREADS) -> FloatArray:  # fmt: skip
        """Pinocchio's batched RNEA of samples as columns on ``model`` (None: the whole
        one) on up to ``threads`` threads: (N, nv), a row per sample."""
        pin = self._pin
        model = self.model if model is None else model
        threads = max(1, min(threads, full_q.shape[1]))
        tau = pin.rneaInParallel(threads, pin.ModelPool(model, threads), full_q, full_v,
                                 full_a)  # fmt: skip
        # (nv, N); one sample comes back as a vector
        return np.ascontiguousarray(np.reshape(tau, (model.nv, full_q.shape[1])).T)

    def T_ee_base(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """Homogeneous transform (4, 4) of the end-effector frame in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q_arm_rad))
        return np.asarray(self.data.oMf[self.ee_frame_id].homogeneous, dtype=np.float64)

    def T_frame_base(self, frame: str, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """Homogeneous transform (4, 4) of any URDF frame (link) in the base frame."""
        pin = self._pin
        if not self.model.existFrame(frame):
            raise InputError(f"the URDF has no frame {frame!r}", path=str(self.arm.urdf_path))
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q_arm_rad))
        return np.asarray(self.data.oMf[self.model.getFrameId(frame)].homogeneous, np.float64)

    def ee_position(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """End-effector position (3,) in the base frame, metres."""
        return self.T_ee_base(q_arm_rad)[:3, 3].copy()

    def chain_poses(self, q_arm_rad: npt.ArrayLike) -> ChainPoses:
        """Forward kinematics of joint samples (N, >=dof) all at once: the end-effector
        frame's pose and the arm joints' origins, in the base frame.

        Pinocchio's Python API computes one configuration per call (3 to 30 us a sample
        from Python, with the reads of its results), so this composes the same transforms
        with numpy over all samples at once, from Pinocchio's own model: each joint's
        placement in its parent (``model.jointPlacements``), its type and axis,
        ``model.parents`` from the root to the end-effector frame's joint, and the
        frame's placement in that joint. A joint on that chain that is not an arm joint
        is held at its value in :meth:`full_q`. It agrees with Pinocchio to rounding
        (1e-15). A chain with a joint type other than revolute or prismatic (about x, y,
        z or any axis), or an arm joint off the chain, falls back to Pinocchio's
        per-sample loop (same result, slower)."""
        qs = np.atleast_2d(np.asarray(q_arm_rad, dtype=np.float64))[:, : self.dof]
        if self._chain is None:
            return self._chain_poses_loop(qs)
        n = len(qs)
        # samples on the last axis, so that every operation runs along them
        q_t = np.ascontiguousarray(qs.T)
        cos, sin = np.cos(q_t), np.sin(q_t)
        rotation = np.repeat(np.eye(3)[:, :, None], n, axis=2)  # (3, 3, n)
        translation = np.zeros((3, n))
        origins = np.empty((self.dof, 3, n))
        for joint in self._chain:
            # the parent's rotation times the joint's factors: (3, k, n), one product
            product = np.matmul(joint.factors, rotation)
            translation = translation + product[:, 0]
            if joint.kind == "R":
                c, s = cos[joint.column], sin[joint.column]
                rotation = np.empty((3, 3, n))
                np.multiply(c, product[:, 1], out=rotation[:, 0])
                rotation[:, 0] += s * product[:, 2]
                np.multiply(c, product[:, 2], out=rotation[:, 1])
                rotation[:, 1] -= s * product[:, 1]
                rotation[:, 2] = product[:, 3]
            elif joint.kind == "P":
                translation += q_t[joint.column] * product[:, 1]
                rotation = product[:, 2:5]
            else:
                rotation = product[:, 1:4]
            if joint.column >= 0:
                origins[joint.column] = translation
        return ChainPoses(
            ee_position_m=np.ascontiguousarray(translation.T),
            ee_rotation=np.ascontiguousarray(rotation.transpose(2, 0, 1)),
            joint_origin_m=np.ascontiguousarray(origins.transpose(2, 0, 1)),
        )

    def _chain_poses_loop(self, qs: FloatArray) -> ChainPoses:
        """:meth:`chain_poses` by Pinocchio, one sample per call."""
        pin = self._pin
        model, data, frame = self.model, self.data, self.ee_frame_id
        ids = [int(model.getJointId(name)) for name in self.arm.joint_names]
        n = len(qs)
        position, rotation = np.empty((n, 3)), np.empty((n, 3, 3))
        origins = np.empty((n, self.dof, 3))
        q = self._q_template.copy()
        for i, row in enumerate(qs):
            q[self.arm_idx_q] = row
            pin.forwardKinematics(model, data, q)  # the end-effector frame only, not all
            placement = pin.updateFramePlacement(model, data, frame)
            position[i], rotation[i] = placement.translation, placement.rotation
            for j, joint_id in enumerate(ids):
                origins[i, j] = data.oMi[joint_id].translation
        return ChainPoses(ee_position_m=position, ee_rotation=rotation, joint_origin_m=origins)

    def ee_positions(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """End-effector positions (N, 3) for joint samples (N, >=dof)
        (:meth:`chain_poses`)."""
        return self.chain_poses(q_arm_rad).ee_position_m

    def joint_positions(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """Positions (dof, 3) of the arm joints' origins in the base frame, metres."""
        pin = self._pin
        pin.forwardKinematics(self.model, self.data, self.full_q(q_arm_rad))
        ids = [self.model.getJointId(name) for name in self.arm.joint_names]
        return np.array([self.data.oMi[i].translation for i in ids], dtype=np.float64)

    def ee_jacobian(self, q_arm_rad: npt.ArrayLike) -> FloatArray:
        """Jacobian (6, dof) of the end-effector frame, world-aligned (linear; angular)."""
        pin = self._pin
        q = self.full_q(q_arm_rad)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(
            self.model, self.data, self.ee_frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return np.asarray(J[:, self.arm_idx_v], dtype=np.float64)

    def reach_m(self) -> float:
        """The arm's reach: the largest distance from its second joint (the shoulder) to
        the end-effector frame over the joints' range (a straight chain bounds it)."""
        joints = self.joint_positions(np.zeros(self.dof))
        chain = np.vstack([joints[1:], self.ee_position(np.zeros(self.dof))[None, :]])
        return float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))


CHAIN_TOLERANCE_M = 1e-4
"""How far a joint may sit from where another description of the same arm puts it (m)."""

CHAIN_TOLERANCE_RAD = 1e-4
"""How far it may be turned from it (rad)."""


def chain_difference(urdf_text: str, ref: ArmKinematics) -> str:
    """How the chain a URDF (``urdf_text``) gives the joints of ``ref``'s arm differs from
    ``ref``'s (that arm's own kinematics), or "" where it does not: each joint's type, its placement
    on the one before it (the first joint's mounting aside: the root the positions are
    reported in may differ), and the end-effector frame's on the last joint where the URDF
    has that frame. A description that names a built-in arm's joints but cannot be read
    whole here (its meshes are not installed) stands for the built-in only where this is
    ""; else its joints would be measured on another arm's chain, unsaid."""
    import pinocchio as pin  # lazy: start-up cost (as ArmKinematics)

    try:
        model = pin.buildModelFromXML(urdf_text)
    except (RuntimeError, ValueError) as exc:
        return f"Pinocchio cannot build it: {str(exc).strip().splitlines()[0]}"
    theirs, ours, arm = model, ref.model, ref.arm
    for k, name in enumerate(arm.joint_names):
        if not theirs.existJointName(name):
            return f"it has no joint {name}"
        a, b = theirs.getJointId(name), ours.getJointId(name)
        if theirs.joints[a].shortname() != ours.joints[b].shortname():
            return f"{name} is a {theirs.joints[a].shortname()}, not a {ours.joints[b].shortname()}"
        if k and (far := _apart(theirs.jointPlacements[a], ours.jointPlacements[b])):
            return f"{name} sits {far} from where the {arm.name}'s is"
    if theirs.existFrame(arm.ee_frame):
        mine = theirs.frames[theirs.getFrameId(arm.ee_frame)]
        other = ours.frames[ref.ee_frame_id]
        if mine.parentJoint != theirs.getJointId(arm.joint_names[-1]):
            return f"its {arm.ee_frame} is not on {arm.joint_names[-1]}"
        if far := _apart(mine.placement, other.placement):
            return f"its {arm.ee_frame} sits {far} from the {arm.name}'s"
    return ""


def _apart(a: Any, b: Any) -> str:
    """How far apart two placements (Pinocchio SE3) are, as text, or "" within tolerance."""
    import pinocchio as pin  # lazy: start-up cost (as ArmKinematics)

    gap_m = float(np.linalg.norm(a.translation - b.translation))
    turn_rad = float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))
    if gap_m <= CHAIN_TOLERANCE_M and turn_rad <= CHAIN_TOLERANCE_RAD:
        return ""
    return f"{gap_m * 1000:.1f} mm and {np.degrees(turn_rad):.1f} deg"
