"""`labanrec replay`: preflight, move to start, playback, safety stops, the replay log."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from labanrec import robot
from labanrec.errors import InputError
from labanrec.io import mcapfile
from labanrec.io.mcapfile import RecordingWriter
from labanrec.io.recording import read_recording
from labanrec.laban.annotate import annotate
from labanrec.laban.vocabulary import Time
from labanrec.motion.playback import DT_S, LoggedRows, PreflightFailed
from labanrec.motion.replay import ReplayOptions, replay
from labanrec.motion.replay_file import ReplayLogWriter
from labanrec.motion.retime import RetimeRequest, retime
from labanrec.motion.smoothing import DEVIATION_TOLERANCE_RAD
from labanrec.motion.stream import CHECK_SHARE, at_rest_around, limit_violations

from .conftest import RECORDINGS, SCHEMAS
from .incli import run


def _fd(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.diff(q, axis=0) / DT_S
    a = np.diff(v, axis=0) / DT_S
    return v, a, np.diff(a, axis=0) / DT_S


def logged_command(path: Path) -> np.ndarray:
    """The logged /joint_command read back with rosbags (an outside reader), 1 kHz."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == "/joint_command"]
        rows = [(t, reader.deserialize(raw, c.msgtype).position)
                for c, t, raw in reader.messages(connections=connections)]  # fmt: skip
    stamps = np.array([t for t, _ in rows])
    assert np.all(np.diff(stamps) == 1_000_000)  # every control period, none missing
    return np.array([p for _, p in rows])


def read_command(path: Path) -> np.ndarray:
    """The logged /joint_command read back with labanrec's own checked reader (as
    :func:`logged_command` reads it with rosbags, 40 times faster), 1 kHz."""
    stamps, command = mcapfile.read_joint_states(path, topic="/joint_command")
    assert np.all(np.diff(stamps) == 1_000_000)  # every control period, none missing
    return np.asarray(command.position)


def assert_within_limits(q_cmd: np.ndarray) -> None:
    """The whole command, from rest to rest, inside the limits (finite differences, 1 kHz)."""
    found = limit_violations(at_rest_around(q_cmd), robot.ARM_JOINT_NAMES, CHECK_SHARE)
    assert not found, [str(v) for v in found[:3]]


def test_replay_log_layout(tmp_path: Path) -> None:
    """The replay log has measured and commanded joints, phases and valid metadata."""
    out = tmp_path / "shy.replay.mcap"
    replay(RECORDINGS / "shy.mcap", out, ReplayOptions(return_home=True))
    found = mcapfile.summary(out)
    topics = {c.topic for c in found.channels.values()}
    assert {"/joint_states", "/joint_command", "/tf", "/tf_static", "/robot_description",
            "/labanrec/phases"} <= topics  # fmt: skip
    meta = mcapfile.read_metadata(out)
    schema = json.loads((SCHEMAS / "json" / "labanrec.replay.schema.json").read_text())
    jsonschema.validate(meta["labanrec.replay"], schema)
    phase_schema = json.loads((SCHEMAS / "json" / "labanrec.phase.schema.json").read_text())
    from mcap.reader import make_reader

    with open(out, "rb") as stream:
        phases = [json.loads(m.data) for _s, _c, m in
                  make_reader(stream).iter_messages(topics=["/labanrec/phases"])]  # fmt: skip
    for phase in phases:
        jsonschema.validate(phase, phase_schema)
    assert meta["labanrec.replay"]["result"] == "completed"
    names = [p["name"] for p in meta["labanrec.replay"]["phases"]]
    assert names == ["move_to_start", "playback", "return_home"]
    # The phases and the result as a ROS 2 log, read by rosbags (Rerun and Foxglove show it).
    from rosbags.highlevel import AnyReader

    with AnyReader([out]) as reader:
        connections = [c for c in reader.connections if c.topic == "/labanrec/log"]
        assert [c.msgtype for c in connections] == ["rcl_interfaces/msg/Log"]
        texts = [reader.deserialize(raw, c.msgtype).msg
                 for c, _t, raw in reader.messages(connections=connections)]  # fmt: skip
    assert [t.split(" ")[0] for t in texts] == [*names, "replay"]
    assert texts[-1] == "replay completed"
    _times, command = mcapfile.read_joint_states(out, "/joint_command")
    assert command.names == robot.ARM_JOINT_NAMES and len(command) > 1000


def test_far_start_is_reached_without_a_jump(tmp_path: Path) -> None:
    """From a pose far from the log's start, the move is smooth and inside the limits."""
    far = (-2.2, 0.5, 1.0, -1.2, -1.0, 2.5, 0.0)
    result = replay(
        RECORDINGS / "sad.mcap", tmp_path / "far.mcap", ReplayOptions(from_pose_rad=far)
    )
    assert result.completed
    n = int(round(result.phases[0].end_s / DT_S))
    v, a, _ = _fd(np.vstack([far, result.q_rad[:n, :7]]))
    assert np.all(np.abs(v) < 0.3 * robot.PANDA_LIMITS.dq_max_rad_s)
    assert np.all(np.abs(a) < robot.PANDA_LIMITS.ddq_max_rad_s2)


def _write(path: Path, q: np.ndarray, stamps_ns: np.ndarray) -> Path:
    with RecordingWriter(path) as writer:
        writer.write_joint_states("/joint_states", stamps_ns, robot.JOINT_NAMES, q)
    return path


def _source() -> tuple[np.ndarray, np.ndarray]:
    _, batch = mcapfile.read_joint_states(RECORDINGS / "sad.mcap")
    return batch.position.copy(), batch.stamps_ns.copy()


@pytest.mark.parametrize("quantity", ["position", "velocity", "acceleration"])
def test_violations_are_refused_with_a_fix_that_works(tmp_path: Path, quantity: str) -> None:
    """A motion beyond the limits is refused with a report and a fix; the fix replays."""
    q, stamps = _source()
    if quantity == "position":
        r = np.clip((stamps - stamps[0]) / 1e9 / 8.0, 0, 1)
        q[:, 0] += 3.5 * (3 * r**2 - 2 * r**3)  # smoothly past joint 1's limit
    elif quantity == "velocity":
        stamps = stamps // 8
    else:
        t = (stamps - stamps[0]) / 1e9
        q[:, 0] += 0.05 * np.sin(2 * np.pi * 3 * t) * ((t > 5) & (t < 6))  # 18 rad/s^2
    path = _write(tmp_path / f"{quantity}.mcap", q, stamps)
    with pytest.raises(PreflightFailed) as info:
        replay(path, tmp_path / "out.mcap")
    assert quantity in {v.quantity for v in info.value.violations}
    assert not (tmp_path / "out.mcap").exists()
    if quantity == "position":
        assert "--until" in info.value.fix
        return
    assert "--rate" in info.value.fix
    rate = float(info.value.fix.split("--rate ")[1].split()[0])
    result = replay(path, None, ReplayOptions(rate=rate, dry_run=True))
    assert result.dry_run and result.command["limit_shares"]["acceleration"] <= CHECK_SHARE
    # Widened to pass, the command still lies within the tolerance of the log.
    assert max(result.command["smoothing"]["deviation_rad"]) <= DEVIATION_TOLERANCE_RAD
    # Near the fastest that passes: 0.05 faster is refused (or the log's own pace).
    faster = round(rate + 0.05, 2)
    if faster < 1.0:
        with pytest.raises(PreflightFailed):
            replay(path, None, ReplayOptions(rate=faster, dry_run=True))


def test_a_log_too_fast_to_tell_from_noise_is_refused_with_a_retiming_that_replays(
    tmp_path: Path,
) -> None:
    """Sad at 100 Hz with its stamps a hundredth apart (its 6.5 s in 65 ms at 10 kHz): at
    1 kHz its motion reads as noise, and the smoothing that noise needs passed 290 mrad
    from the log; the preflight accepted it (and, at the --rate its refusal named, the
    replay ran another motion). It is refused (exit 1) naming a retiming, and the retimed
    take replays inside the limits and the tolerance."""
    from labanrec.motion.playback import OffTheLog
    from labanrec.motion.retime import RetimeRequest, retime
    from labanrec.motion.smoothing import NOISE_DEVIATION_SIGMAS

    q, stamps = _source()
    fast = _write(tmp_path / "fast.mcap", q[::10], stamps[0] + (stamps[::10] - stamps[0]) // 100)
    for rate in (1.0, 0.05):
        with pytest.raises(OffTheLog) as refused:
            replay(fast, None, ReplayOptions(rate=rate, dry_run=True))
        assert "mrad from the log on panda_joint" in str(refused.value)
    fix = refused.value.fix
    assert fix.startswith(f"labanrec retime {fast} --speed ") and fix.endswith(
        "-o SLOW.mcap, then replay SLOW.mcap (checked to pass)"), fix  # fmt: skip
    speed = float(fix.split("--speed ")[1].split()[0])
    slow = tmp_path / "slow.mcap"
    retime(fast, slow, RetimeRequest(speed=speed))
    result = replay(slow, tmp_path / "slow.replay.mcap", ReplayOptions())
    smoothing = result.command["smoothing"]
    allowed = DEVIATION_TOLERANCE_RAD + NOISE_DEVIATION_SIGMAS * max(smoothing["noise_rad"])
    assert max(smoothing["deviation_rad"]) <= allowed
    assert_within_limits(read_command(tmp_path / "slow.replay.mcap"))
    # A 0.5 rad jump in a log (no rate replays it) names the same kind of fix, which works
    # (it named 'retime --speed 0.5', which the retimer refused: 'largest feasible 0.27').
    cut = slice(0, 3000)
    jump = q[cut].copy()
    jump[1500:, 0] += 0.5
    jumpy = _write(tmp_path / "jump.mcap", jump, stamps[cut])
    with pytest.raises(OffTheLog) as refused:
        replay(jumpy, None, ReplayOptions(dry_run=True))
    speed = float(refused.value.fix.split("--speed ")[1].split()[0])
    retime(jumpy, tmp_path / "jump.slow.mcap", RetimeRequest(speed=speed))
    assert replay(tmp_path / "jump.slow.mcap", None, ReplayOptions(dry_run=True)).dry_run


def test_a_replay_longer_than_its_memory_is_refused_with_windows_that_fit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A replay whose command would not fit in the memory it may take (--max-memory, else
    what the machine has) is refused before it plans (exit 2, one line, nothing written),
    naming windows of the log that fit; each window replays in that memory, inside the
    limits. Where the log also needs a slower --rate, the fix names the rate with its
    first window, checked to pass, and that replays in that memory too."""
    from labanrec.cli.app import main
    from labanrec.errors import InputError

    shy, out = RECORDINGS / "shy.mcap", tmp_path / "out.mcap"
    assert main(["replay", str(shy), "-o", str(out), "--max-memory", "0.02", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "0.02 GB allowed (--max-memory)" in err, err
    assert not out.exists()
    first = err.split("each fits: labanrec replay ")[1].split(",")[0].split()[1:]
    second = err.split(", then ")[1].split(",")[0].split()
    for window in (first, second):
        out.unlink(missing_ok=True)
        args = ["replay", str(shy), "-o", str(out), "--max-memory", "0.02", "--quiet"]
        assert main([*args, *window]) == 0, capsys.readouterr().err
        assert_within_limits(read_command(out))
    # The windows keep the user's other options, so each runs as written (they had been
    # sized for --rate 0.5 --loop 2 and named without them: another replay, in more memory)
    asked = ["--max-memory", "0.02", "--rate", "0.5", "--loop", "2", "--return-home"]
    assert main(["replay", str(shy), *asked, "--dry-run", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    first = err.split("each fits: labanrec replay ")[1].split(",")[0].split()[1:]
    assert set(asked) <= set(first), first
    assert main(["replay", str(shy), *first, "--dry-run", "--quiet"]) == 0
    capsys.readouterr()
    with pytest.raises(InputError, match="--max-memory must be > 0"):
        ReplayOptions(memory_bytes=0)
    out.unlink()
    for bad in ("-1", "nan", "inf"):  # one line, exit 2 (NaN and inf were an internal error)
        assert main(["replay", str(shy), "-o", str(out), "--max-memory", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"labanrec: error: --max-memory must be a number of GB > 0 (got {bad})"
        assert not out.exists()

    # Sad eight times as fast, there and back three times (11 s): a slower rate is needed,
    # whose whole command would not fit in 25 MB, where the whole at its own pace does.
    q, stamps = _source()
    step = int(np.median(np.diff(stamps))) // 8
    there_and_back = np.vstack([q, q[::-1]] * 3)
    fast = _write(tmp_path / "fast.mcap", there_and_back,
                  stamps[0] + step * np.arange(len(there_and_back)))  # fmt: skip
    budget = ReplayOptions(memory_bytes=25_000_000)
    with pytest.raises(PreflightFailed) as info:  # planned whole at 1x: the limits refuse it
        replay(fast, tmp_path / "fast.out.mcap", budget)
    fix = info.value.fix
    assert "(checked to pass; the whole log at that rate needs more memory" in fix, fix
    rate = float(fix.split("--rate ")[1].split()[0])
    until = float(fix.split("--until ")[1].split()[0])
    result = replay(fast, tmp_path / "fast.out.mcap",
                    ReplayOptions(rate=rate, until_s=until, memory_bytes=25_000_000))  # fmt: skip
    assert result.completed
    assert_within_limits(read_command(tmp_path / "fast.out.mcap"))


def test_a_command_widened_beyond_the_tolerance_is_refused() -> None:
    """A 5 Hz wobble of 20 mrad on joint 1 for a second: smoothing it within the limits
    takes a 30 ms Gaussian and leaves the command 7 mrad from the log, beyond the 5 mrad
    the smoothing may take. Refused with a --rate (it was planned), whose command lies
    within the tolerance."""
    from labanrec.io.trajectory import trajectory_from_arrays
    from labanrec.motion.playback import playback_command

    q, stamps = _source()
    t = (stamps - stamps[0]) / 1e9
    q[:, 0] += 0.02 * np.sin(2 * np.pi * 5 * t) * ((t > 5) & (t < 6))
    wobble = trajectory_from_arrays(t, q[:, :7], finger_m=q[:, 7:])
    with pytest.raises(PreflightFailed) as info:
        playback_command(wobble, ReplayOptions())
    rate = float(info.value.fix.split("--rate ")[1].split()[0])
    slower = playback_command(wobble, ReplayOptions(rate=rate))
    assert max(slower.smoothing.deviation_rad) <= DEVIATION_TOLERANCE_RAD


def _into_the_floor(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """A log that leans the arm forward into the floor, smoothly, from t = 3 s."""
    q, stamps = _source()
    t = (stamps - stamps[0]) / 1e9
    ramp = np.clip((t - 3.0) / 2.0, 0, 1)
    q[:, 1] += 0.9 * (3 * ramp**2 - 2 * ramp**3)
    q[:, 3] += 0.6 * (3 * ramp**2 - 2 * ramp**3)
    return _write(tmp_path / "floor.mcap", q, stamps), t


def test_a_rate_fix_says_the_contact_the_log_then_makes(tmp_path: Path) -> None:
    """A log too fast at 5-6 s (18 rad/s^2) that then leans into the floor: the --rate the
    refusal names is inside the limits, and the fix says the log's motion would then
    collide and which window does not; that window at that rate replays (it named the
    rate "checked to pass", and that replay was refused for the contact)."""
    q, stamps = _source()
    t = (stamps - stamps[0]) / 1e9
    lean = 3 * np.clip((t - 3.0) / 2.0, 0, 1) ** 2 - 2 * np.clip((t - 3.0) / 2.0, 0, 1) ** 3
    q[:, 1] += 0.9 * lean  # into the floor from 3 s, as _into_the_floor
    q[:, 3] += 0.6 * lean
    q[:, 0] += 0.05 * np.sin(2 * np.pi * 3 * t) * ((t > 1) & (t < 2))
    path = _write(tmp_path / "fast-floor.mcap", q, stamps)
    with pytest.raises(PreflightFailed) as info:
        replay(path, None, ReplayOptions(dry_run=True))
    fix = info.value.fix
    assert "(inside the limits; at that rate the log's motion would collide at" in fix, fix
    rate = float(fix.split("--rate ")[1].split()[0])
    until = float(fix.split("--until ")[1].split(")")[0])
    result = replay(path, None, ReplayOptions(rate=rate, until_s=until, dry_run=True))
    assert result.dry_run


def test_a_torque_refusal_names_one_fix_each_candidate_checked_for_its_torques() -> None:
    """Fingers 20 m open (millimetres read as metres, set here past the readers' check)
    give torques beyond the limits at any rate: the rate search had checked each rate's
    playback limits only, named it 'inside the limits', then found the torques refused at
    it and quoted that refusal, with its own fix, nested 95 deep (32 kB). Now each rate is
    planned whole, torques checked, and the refusal names one fix."""
    from dataclasses import replace

    from labanrec.motion.playback import plan_replay

    trajectory = read_recording(RECORDINGS / "shy.mcap").trajectory
    cut = trajectory.time_s <= 2.5
    bad = replace(trajectory, time_s=trajectory.time_s[cut], q_rad=trajectory.q_rad[cut],
                  finger_m=np.full((int(cut.sum()), 2), 20.0))  # fmt: skip
    with pytest.raises(PreflightFailed) as info:
        plan_replay(bad, ReplayOptions())
    text = str(info.value)
    assert "torque" in text and text.count("fix:") == 1 and len(text) < 600, text
    assert "inside the limits" not in text.split("fix:")[1], text


def test_a_move_too_fast_for_the_torques_names_a_slower_start_speed_that_passes() -> None:
    """A start pose with the arm stretched out and --start-speed 0.9: the move to the
    start needs 85.9 Nm on joint 2. The refusal had searched --rate (which does not change
    the moves) for 49 s, quoted each rate's own refusal (15 kB), and ended in a retiming
    checked with the default options that was refused with the user's. It now names the
    --start-speed that passes, with the user's other options, checked; a --rate fix keeps
    the other options too."""
    pose = "2.896,1.7618,2.896,-0.0708,2.896,3.7515,2.896"
    source = RECORDINGS / "sad.mcap"
    refused = run("replay", str(source), "--from-pose", pose, "--start-speed", "0.9",
                  "--dry-run")  # fmt: skip
    err = refused.stderr.strip()
    assert refused.returncode == 1, err
    assert "panda_joint2: torque" in err and err.count("fix:") == 1, err
    fix = err.split("fix: ")[1]
    assert fix.startswith(f"labanrec replay {source} --start-speed ") and fix.endswith(
        "(the moves to the start and back slower; checked to pass)"), fix  # fmt: skip
    assert f"--from-pose {pose}" in fix
    assert run(*fix.split(" (")[0].split()[1:], "--dry-run").returncode == 0
    angry = RECORDINGS / "angry.mcap"
    window = ["--start-offset", "1", "--until", "5", "--loop", "2", "--return-home"]
    refused = run("replay", str(angry), "--rate", "2.5", *window, "--dry-run")
    assert refused.returncode == 1
    # The bound is named as the share of the limit it is ("beyond its limit 13.5" had been
    # said of joint 1's 15 rad/s^2).
    assert ", 0.9 of its limit " in refused.stderr and "beyond its limit" not in refused.stderr
    fix = refused.stderr.strip().split("fix: ")[1]
    assert fix.startswith(f"labanrec replay {angry} --rate ") and fix.endswith(
        f"{' '.join(window)} (checked to pass)"), fix  # fmt: skip
    assert run(*fix.split(" (")[0].split()[1:], "--dry-run").returncode == 0


def test_a_log_into_the_floor_is_refused_before_anything_moves(tmp_path: Path) -> None:
    """The preflight looks for contacts in the whole command: the log's own motion into the
    floor is refused (exit 1, nothing written) at its log time, and the ``--until`` the
    error names replays, its stop included, inside the limits and without contact."""
    path, t = _into_the_floor(tmp_path)
    out = tmp_path / "floor.replay.mcap"
    proc = run("replay", str(path), "-o", str(out), "--quiet")
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "the log's motion would collide at" in proc.stderr and "floor" in proc.stderr
    assert not out.exists() and not list(tmp_path.glob("*.tmp*"))
    contact_s = float(proc.stderr.split("would collide at ")[1].split()[0])
    assert 3.0 < contact_s < t[-1]
    until = proc.stderr.split("--until ")[1].split(")")[0]
    assert float(until) < contact_s
    proc = run("replay", str(path), "-o", str(out), "--quiet", "--until", until)
    assert proc.returncode == 0, proc.stderr
    assert_within_limits(read_command(out))
    assert mcapfile.read_metadata(out)["labanrec.replay"]["result"] == "completed"


def test_collision_stops_with_the_log_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The run's own contact check, the net under the preflight's (switched off here, as
    for a contact between the samples it looks at): the arm driven into the floor stops
    smoothly, exit 1, the log written up to the stop."""
    from labanrec.motion import playback

    monkeypatch.setattr(playback, "check_collision_free", lambda *args: None)
    path, t = _into_the_floor(tmp_path)
    out, live = tmp_path / "floor.replay.mcap", tmp_path / "floor.rrd"
    proc = run("replay", str(path), "-o", str(out), "--quiet", "--rerun-save", str(live))
    assert proc.returncode == 1, proc.stderr
    assert "collision" in proc.stderr and "Traceback" not in proc.stderr
    meta = mcapfile.read_metadata(out)["labanrec.replay"]
    assert meta["result"] == "stopped" and "collision" in meta["reason"]
    assert meta["phases"][-1]["name"] == "safety_stop"
    from rosbags.highlevel import AnyReader

    with AnyReader([out]) as reader:
        connections = [c for c in reader.connections if c.topic == "/labanrec/log"]
        last = [reader.deserialize(raw, c.msgtype)
                for c, _t, raw in reader.messages(connections=connections)][-1]  # fmt: skip
    assert last.level == 40 and last.msg.startswith("replay stopped: collision")
    times, batch = mcapfile.read_joint_states(out)
    assert (times[-1] - times[0]) / 1e9 < 2.9 + t[-1]  # stopped before the end
    v = np.abs(batch.velocity[-1, :7])
    assert np.all(v < 1e-2)  # at rest at the end of the log
    assert_within_limits(logged_command(out))  # the stop's ramp joins the command smoothly
    # The live stream is kept and holds every step the log does, the stop's ramp included.
    import rerun.chunk as rrc

    streamed = sum(c.num_rows for c in rrc.RrdReader(live).stream()
                   if c.entity_path == "/floor/plots/joints/panda_joint2")  # fmt: skip
    assert streamed == len(batch)


def test_slow_log_is_interpolated_smoothly(tmp_path: Path) -> None:
    """A 20 Hz log replays: the 1 kHz command is smooth and tracked."""
    q, stamps = _source()
    pick = np.arange(0, len(q), 50)
    path = _write(tmp_path / "20hz.mcap", q[pick], stamps[pick])
    result = replay(path, tmp_path / "20hz.replay.mcap")
    assert result.completed
    assert_within_limits(result.q_cmd_rad)
    assert max(result.tracking["max_rad"]) < 0.5e-3
    assert max(result.command["smoothing"]["deviation_rad"]) < 5e-3


def test_the_end_effector_tracking_maximum_is_the_largest_of_the_playback() -> None:
    """The end effector's tracking error is looked at about 2000 instants spread over the
    playback and where the joints' errors are largest: its maximum is the one over every
    playback row (computed here in full), its RMS within a tenth of the full one."""
    from labanrec.io.trajectory import load_trajectory
    from labanrec.motion.playback import replay_trajectory
    from labanrec.robot.model import kinematics

    result = replay_trajectory(load_trajectory(RECORDINGS / "sad.mcap"), ReplayOptions())
    (play,) = [p for p in result.phases if p.name == "playback"]
    rows = slice(int(round(play.start_s / 1e-3)), int(round(play.end_s / 1e-3)))
    kin = kinematics()
    off_m = kin.ee_positions(result.q_rad[rows, :7]) - kin.ee_positions(result.q_cmd_rad[rows])
    error_mm = 1000 * np.linalg.norm(off_m, axis=1)
    assert len(error_mm) > 2000
    assert result.tracking["ee_max_mm"] == pytest.approx(float(np.max(error_mm)), rel=1e-9)
    full_rms = float(np.sqrt(np.mean(error_mm**2)))
    assert result.tracking["ee_rms_mm"] == pytest.approx(full_rms, rel=0.1)


def test_options(tmp_path: Path) -> None:
    """--start-offset/--until cut the log, --rate stretches it, --loop repeats it."""
    full = replay(RECORDINGS / "angry.mcap", None, ReplayOptions())
    part = replay(RECORDINGS / "angry.mcap", None, ReplayOptions(start_offset_s=1.0, until_s=4.0))
    slow = replay(RECORDINGS / "angry.mcap", None, ReplayOptions(rate=0.5, until_s=3.0))
    loops = replay(RECORDINGS / "angry.mcap", None, ReplayOptions(loops=2, until_s=3.0))
    play = lambda r: next(p for p in r.phases if p.name.startswith("playback"))  # noqa: E731
    assert abs((play(part).end_s - play(part).start_s) - 3.0) < 0.01
    assert abs((play(slow).end_s - play(slow).start_s) - 6.0) < 0.01
    assert [p.name for p in loops.phases] == ["move_to_start", "playback_1", "return_to_start_1",
                                               "playback_2", "come_to_rest"]  # fmt: skip
    for r in (full, part, slow, loops):
        assert_within_limits(r.q_cmd_rad)
    assert full.completed and part.completed and slow.completed and loops.completed
    dry = replay(RECORDINGS / "angry.mcap", tmp_path / "dry.mcap", ReplayOptions(dry_run=True))
    assert dry.dry_run and not (tmp_path / "dry.mcap").exists()


def test_bad_input_and_options(tmp_path: Path) -> None:
    """Unusable files and options exit 2 with one line and leave nothing behind."""
    bad = tmp_path / "bad.mcap"
    bad.write_text("nope")
    cases = [
        [str(bad)],
        [str(RECORDINGS / "shy.mcap"), "--rate", "0"],
        [str(RECORDINGS / "shy.mcap"), "--from-pose", "1,2,3"],
        [str(RECORDINGS / "shy.mcap"), "--start-offset", "999"],
        [str(RECORDINGS / "shy.mcap"), "--loop", "0"],
    ]
    for args in cases:
        out = tmp_path / "out.mcap"
        proc = run("replay", *args, "-o", str(out), "--quiet")
        assert proc.returncode == 2, (args, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
        assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]


def test_a_start_pose_in_contact_is_refused(tmp_path: Path) -> None:
    """A --from-pose with the forearm in the floor is the user's input in contact: refused
    before anything moves, naming the contact and the fix (exit 2; it had been 'the move
    to start would collide at 0.00 s into it', exit 1, no fix). One just out of the floor
    replays."""
    low = (0.0, 1.7, 0.0, -1.2, 0.0, 1.0, 0.8)  # the forearm in the floor
    with pytest.raises(
        InputError,
        match=r"--from-pose puts the arm in contact \(contact "
        r"between world and panda_link5 \(floor\)\): give a pose out of contact",
    ):
        replay(RECORDINGS / "sad.mcap", tmp_path / "x.mcap", ReplayOptions(from_pose_rad=low))
    assert not (tmp_path / "x.mcap").exists()
    above = (0.0, 1.2, 0.0, -1.0, 0.0, 1.0, 0.8)
    replay(RECORDINGS / "sad.mcap", tmp_path / "x.mcap",
           ReplayOptions(from_pose_rad=above, dry_run=True))  # fmt: skip


def test_log_written_as_it_runs_holds_the_result_and_nothing_is_left_on_failure(
    tmp_path: Path,
) -> None:
    """The log streamed while the replay runs holds exactly the rows of the result; an
    interrupt mid-run, or a write that fails on the log's worker, leaves no file behind."""
    out = tmp_path / "angry.replay.mcap"
    blocks: list[int] = []
    result = replay(RECORDINGS / "angry.mcap", out,
                    on_chunk=lambda t, _q, _qc: blocks.append(len(t)))  # fmt: skip
    assert len(blocks) > 10  # written block by block, not at the end
    stamps, states = mcapfile.read_joint_states(out, "/joint_states")
    np.testing.assert_array_equal(stamps, np.round(result.time_s * 1e9).astype(np.int64))
    np.testing.assert_array_equal(states.position, result.q_rad)
    np.testing.assert_array_equal(states.velocity, result.dq_rad_s)
    np.testing.assert_array_equal(states.effort, result.effort_nm)
    _, command = mcapfile.read_joint_states(out, "/joint_command")
    np.testing.assert_array_equal(command.position, result.q_cmd_rad)
    np.testing.assert_array_equal(command.effort, result.tau_cmd_nm)

    def interrupt(t: np.ndarray, _q: np.ndarray, _qc: np.ndarray) -> None:
        if t[0] > 2.0:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        replay(RECORDINGS / "angry.mcap", tmp_path / "cut.mcap", on_chunk=interrupt)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]

    recording = read_recording(RECORDINGS / "angry.mcap")
    log = ReplayLogWriter(recording, tmp_path / "broken.mcap", ReplayOptions(), force=False)
    with pytest.raises(ValueError, match="wrong argument size"), log:
        two = np.zeros((3, 2))  # two columns where the arm has nine: the worker's error
        log.rows(LoggedRows(0, two, two, two, two, two, two))
        log.finish(result)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_a_retimed_take_replays_with_the_effort_its_retiming_asked_for(tmp_path: Path) -> None:
    """Angry retimed Sustained, then replayed: the replay log carries the retiming's record
    (its expected Effort), so annotating the log checks it against Sustained, and passes,
    instead of against the take's own Sudden."""
    retimed = tmp_path / "angry.sustained.mcap"
    retime(RECORDINGS / "angry.mcap", retimed, RetimeRequest(time=Time.SUSTAINED))
    out = tmp_path / "angry.sustained.replay.mcap"
    replay(retimed, out)
    meta = mcapfile.read_metadata(out)
    assert meta["labanrec.retime"] == mcapfile.read_metadata(retimed)["labanrec.retime"]
    assert meta["labanrec.session"]["expression"]["effort"]["time"] == "sudden"
    checked = annotate(out)
    assert checked.labels["time"].value == "sustained"
    assert checked.passed, checked.violations


@pytest.mark.parametrize(
    ("options", "error"),
    [
        (
            {"tracking_tolerance_rad": float("nan")},
            "--tracking-tolerance must be a number of rad > 0",
        ),
        ({"tracking_tolerance_rad": -1.0}, "--tracking-tolerance must be a number of rad > 0"),
        ({"start_tolerance_rad": 0.0}, "--start-tolerance must be a number of rad > 0"),
        ({"until_s": float("inf")}, "--until must be a finite time in s"),
    ],
)
def test_options_no_replay_can_keep_are_refused(options: dict[str, float], error: str) -> None:
    """A NaN tolerance passed every check (the dry run said ok; the real run simulated it
    all, then failed writing its record: 'not JSON-encodable'); a negative one stopped the
    arm 'beyond -1.0 rad'; --until inf was said to be before the start."""
    from labanrec.errors import InputError

    with pytest.raises(InputError, match=re.escape(error)):
        ReplayOptions(**options)  # type: ignore[arg-type]


def test_a_stop_request_brings_the_arm_to_rest_and_keeps_the_log(tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM while a replay simulates (``labanrec replay`` calls
    ``request_stop``; exit 130): the block running ends, the stop's ramp brings the arm to
    rest, and the log is written up to its end, inside the limits (an interrupted replay
    left no log). Before the simulation starts a request is refused: the caller interrupts
    the planning instead."""
    from labanrec.motion.playback import INTERRUPTED, request_stop

    assert not request_stop()
    asked: list[float] = []

    def progress(done_s: float, total_s: float) -> None:
        if done_s > 3.0 and not asked:
            asked.append(done_s)
            assert request_stop()

    out = tmp_path / "stopped.mcap"
    result = replay(RECORDINGS / "sad.mcap", out, ReplayOptions(loops=2), progress=progress)
    assert not result.completed and result.reason == INTERRUPTED
    assert [p.name for p in result.phases][-1] == "safety_stop"
    assert asked[0] < result.duration_s < asked[0] + 1.5  # a block, then the ramp and hold
    meta = mcapfile.read_metadata(out)["labanrec.replay"]
    assert meta["result"] == "stopped" and meta["reason"] == INTERRUPTED
    assert_within_limits(read_command(out))
    assert not request_stop()  # done: nothing is simulating


def test_a_fix_reads_the_file_as_the_command_did(tmp_path: Path) -> None:
    """A refused replay of joints on another topic, read as a named arm: the fix it names
    carries --topic and --robot (it had named ``labanrec replay FILE --rate ...`` alone:
    read as the file's own arm, from the file's own JointState topic), and that fix
    replays it."""
    q, stamps = _source()
    fast = tmp_path / "my arm.mcap"  # a space: the fix quotes the path, as a shell needs
    with RecordingWriter(fast) as writer:
        writer.write_joint_states("/arm/joint_states", stamps // 8, robot.JOINT_NAMES, q)
    ran = run("replay", str(fast), "--topic", "/arm/joint_states", "--robot=panda", "--dry-run")
    assert ran.returncode == 1, ran.stderr
    named = f"fix: labanrec replay '{fast}' --topic /arm/joint_states --robot=panda --rate "
    assert named in ran.stderr, ran.stderr
    fix = shlex.split(ran.stderr.split("fix: labanrec ")[1].split(" (checked")[0])
    assert run(*fix, "--dry-run").returncode == 0
    # Without those options the fix is the library's own.
    from labanrec.cli.app import _fixes_reading_as_given

    text = f"fix: labanrec replay '{fast}' --rate 0.5 (checked to pass)"
    assert _fixes_reading_as_given(text, str(fast), ["replay", str(fast)]) == text
    assert _fixes_reading_as_given(text, str(fast), ["replay", str(fast), "--robot", "fr3"]) == (
        f"fix: labanrec replay '{fast}' --robot fr3 --rate 0.5 (checked to pass)")  # fmt: skip


def test_a_safety_stop_ends_the_progress_as_stopped_and_tells_error_from_tolerance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tracking tolerance angry at 1.5x exceeds: exit 1, the progress line says stopped
    (it had said "done, 3.47 of 7.60 s"), and the error is printed with the digits that
    tell it from the tolerance (it had read "0.0001 rad beyond 0.0001 rad")."""
    import re

    from labanrec.cli.app import main

    out = tmp_path / "stopped.mcap"
    args = ["replay", str(RECORDINGS / "angry.mcap"), "-o", str(out), "--rate", "1.5",
            "--tracking-tolerance", "1e-4"]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "replay angry: stopped at" in err and ": done," not in err, err
    said = re.search(r"tracking error ([0-9.]+) mrad beyond the tolerance ([0-9.]+) mrad", err)
    assert said and float(said[1]) > float(said[2]) == 0.1, err


def test_a_stop_that_would_make_contact_names_a_quicker_stop_that_does_not(
    tmp_path: Path,
) -> None:
    """A log swinging joints 4 and 6 through a self-contact, cut by --until 2.5 just
    before it: the stop at 0.2 of the limits coasts on into the contact (the finger on
    link 2). The refusal had named no fix; it names the quicker stop that keeps clear,
    checked, and that replays."""
    from dataclasses import replace as replaced

    from labanrec.errors import CheckFailed

    from .imperfect_logs import write_log

    t = np.arange(0.0, 4.6 + 1e-9, 0.01)
    s = np.clip((t - 0.3) / 4.0, 0.0, 1.0)
    home = robot.HOME_Q_RAD
    q = home + (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * np.array([0, 0, 0, -0.7, 0, -1.5, 0])
    log = write_log(tmp_path / "collide.mcap", t, q)
    options = ReplayOptions(until_s=2.5, rate=1.3, dry_run=True)
    with pytest.raises(CheckFailed, match="the come to rest would collide") as refused:
        replay(log, None, options)
    fixed = re.search(r"--start-speed ([0-9.]+) \(the moves and stops quicker", str(refused.value))
    assert fixed, refused.value
    quicker = replaced(options, start_speed=float(fixed[1]), dry_run=False)
    replay(log, tmp_path / "x.mcap", quicker)
    assert_within_limits(read_command(tmp_path / "x.mcap"))


def test_an_interrupt_as_the_log_writer_starts_leaves_no_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C landing as the replay log's worker thread starts (Thread.start waits for it)
    had left the log's empty temporary file behind (1 run in 20 interrupted after 1 s)."""
    import threading

    from labanrec.io.recording import read_recording
    from labanrec.motion.replay_file import ReplayLogWriter

    def interrupted(self: threading.Thread) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(threading.Thread, "start", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ReplayLogWriter(read_recording(RECORDINGS / "shy.mcap"), tmp_path / "out.mcap",
                        ReplayOptions(), force=False)  # fmt: skip
    assert list(tmp_path.iterdir()) == []


def test_a_window_with_nothing_to_play_says_why() -> None:
    """A start at shy's last sample had read "--start-offset 14.343 s is past the log's end
    (14.343 s)": the end is printed to the digits that show it."""
    from labanrec.errors import InputError
    from labanrec.io.trajectory import load_trajectory
    from labanrec.motion.playback import plan_replay

    shy = load_trajectory(RECORDINGS / "shy.mcap")
    end = float(shy.time_s[-1])
    with pytest.raises(InputError, match=rf"at or past the log's end \({end:.9g} s\)"):
        plan_replay(shy, ReplayOptions(start_offset_s=round(end, 3)))
