"""The whole replay command inside the Panda's limits, for every option combination.

The command is judged as a real Panda's controller judges it: the whole stream (every
phase, the safety stop's ramp included), by finite differences at 1 kHz, from rest to rest.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from labanrec import robot
from labanrec.errors import InputError
from labanrec.io.trajectory import load_trajectory
from labanrec.motion import playback
from labanrec.motion.playback import (
    DT_S,
    PlaybackSim,
    ReplayOptions,
    plan_replay,
    result_from,
    run_plan,
)
from labanrec.motion.replay import replay
from labanrec.motion.stream import at_rest_around, limit_shares

from .conftest import RECORDINGS
from .test_replay import assert_within_limits, logged_command

LIMITS_CHECK = Path("/work/shared/tools/limits-check.py")

FAR = (-2.2, 0.5, 1.0, -1.2, -1.0, 2.5, 0.0)

# (start offset, until, loops, return home, rate, from pose): the issue's failing cases
# and a covering set of the rest (every value of every option, most pairs of them).
COMBINATIONS = [
    (0.0, None, 1, False, 1.0, None),
    (0.0, 2.2, 1, True, 1.0, None),
    (0.0, None, 2, False, 1.0, None),
    (1.0, 3.0, 1, True, 1.0, None),
    (1.0, 3.0, 2, True, 0.5, FAR),
    (0.0, 2.2, 2, False, 0.7, FAR),
    (1.0, None, 1, False, 0.5, None),
    (0.5, 4.0, 3, True, 0.8, FAR),
    (2.0, 2.6, 2, True, 1.0, None),
]


def _options(case: tuple[object, ...]) -> ReplayOptions:
    offset, until, loops, home, rate, pose = case
    return ReplayOptions(start_offset_s=offset, until_s=until, loops=loops,  # type: ignore[arg-type]
                         return_home=home, rate=rate, from_pose_rad=pose)  # type: ignore[arg-type]  # fmt: skip


@pytest.mark.parametrize("name", ["happy", "sad"])
@pytest.mark.parametrize("case", COMBINATIONS, ids=lambda c: "-".join(map(str, c[:5])))
def test_every_option_combination_is_inside_the_limits(name: str, case: tuple[object, ...]) -> None:
    """Planned (as --dry-run plans it): continuous phases, the whole stream in the limits."""
    options = _options(case)
    plan = plan_replay(load_trajectory(RECORDINGS / f"{name}.mcap"), options)
    stream = plan.stream
    phases = stream.phases
    assert phases[0].first == 0 and np.allclose(stream.q_rad[0], plan.start_pose_rad)
    for before, after in itertools.pairwise(phases):
        assert before.last == after.first  # each phase starts where the last one ended
    names = [p.name for p in phases]
    assert names.count("move_to_start") == 1
    assert sum(n.startswith("playback") for n in names) == options.loops
    assert sum(n.startswith("return_to_start") for n in names) == options.loops - 1
    assert ("return_home" in names) == options.return_home
    assert phases[-1].last == len(stream.q_rad) - 1
    assert np.all(np.abs(stream.dq_rad_s[-1]) < 1e-6)  # the stream ends at rest
    if options.return_home:
        assert np.allclose(stream.q_rad[-1], plan.start_pose_rad, atol=1e-9)
    assert_within_limits(stream.q_rad)


@pytest.mark.parametrize(
    "options",
    [
        ReplayOptions(until_s=2.2, return_home=True),
        ReplayOptions(loops=2, until_s=2.5),
        ReplayOptions(start_offset_s=1.0, until_s=3.0, return_home=True),
    ],
    ids=["until-return-home", "loop-2", "offset-until-return-home"],
)
def test_the_issues_cases_replay_inside_the_limits(tmp_path: Path, options: ReplayOptions) -> None:
    """The measured failures of the issue: the logged /joint_command, read back, is inside."""
    out = tmp_path / "happy.replay.mcap"
    result = replay(RECORDINGS / "happy.mcap", out, options)
    assert result.completed, result.reason
    q_cmd = logged_command(out)
    assert len(q_cmd) == len(result.time_s)
    assert_within_limits(q_cmd)
    if options.return_home:
        assert np.allclose(q_cmd[-1], robot.HOME_Q_RAD, atol=1e-6)


def test_independent_limits_check_accepts_the_command(tmp_path: Path) -> None:
    """shared/tools/limits-check.py (rosbags, its own limits) finds every share <= 1."""
    if not LIMITS_CHECK.exists():
        pytest.skip("the shared limits checker is not on this machine")
    out = tmp_path / "shy.replay.mcap"
    replay(RECORDINGS / "shy.mcap", out, ReplayOptions(until_s=4.0, return_home=True))
    proc = subprocess.run([sys.executable, str(LIMITS_CHECK), str(out)], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "position     inside" in proc.stdout


def test_a_push_beyond_the_torque_limits_stops_the_replay() -> None:
    """Spring + damper + feed-forward + gravity are checked before each step: a push on the
    wrist (with a loose tracking tolerance) ends in a safety stop that says so, every
    applied torque inside the limits, the command continuing into the stop's ramp."""
    options = ReplayOptions(until_s=2.0, tracking_tolerance_rad=0.5)
    plan = plan_replay(load_trajectory(RECORDINGS / "shy.mcap"), options)
    sim = PlaybackSim(plan.start_pose_rad, plan.finger_m)
    sim.data.qfrc_applied[6] = 30.0  # someone pushes joint 7 (30 Nm, its limit is 12 Nm)
    phases, reason = run_plan(sim, plan, options)
    result = result_from(sim, plan, phases, reason, 1.0)
    assert not result.completed and reason.startswith("torque limit: panda_joint7")
    assert [p.name for p in result.phases][-1] == "safety_stop"
    stop = int(round(result.phases[-1].start_s / DT_S))
    applied = np.abs(result.effort_nm[:stop, :7])
    assert np.all(applied <= robot.PANDA_LIMITS.tau_max_nm + 1e-6)
    assert_within_limits(result.q_cmd_rad)


def _replayed(options: ReplayOptions, push_nm: float = 0.0) -> playback.ReplayResult:
    plan = plan_replay(load_trajectory(RECORDINGS / "shy.mcap"), options)
    sim = PlaybackSim(plan.start_pose_rad, plan.finger_m)
    sim.data.qfrc_applied[6] = push_nm
    phases, reason = run_plan(sim, plan, options)
    return result_from(sim, plan, phases, reason, 1.0)


@pytest.mark.parametrize("push_nm", [0.0, 30.0])
def test_the_simulation_ahead_of_the_checks_changes_nothing(
    monkeypatch: pytest.MonkeyPatch, push_nm: float
) -> None:
    """The native loop simulates blocks ahead of their checks; with no block ahead (one
    credit: each block simulated only once the last one is checked) the log is the same,
    bit for bit, completed or stopped (a push: blocks simulated past the stop are dropped,
    the ramp starts from the state before it)."""
    options = ReplayOptions(until_s=2.0, tracking_tolerance_rad=0.5)
    ahead = _replayed(options, push_nm)
    monkeypatch.setattr(playback, "AHEAD_STEPS", playback.BLOCK_STEPS)
    checked_first = _replayed(options, push_nm)
    assert ahead.completed == (push_nm == 0.0) and ahead.reason == checked_first.reason
    assert ahead.phases == checked_first.phases
    for name in ("q_rad", "dq_rad_s", "effort_nm", "q_cmd_rad", "tau_cmd_nm"):
        assert np.array_equal(getattr(ahead, name), getattr(checked_first, name)), name
    # Completed, the report's limit shares are the preflight's of the whole planned stream:
    # those of the logged command.
    logged = limit_shares(at_rest_around(ahead.q_cmd_rad))
    assert ahead.command["limit_shares"] == logged


@pytest.mark.parametrize("options", [
    ReplayOptions(loops=2, return_home=True, until_s=3.0),
    ReplayOptions(until_s=3.0, tracking_tolerance_rad=1e-5),  # a stop as the playback starts
])  # fmt: skip
def test_the_simulation_begun_while_the_plan_is_checked_changes_nothing(
    options: ReplayOptions,
) -> None:
    """replay_trajectory simulates the stream while its feed-forward is made, part by part,
    and the plan is checked (SimulationAhead): the result is the one of a plan checked
    first and run after, bit for bit, completed or stopped, and no worker is left."""
    trajectory = load_trajectory(RECORDINGS / "shy.mcap")
    ahead = playback.replay_trajectory(trajectory, options)
    plan = plan_replay(trajectory, options)
    assert len(plan.stream.q_rad) > 2 * playback.FEED_FORWARD_ROWS  # supplied in parts
    sim = PlaybackSim(plan.start_pose_rad, plan.finger_m)
    playback.check_collision_free(sim, plan, trajectory, options)
    phases, reason = run_plan(sim, plan, options)
    after = result_from(sim, plan, phases, reason, 1.0)
    assert ahead.completed == (options.tracking_tolerance_rad > 1e-3)
    assert ahead.reason == after.reason and ahead.phases == after.phases
    for name in ("q_rad", "dq_rad_s", "effort_nm", "q_cmd_rad", "dq_cmd_rad_s", "tau_cmd_nm"):
        assert np.array_equal(getattr(ahead, name), getattr(after, name)), name
    assert not [t for t in threading.enumerate() if t.name == "labanrec-native-loop"]


def test_a_refusal_after_the_simulation_began_stops_it_and_writes_nothing(
    tmp_path: Path,
) -> None:
    """The contact check comes after the simulation ahead has begun: a start pose in the
    floor is refused (as the input it is), the simulation is stopped and no log is left."""
    low = (0.0, 1.7, 0.0, -1.2, 0.0, 1.0, 0.8)  # the forearm in the floor
    with pytest.raises(InputError, match="--from-pose puts the arm in contact"):
        replay(RECORDINGS / "sad.mcap", tmp_path / "x.mcap", ReplayOptions(from_pose_rad=low))
    assert not [t for t in threading.enumerate() if t.name == "labanrec-native-loop"]
    assert not list(tmp_path.iterdir())


def test_the_planned_gravity_is_the_rnea_of_every_sample_to_a_milli_newton_metre() -> None:
    """feed_forward's gravity torque (the RNEA at every GRAVITY_EVERY-th commanded state,
    interpolated) is within 1e-3 Nm of the RNEA at every sample, over a whole stream with
    its Ruckig moves (jerk steps), and its feed-forward is the RNEA without gravity of
    every sample (with the rotor inertia and the URDF's viscous damping), exactly."""
    from labanrec.motion.stream import GRAVITY_EVERY, feed_forward
    from labanrec.robot.model import kinematics
    from labanrec.sim import scene

    assert GRAVITY_EVERY > 1
    plan = plan_replay(load_trajectory(RECORDINGS / "arc-like-hesitant.mcap"),
                       ReplayOptions(return_home=True))  # fmt: skip
    s = plan.stream
    ff, gravity = feed_forward(s.q_rad, s.dq_rad_s, s.ddq_rad_s2, plan.finger_m)
    kin = kinematics(plan.arm)
    arm_v = kin.arm_idx_v
    tau = kin.inverse_dynamics_nm(s.q_rad, s.dq_rad_s, s.ddq_rad_s2, plan.finger_m)[:, arm_v]
    exact = kin.gravity_nm(s.q_rad, plan.finger_m)[:, arm_v]
    assert np.max(np.abs(gravity - exact)) < 1e-3
    armature = scene.ARM_ARMATURE_KG_M2
    damping = kin.arm_damping_nm_s_rad * s.dq_rad_s
    np.testing.assert_allclose(ff, tau - exact + armature * s.ddq_rad_s2 + damping, rtol=0,
                               atol=1e-9)  # fmt: skip
    _, one_gravity = feed_forward(s.q_rad[:1], s.dq_rad_s[:1], s.ddq_rad_s2[:1], plan.finger_m)
    np.testing.assert_allclose(one_gravity, exact[:1], rtol=0, atol=1e-11)


def test_a_start_pose_at_the_limits_is_refused_and_one_with_room_stays_inside(
    tmp_path: Path,
) -> None:
    """A --from-pose on the position limits is refused, naming the joint and the room it
    needs (with --return-home the arm, brought to rest there, overshot joint 1's limit by
    0.1 mrad: the measured state left the limits, exit 0). A pose with that room, and back
    to it: the logged command and the measured joint states stay inside the limits, and
    the Ruckig moves land on the pose (a value past a limit by rounding, 1e-14 rad, is set
    onto it: onto_position_limits)."""
    from labanrec.errors import InputError
    from labanrec.io import mcapfile
    from labanrec.motion.stream import LIMIT_EPS, onto_position_limits

    lim = robot.PANDA_LIMITS
    with pytest.raises(InputError, match=r"--from-pose puts panda_joint1 0\.0000 rad from its"):
        replay(RECORDINGS / "angry.mcap", tmp_path / "x.mcap",
               ReplayOptions(from_pose_rad=tuple(map(float, lim.q_max_rad)), until_s=0.5,
                             return_home=True))  # fmt: skip
    assert not list(tmp_path.iterdir())
    pose = tuple(float(v) for v in lim.q_max_rad - playback.START_POSE_ROOM_RAD)
    out = tmp_path / "near_limits.mcap"
    replay(RECORDINGS / "angry.mcap", out, ReplayOptions(from_pose_rad=pose, until_s=0.5,
                                                         return_home=True))  # fmt: skip
    q = logged_command(out)
    assert np.all(q >= lim.q_min_rad) and np.all(q <= lim.q_max_rad)
    np.testing.assert_allclose(q[[0, -1]], [pose, pose], rtol=0, atol=1e-12)
    assert_within_limits(q)
    _, measured = mcapfile.read_joint_states(out)
    assert np.all(measured.position[:, :7] <= lim.q_max_rad)
    assert np.all(measured.position[:, :7] >= lim.q_min_rad)
    past = np.array([lim.q_max_rad + 1e-14, lim.q_max_rad + 2 * LIMIT_EPS])
    onto = onto_position_limits(past.copy(), lim)
    assert np.array_equal(onto[0], lim.q_max_rad) and np.array_equal(onto[1], past[1])


def test_a_stop_after_until_past_a_position_limit_names_a_quicker_stop() -> None:
    """Joint 1 cruising at 1.6 rad/s towards 2.885 rad (inside its 2.897 limit), cut at
    2.2 s by --until: the stop at 0.2 of the limits coasts past the position limit. The
    fix had named a window (--start-offset, --until), which the user had given; a slower
    --start-speed, the only one searched, makes the stop longer. Now it names the
    quicker stop that passes, checked."""
    from labanrec.io.trajectory import trajectory_from_arrays
    from labanrec.motion.playback import PreflightFailed

    dt = 1 / 250

    def ramp(v0: float, v1: float, duration_s: float) -> np.ndarray:
        s = np.arange(0.0, duration_s, dt) / duration_s
        return v0 + (v1 - v0) * (s - np.sin(2 * np.pi * s) / (2 * np.pi))

    v = np.concatenate([np.zeros(50), ramp(0, 1.6, 1.0), np.full(250, 1.6),
                        ramp(1.6, 0, 2 * 1.6 / 12.0), np.zeros(100)])  # fmt: skip
    q = np.tile(robot.HOME_Q_RAD, (len(v), 1))
    q[:, 0] = np.cumsum(v) * dt - np.sum(v) * dt + 2.885
    log = trajectory_from_arrays(np.arange(len(v)) * dt, q)
    with pytest.raises(PreflightFailed) as refused:
        plan_replay(log, ReplayOptions(until_s=2.2))
    assert "position" in str(refused.value) and "--start-offset" not in refused.value.fix
    assert "--until 2.2 --start-speed 0.4" in refused.value.fix, refused.value.fix
    plan = plan_replay(log, ReplayOptions(until_s=2.2, start_speed=0.4))
    assert plan.stream.q_rad[:, 0].max() < robot.panda().limits.q_max_rad[0]
