"""Every command that reads files answers unusable input the same way: exit 2, the line
``labanrec: error: FILE: what is wrong`` (no traceback), the input untouched, no output."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from labanrec import robot
from labanrec.cli import main
from labanrec.io import mcapfile
from labanrec.io.mcapfile import RecordingWriter
from labanrec.io.ros2msg import SCHEMA_DIR
from tests.conftest import RECORDINGS
from tests.incli import run
from tests.test_annotate_cli import _bad_files, _write_joint_file

JOINT_STATE_MSG = (SCHEMA_DIR / "ros2msg" / "sensor_msgs__msg__JointState.msg").read_bytes()


def _more_bad_files(tmp_path: Path) -> dict[str, Path]:
    _, batch = mcapfile.read_joint_states(RECORDINGS / "angry.mcap")
    data = (RECORDINGS / "angry.mcap").read_bytes()
    files = {}
    files["wrong magic"] = tmp_path / "magic.mcap"
    files["wrong magic"].write_bytes(b"\x89MCAX0\r\n" + data[8:])
    huge = bytearray(data)
    summary = mcapfile.summary(RECORDINGS / "angry.mcap")
    first_chunk = min(index.chunk_start_offset for index in summary.chunk_indexes)
    struct.pack_into("<Q", huge, first_chunk + 1, 2**62)  # the first chunk claims 4 EiB
    files["huge record length"] = tmp_path / "huge.mcap"
    files["huge record length"].write_bytes(bytes(huge))
    inf = batch.position.copy()
    inf[50, 0] = np.inf
    files["infinite value"] = tmp_path / "inf.mcap"
    _write_joint_file(files["infinite value"], robot.JOINT_NAMES, inf, batch.stamps_ns)
    finger = batch.position.copy()
    finger[60, 7] = np.nan  # a finger, not an arm joint: the stages would hold it NaN
    files["NaN finger"] = tmp_path / "nan-finger.mcap"
    _write_joint_file(files["NaN finger"], robot.JOINT_NAMES, finger, batch.stamps_ns)
    files["unknown encoding"] = tmp_path / "protobuf.mcap"
    with RecordingWriter(files["unknown encoding"]) as writer:
        cid = writer.raw_channel("/joint_states", "protobuf", "sensor_msgs/msg/JointState",
                                 "protobuf", b"\x0a\x00")  # fmt: skip
        for k in range(100):
            writer.add_raw(cid, 1_000_000 * (k + 1), 1_000_000 * (k + 1), k, b"\x08\x01")
    files["schema does not match payload"] = tmp_path / "mismatch.mcap"
    with RecordingWriter(files["schema does not match payload"]) as writer:
        cid = writer.raw_channel("/joint_states", "cdr", "sensor_msgs/msg/JointState",
                                 "ros2msg", JOINT_STATE_MSG)  # fmt: skip
        for k in range(100):  # a std_msgs/String payload under the JointState schema
            writer.add_raw(cid, 1_000_000 * (k + 1), 1_000_000 * (k + 1), k,
                           b"\x00\x01\x00\x00\x06\x00\x00\x00hello\x00")  # fmt: skip
    return files


# `info` summarises a file from its summary section, like `ros2 bag info`; what is inside
# the messages is `labanrec doctor`'s to check. For these it answers 0. (The joint ranges
# it prints are read through the one checked reader, so a chunk whose record claims 4 EiB
# is refused by `info` as by every other command.)
INFO_READS_FINE = {
    "no JointState",
    "six joints",
    "NaN",
    "time backwards",
    "infinite value",
    "NaN finger",
}


def _argv(command: str, path: Path, out: Path) -> list[str]:
    return {
        "info": ["info", str(path)],
        "annotate": ["annotate", str(path), "-o", str(out)],
        "retime": ["retime", str(path), "--time", "sustained", "-o", str(out)],
        "replay": ["replay", str(path), "-o", str(out), "--quiet"],
    }[command]


@pytest.mark.parametrize("command", ["info", "annotate", "retime", "replay"])
def test_every_reader_refuses_bad_files_in_one_line(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    files = _bad_files(tmp_path) | _more_bad_files(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    for problem, path in files.items():
        before = path.read_bytes()
        code = main(_argv(command, path, out_dir / "out.mcap"))
        err = capsys.readouterr().err.strip()
        if command == "info" and problem in INFO_READS_FINE:
            assert code == 0 and not err, (problem, err)
            continue
        assert code == 2, (problem, err)
        assert len(err.splitlines()) == 1 and err.startswith(f"labanrec: error: {path}"), (
            problem,
            err,
        )
        assert "Traceback" not in err
        assert path.read_bytes() == before, problem
        assert list(out_dir.iterdir()) == [], (problem, list(out_dir.iterdir()))
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("size", [8, 9, 30])
def test_a_file_shorter_than_any_mcap_says_it_is_truncated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], size: int
) -> None:
    """A file cut to its first bytes (the magic, a few more) is named truncated, with its
    size (it read 'cannot read: Invalid argument': the reader's seek before its start)."""
    path = tmp_path / "cut.mcap"
    path.write_bytes((RECORDINGS / "shy.mcap").read_bytes()[:size])
    for argv in (["info", str(path)], ["annotate", str(path), "--no-write"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err == (f"labanrec: error: {path}: truncated MCAP file ({size} bytes: shorter "
                       "than any MCAP file's header and footer)"), err  # fmt: skip


def test_debug_shows_the_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = _more_bad_files(tmp_path)["wrong magic"]
    assert main(["--debug", "info", str(path)]) == 2
    assert "Traceback" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [
        ["record", "angry", "-o", "{out}", "--quiet"],
        ["replay", str(RECORDINGS / "angry.mcap"), "-o", "{out}", "--quiet"],
        ["annotate", str(RECORDINGS / "angry.mcap"), "-o", "{out}"],
        ["recover", str(RECORDINGS / "angry.mcap"), "-o", "{out}"],
        ["render", str(RECORDINGS / "angry.mcap"), "--fps", "2", "-o", "{out}.mp4", "--quiet"],
        ["plot", str(RECORDINGS / "angry.mcap"), "-o", "{out}.png"],
    ],
    ids=["record", "replay", "annotate", "recover", "render", "plot"],
)
def test_a_write_that_fails_is_one_line_and_leaves_nothing(tmp_path: Path, args: list[str]) -> None:
    """The file-size limit (RLIMIT_FSIZE, the operating system's own, here 16 KiB) fails
    the output's writes as a full disk would, on the caller's thread, the chunk writer's
    or ffmpeg's: exit 2, one line naming the output, no file and no temporary file left
    (a video short of frames was published as done before). Not here: ``view --save``,
    whose ``RecordingStream.save`` (rerun-sdk 0.47) hangs in about one run of three when
    its file cannot be written."""
    import resource

    from tests.incli import run

    out = tmp_path / "out"
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (16 * 1024, hard))
    try:
        ran = run(*[a.format(out=out) for a in args])
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert ran.returncode == 2, ran.stderr
    target = args[args.index("-o") + 1].format(out=out)
    line = ran.stderr.removesuffix("\n")
    assert "\n" not in line and line.startswith(f"labanrec: error: {target}: cannot write the ")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args",
    [
        ["export", str(RECORDINGS / "angry.mcap"), "--to", "csv", "-o", "{out}.csv"],
        ["export", str(RECORDINGS / "angry.mcap"), "--to", "rosbag2", "-o", "{out}"],
        ["plot", str(RECORDINGS / "angry.mcap"), "-o", "{out}.png"],
        ["study", "simulate", "-o", "{out}.csv"],
    ],
    ids=["export-csv", "export-rosbag2", "plot", "study-simulate"],
)
def test_an_output_in_a_folder_that_is_a_file_is_one_line(tmp_path: Path, args: list[str]) -> None:
    """An output whose folder is a file (or cannot be made): exit 2, one line naming the
    output, nothing written (each was an internal error, exit 3: the cleanup of a temporary
    file that was never made raised NotADirectoryError)."""
    from tests.incli import run

    parent = tmp_path / "a-file"
    parent.write_text("not a folder")
    out = parent / "out"
    ran = run(*[a.format(out=out) for a in args])
    assert ran.returncode == 2, ran.stderr
    line = ran.stderr.removesuffix("\n")
    assert "\n" not in line and line.startswith(f"labanrec: error: {parent}"), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]


def test_import_holds_unusable_fingers_open_where_the_stages_refuse_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A NaN finger is refused by the stages, naming the joint and the fix; the fix (the
    import) holds the fingers open, says so, and the stages read its output."""
    path = _more_bad_files(tmp_path)["NaN finger"]
    assert main(["annotate", str(path), "--no-write"]) == 2
    err = capsys.readouterr().err.strip()
    assert "non-finite position of panda_finger_joint1 (nan)" in err
    assert "labanrec import" in err
    out = tmp_path / "imported.mcap"
    assert main(["import", str(path), "-o", str(out)]) == 0
    record = mcapfile.read_metadata(out)["labanrec.import"]
    assert "finger_position" in record["derived"] and record["fingers_read_from"] is None
    assert main(["annotate", str(out), "--no-write"]) == 0


def _shy_with(tmp_path: Path, name: str, change: str) -> Path:
    """shy's joints in degrees ("degrees"), or joint 4 raised to touch its upper limit at
    its peak ("touching", within rounding) or to pass it by 0.02 rad in the middle of the
    take ("beyond")."""
    _, batch = mcapfile.read_joint_states(RECORDINGS / "shy.mcap")
    q = batch.position.copy()
    high = robot.PANDA_LIMITS.q_max_rad[3]
    if change == "degrees":
        q[:, :7] = np.degrees(q[:, :7])
    else:
        q[:, 3] += high - q[:, 3].max() + (0.02 if change == "beyond" else 0.0)
    path = tmp_path / name
    _write_joint_file(path, robot.JOINT_NAMES, q, batch.stamps_ns)
    return path


def test_a_log_outside_the_position_limits_is_refused_with_a_fix_that_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No motion of the arm leaves its position limits: annotate and retime refuse such a
    log (exit 2, nothing written) naming the joint and how far, replay's preflight names a
    fix, and the fix works: a log in degrees is imported with --degrees (then it reads as
    the take it is), a log that passes a limit for a while replays in the window named.
    A log that only touches a limit is read."""
    from labanrec.motion.stream import at_rest_around, limit_shares

    degrees = _shy_with(tmp_path, "degrees.mcap", "degrees")
    out = tmp_path / "out.mcap"
    assert main(["annotate", str(degrees), "--no-write"]) == 2
    assert (
        capsys.readouterr()
        .err.strip()
        .endswith(
            "panda_joint1 = +31.383222 rad, 28 rad above its limit +2.8973 at t = 0.000 s "
            f"(degrees, not radians? labanrec import {degrees} --degrees converts them)"
        )
    )
    assert main(["retime", str(degrees), "--speed", "0.5", "-o", str(out)]) == 2
    assert "the log leaves the position limits: panda_joint1" in capsys.readouterr().err
    assert not out.exists()
    assert main(["replay", str(degrees), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith(f"fix: the log's positions look like degrees: labanrec import {degrees} "
                        "--degrees converts them")  # fmt: skip
    radians = tmp_path / "radians.mcap"
    assert main(["import", str(degrees), "--degrees", "-o", str(radians)]) == 0
    assert mcapfile.read_metadata(radians)["labanrec.import"]["options"]["degrees"] is True
    assert main(["annotate", str(radians), "--no-write", "--expect", "shy"]) == 0

    beyond = _shy_with(tmp_path, "beyond.mcap", "beyond")
    capsys.readouterr()
    assert main(["annotate", str(beyond), "--no-write"]) == 2
    assert (
        capsys.readouterr()
        .err.strip()
        .endswith(
            "panda_joint4 = -0.058397 rad, 0.011 rad above its limit -0.0698 at t = 0.000 s "
            "(another arm's? give --robot; read as panda's)"
        )
    )
    assert main(["replay", str(beyond), "-o", str(out), "--quiet"]) == 1
    fix = capsys.readouterr().err.strip().split("replay a window inside them (")[1]
    window = fix.split(", checked to pass)")[0].split()
    assert main(["replay", str(beyond), "-o", str(out), "--quiet", *window]) == 0
    _, command = mcapfile.read_joint_states(out, "/joint_command")
    q = command.position
    assert np.all((q >= robot.PANDA_LIMITS.q_min_rad) & (q <= robot.PANDA_LIMITS.q_max_rad))
    assert max(limit_shares(at_rest_around(q)).values()) <= 1.0

    touching = _shy_with(tmp_path, "touching.mcap", "touching")
    assert main(["annotate", str(touching), "--no-write"]) == 0  # read and labelled
    # Its replay tracks the limit with a few µrad of overshoot: measured, it is read too.
    replayed = tmp_path / "touching.replay.mcap"
    assert main(["replay", str(touching), "-o", str(replayed), "--quiet", "--until", "7"]) == 0
    _, measured = mcapfile.read_joint_states(replayed)
    assert measured.position[:, 3].max() > robot.PANDA_LIMITS.q_max_rad[3]
    assert main(["annotate", str(replayed), "--no-write"]) == 0
    capsys.readouterr()
    # retime plans: the overshoot is set onto the limit first, and said; the plan is inside.
    retimed = tmp_path / "retimed.mcap"
    assert main(["retime", str(replayed), "--speed", "0.5", "-o", str(retimed)]) == 0
    overshoot = float(measured.position[:, 3].max() - robot.PANDA_LIMITS.q_max_rad[3])
    said = capsys.readouterr().out
    assert f"by up to {overshoot * 1e3:.3f} mrad (panda_joint4;" in said
    clamp = mcapfile.read_metadata(retimed)["labanrec.retime"]["limit_clamp"]
    assert clamp["joint"] == "panda_joint4"
    assert clamp["max_rad"] == pytest.approx(overshoot)
    assert clamp["samples"] == int(np.sum(np.any(
        (measured.position[:, :7] > robot.PANDA_LIMITS.q_max_rad)
        | (measured.position[:, :7] < robot.PANDA_LIMITS.q_min_rad), axis=1)))  # fmt: skip
    _, planned = mcapfile.read_joint_states(retimed)
    q = planned.position[:, :7]
    assert np.all((q >= robot.PANDA_LIMITS.q_min_rad) & (q <= robot.PANDA_LIMITS.q_max_rad))
    # Further than a measured overshoot (0.011 rad) is refused by retime too.
    assert main(["retime", str(beyond), "--speed", "0.5", "-o", str(out), "--force"]) == 2
    assert "0.011 rad above its limit -0.0698" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["retime", "replay"])
def test_limits_too_small_to_plan_with_are_one_line_not_an_internal_error(
    tmp_path: Path, command: str
) -> None:
    """A limits file of 1e-9 rad/s: Ruckig's binding raised a ValueError for its result
    code -101 (a timing longer than it can plan), reported as an internal error (exit 3).
    Now a refusal, one line naming the file, and nothing written."""
    limits = tmp_path / "tiny.yaml"
    limits.write_text("dq_max_rad_s: 1e-9\n")
    out = tmp_path / "out.mcap"
    extra = ["--speed", "0.5"] if command == "retime" else []
    ran = run(command, str(RECORDINGS / "happy.mcap"), "-o", str(out), "--robot", "panda",
              "--limits", str(limits), *extra)  # fmt: skip
    assert ran.returncode in (1, 2), ran.stderr
    assert "internal error" not in ran.stderr and len(ran.stderr.strip().splitlines()) == 1
    assert "happy.mcap" in ran.stderr and not out.exists()


@pytest.mark.parametrize(
    "args",
    [("retime", "{}", "--time", "sudden"), ("annotate", "{}"), ("replay", "{}"),
     ("recover", "{}"), ("study", "{}")],
    ids=lambda a: a[0],
)  # fmt: skip
@pytest.mark.parametrize("folder", [".", "/"])
def test_a_folder_without_a_name_is_refused_in_one_line(
    tmp_path: Path, args: tuple[str, ...], folder: str
) -> None:
    """``.`` or ``/`` as the input: the default output is named beside the input, and these
    have no name to put one beside (ValueError, exit 3). Now refused as a folder, exit 2,
    before anything is written."""
    ran = run(*(a.format(folder) for a in args), cwd=tmp_path)
    assert ran.returncode == 2, ran.stderr
    assert "is a folder" in ran.stderr and len(ran.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
