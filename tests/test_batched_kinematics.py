"""ArmKinematics.chain_poses (forward kinematics of many samples in numpy) against
Pinocchio's own forward kinematics, one configuration per call, on every built-in arm,
the toy URDF arm and a Panda URDF edited to carry every joint type the batch handles
(revolute and prismatic about x, y, z and unaligned axes), and one with a planar joint on the
chain (the per-sample fallback)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from labanrec.robot.arm import Arm
from labanrec.robot.arms import BUILTIN_ARMS, arm_from_urdf_text, builtin_arm, load_arm
from labanrec.robot.kinematics import ArmKinematics

DATA = Path(__file__).parent / "data"
TOLERANCE = 1e-12

# joint -> (type, axis) in the edited Panda URDF
EDITS = {
    "panda_joint2": ("revolute", "1 0 0"),
    "panda_joint3": ("revolute", "0.48 0.6 0.64"),
    "panda_joint4": ("revolute", "0 1 0"),
    "panda_joint5": ("prismatic", "0 0 1"),
    "panda_joint6": ("prismatic", "0.6 0 -0.8"),
    "panda_joint7": ("prismatic", "0 1 0"),
}


def _edited_panda() -> Arm:
    text = builtin_arm("panda").urdf_text
    for name, (kind, axis) in EDITS.items():
        pattern = rf'(<joint name="{name}" type=")revolute(">.*?<axis xyz=")[^"]*(")'
        text, count = re.subn(pattern, rf"\g<1>{kind}\g<2>{axis}\g<3>", text, flags=re.S)
        assert count == 1, name
    return arm_from_urdf_text(text, source="edited panda", ee_frame="panda_hand_tcp")


def _planar_panda() -> Arm:
    """The Panda with a planar joint (not one of the arm's: held at its neutral value) on
    the chain to the end effector, a joint type the batch does not compose: the
    per-sample Pinocchio loop computes the poses instead."""
    text, count = re.subn(r'(<joint name="panda_joint8" type=")fixed(">)', r"\g<1>planar\g<2>",
                          builtin_arm("panda").urdf_text)  # fmt: skip
    assert count == 1
    return arm_from_urdf_text(text, source="planar panda", ee_frame="panda_hand_tcp")


def _arm(name: str) -> Arm:
    if name == "planar-panda":
        return _planar_panda()
    if name == "toy6":
        return load_arm(DATA / "toy6.urdf", limits_file=DATA / "toy6.yaml")
    if name == "edited-panda":
        return _edited_panda()
    return builtin_arm(name)


ARMS = (*BUILTIN_ARMS, "toy6", "edited-panda", "planar-panda")


def _samples(arm: Arm, seed: int) -> np.ndarray:
    """Random samples inside the limits, and the limits themselves (each end, mixed)."""
    lo, hi = np.asarray(arm.limits.q_min_rad), np.asarray(arm.limits.q_max_rad)
    rng = np.random.default_rng(seed)
    inside = rng.uniform(lo, hi, size=(300, arm.dof))
    corners = np.where(rng.integers(0, 2, size=(20, arm.dof)).astype(bool), lo, hi)
    return np.vstack([inside, lo, hi, corners, np.asarray(arm.home_q_rad)])


def _pinocchio(kin: ArmKinematics, qs: np.ndarray) -> tuple[np.ndarray, ...]:
    """The poses by Pinocchio, one configuration per call, on a data of its own."""
    model = kin.model
    data = model.createData()
    ids = [model.getJointId(name) for name in kin.arm.joint_names]
    position, rotation = np.empty((len(qs), 3)), np.empty((len(qs), 3, 3))
    origins = np.empty((len(qs), kin.dof, 3))
    for i, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, kin.full_q(q))
        position[i] = data.oMf[kin.ee_frame_id].translation
        rotation[i] = data.oMf[kin.ee_frame_id].rotation
        origins[i] = [data.oMi[j].translation for j in ids]
    return position, rotation, origins


@pytest.mark.parametrize("name", ARMS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batched_poses_equal_pinocchio(name: str, seed: int) -> None:
    kin = ArmKinematics(_arm(name))
    qs = _samples(kin.arm, seed)
    poses = kin.chain_poses(qs)
    position, rotation, origins = _pinocchio(kin, qs)
    assert poses.ee_position_m.shape == (len(qs), 3)
    assert poses.ee_rotation.shape == (len(qs), 3, 3)
    assert poses.joint_origin_m.shape == (len(qs), kin.dof, 3)
    np.testing.assert_allclose(poses.ee_position_m, position, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(poses.ee_rotation, rotation, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(poses.joint_origin_m, origins, rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(kin.ee_positions(qs), position, rtol=0, atol=TOLERANCE)
    # the samples move the arm: a wrong axis or placement could not pass unnoticed
    assert np.ptp(position, axis=0).min() > 0.05


def test_edited_panda_has_every_joint_type() -> None:
    kin = ArmKinematics(_edited_panda())
    kinds = {kin.model.joints[kin.model.getJointId(n)].shortname() for n in kin.arm.joint_names}
    assert kinds == {
        "JointModelRZ",
        "JointModelRX",
        "JointModelRY",
        "JointModelRevoluteUnaligned",
        "JointModelPZ",
        "JointModelPrismaticUnaligned",
        "JointModelPY",
    }


def test_planar_panda_has_a_planar_joint_on_the_chain() -> None:
    kin = ArmKinematics(_planar_panda())
    frame = kin.model.frames[kin.ee_frame_id]
    chain, joint = [], int(frame.parentJoint)
    while joint:
        chain.append(kin.model.joints[joint].shortname())
        joint = int(kin.model.parents[joint])
    assert "JointModelPlanar" in chain and kin.dof == 7


def test_wider_samples_and_one_sample() -> None:
    """Columns past dof are ignored (as by ee_positions), one sample is a batch of one."""
    kin = ArmKinematics(builtin_arm("panda"))
    qs = _samples(kin.arm, 3)
    wide = np.hstack([qs, np.full((len(qs), 2), 0.04)])
    np.testing.assert_array_equal(kin.chain_poses(wide).ee_position_m,
                                  kin.chain_poses(qs).ee_position_m)  # fmt: skip
    one = kin.chain_poses(qs[0])
    np.testing.assert_allclose(one.ee_position_m[0], kin.ee_position(qs[0]), rtol=0, atol=TOLERANCE)
    np.testing.assert_allclose(one.joint_origin_m[0], kin.joint_positions(qs[0]), rtol=0,
                               atol=TOLERANCE)  # fmt: skip
    assert kin.chain_poses(np.empty((0, kin.dof))).ee_position_m.shape == (0, 3)


@pytest.mark.parametrize("name", sorted(BUILTIN_ARMS))
def test_the_arm_only_inverse_dynamics_are_the_whole_models(name: str) -> None:
    """arm_motion_torque_nm and arm_gravity_nm (the held joints locked out of the model)
    give the arm joints' columns of the whole model's RNEA less its gravity, and of its
    gravity, the held joints held where asked (not at their default opening) and at rest."""
    arm = builtin_arm(name)
    kin = ArmKinematics(arm)
    rng = np.random.default_rng(3)
    q = arm.home_q_rad + 0.3 * rng.standard_normal((50, arm.dof))
    dq, ddq = rng.standard_normal((50, arm.dof)), 3.0 * rng.standard_normal((50, arm.dof))
    held = np.array([0.4 * value + 0.005 for _, value in arm.held_joints])
    for held_q in (held if len(held) else None, None):
        whole = kin.inverse_dynamics_nm(q, dq, ddq, held_q)[:, kin.arm_idx_v]
        at_rest = kin.gravity_nm(q, held_q)[:, kin.arm_idx_v]
        motion = kin.arm_motion_torque_nm(q, dq, ddq, held_q)
        np.testing.assert_allclose(motion, whole - at_rest, rtol=0, atol=1e-11)
        np.testing.assert_allclose(kin.arm_gravity_nm(q, held_q), at_rest, rtol=0, atol=1e-11)
    if len(held):  # the opening counts: the whole model at another one differs
        other = kin.inverse_dynamics_nm(q, dq, ddq, None) - kin.gravity_nm(q, None)
        mismatch = kin.arm_motion_torque_nm(q, dq, ddq, held) - other[:, kin.arm_idx_v]
        assert np.max(np.abs(mismatch)) > 1e-6


@pytest.mark.parametrize("name", sorted(BUILTIN_ARMS))
def test_the_friction_the_feed_forward_cancels_is_the_one_mujoco_simulates(name: str) -> None:
    """arm_friction_nm and arm_damping_nm_s_rad (Pinocchio's, from the URDF) are MuJoCo's
    frictionloss and damping of the same joints; the feed-forward adds both against the
    commanded velocity (the xArm 7's 1 Nm and 2-10 Nm s/rad; the Panda's 0.003 Nm s/rad),
    and the replay's arm keeps the joint's own damping beside the controller's D gain."""
    from labanrec.motion.playback import PlaybackSim, impedance_gains
    from labanrec.motion.stream import FRICTION_VELOCITY_RAD_S, feed_forward
    from labanrec.sim import scene

    arm = builtin_arm(name)
    kin = ArmKinematics(arm)
    model, ids = scene.build_model([], arm=arm)
    arm_dofs = list(ids.arm_qpos)
    np.testing.assert_array_equal(kin.arm_friction_nm, model.dof_frictionloss[arm_dofs])
    np.testing.assert_array_equal(kin.arm_damping_nm_s_rad, model.dof_damping[arm_dofs])
    held_m = np.array([value for _, value in arm.held_joints])
    sim = PlaybackSim(arm.home_q_rad, held_m, arm)
    _, kd = impedance_gains(arm)
    np.testing.assert_allclose(sim.model.dof_damping[sim.arm_joints],
                               kin.arm_damping_nm_s_rad + kd, rtol=0, atol=1e-12)  # fmt: skip
    rng = np.random.default_rng(5)
    q = arm.home_q_rad + 0.2 * rng.standard_normal((20, arm.dof))
    dq, ddq = 0.05 * rng.standard_normal((20, arm.dof)), rng.standard_normal((20, arm.dof))
    held = np.array([value for _, value in arm.held_joints])
    ff, _ = feed_forward(q, dq, ddq, held, arm)
    plain = kin.arm_motion_torque_nm(q, dq, ddq, held if len(held) else None)
    plain += scene.ARM_ARMATURE_KG_M2 * ddq
    expected = kin.arm_friction_nm * np.tanh(dq / FRICTION_VELOCITY_RAD_S)
    expected += kin.arm_damping_nm_s_rad * dq
    np.testing.assert_allclose(ff - plain, expected, rtol=0, atol=1e-12)
    assert np.any(kin.arm_friction_nm) == (name == "xarm7")
    assert np.any(kin.arm_damping_nm_s_rad) == (name != "ur5")
