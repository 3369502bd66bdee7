"""``labanrec demo``, the main job, run once for this file: what it writes, and each of its
products checked as the stage's own tests would check it. The demo records the six
expressions as the shipped recordings were made (the first test: sample for sample the
same), so its replays are the shipped recordings' replays from the home pose, checked here
rather than simulated a second time."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun.chunk as rrc
import yaml

from labanrec import robot
from labanrec.cli import main
from labanrec.io import mcapfile
from labanrec.io.trajectory import load_trajectory
from labanrec.laban.annotate import annotate
from labanrec.motion.playback import DT_S
from tests import shipped
from tests.conftest import EXPRESSION_NAMES, RECORDINGS
from tests.test_replay import assert_within_limits, logged_command, read_command


@dataclass(frozen=True)
class DemoRun:
    folder: Path
    stdout: str


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> DemoRun:
    """``labanrec demo -o FOLDER --quiet --no-video`` (the video: tests/test_render.py)."""
    folder = tmp_path_factory.mktemp("demo")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["demo", "-o", str(folder), "--quiet", "--no-video"]) == 0
    return DemoRun(folder, out.getvalue())


def test_demo_writes_one_rrd_and_one_png(demo: DemoRun) -> None:
    rrd, png = demo.folder / "labanrec-demo.rrd", demo.folder / "labanrec-demo.png"
    assert f"rerun {rrd}" in demo.stdout and str(png) in demo.stdout
    goal = demo.folder / "shy.ros2-trajectory.yaml"  # the export for ros2_control (issue 13)
    assert f"ros2_control (a FollowJointTrajectory goal): {goal}" in demo.stdout
    assert yaml.safe_load(goal.read_text())["trajectory"]["points"]
    entities = {chunk.entity_path for chunk in rrc.RrdReader(rrd).stream()}
    assert {e.split("/")[1] for e in entities if e.count("/") >= 2} >= {
        "happy", "sad", "angry", "shy", "spoke-like-hesitant", "arc-like-hesitant", "shy_sudden"
    }  # fmt: skip
    assert png.stat().st_size > 100_000
    # A second run without --force refuses before any work, the figures included.
    before = sorted(p.name for p in demo.folder.iterdir())
    assert main(["demo", "-o", str(demo.folder), "--quiet"]) == 2
    assert sorted(p.name for p in demo.folder.iterdir()) == before


@pytest.mark.parametrize("name", EXPRESSION_NAMES)
def test_a_fresh_take_is_the_shipped_one(demo: DemoRun, name: str) -> None:
    """The Panda's takes are the shipped recordings, sample for sample: bit for bit where
    this MuJoCo is the one that recorded the take (angry, re-recorded last), else to
    rounding (a take recorded by MuJoCo 4.0.1 and made again by 4.2.0 differs by up to
    3e-15 rad, 7e-14 rad/s and 1e-12 Nm; an earlier labanrec's takes by as much)."""
    _, fresh = mcapfile.read_joint_states(demo.folder / f"{name}.mcap")
    _, shipped = mcapfile.read_joint_states(RECORDINGS / f"{name}.mcap")
    assert fresh.names == shipped.names
    assert np.array_equal(fresh.stamps_ns, shipped.stamps_ns)
    recorded_by = mcapfile.read_metadata(RECORDINGS / f"{name}.mcap")["labanrec.session"]
    same_engine = recorded_by["versions"]["mujoco"] == mujoco.__version__
    for field in ("position", "velocity", "effort"):
        ours, theirs = getattr(fresh, field), getattr(shipped, field)
        if name == "angry" and same_engine:
            assert np.array_equal(ours, theirs), field
        else:
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9, err_msg=field)


@pytest.mark.parametrize("name", EXPRESSION_NAMES)
def test_each_recording_replays_from_home(demo: DemoRun, name: str) -> None:
    """The replay from home (issue 12): completed; the move to start slow, the playback
    starting where it ends; the whole logged command inside the limits; tracking aligned
    and small; annotating the playback gives the recording's labels."""
    out = demo.folder / f"{name}.replay.mcap"
    meta = mcapfile.read_metadata(out)["labanrec.replay"]
    assert meta["result"] == "completed", meta["reason"]
    move, play = meta["phases"][0], meta["phases"][1]
    assert move["name"] == "move_to_start" and play["name"] == "playback"
    assert move["end_s"] == play["start_s"]
    n_move = int(round(move["end_s"] / DT_S))
    q_cmd = read_command(out)
    measured = load_trajectory(out)  # /joint_states: the measured state, each period
    assert len(measured.q_rad) == len(q_cmd)
    lim = robot.PANDA_LIMITS
    v = np.diff(np.vstack([robot.HOME_Q_RAD, q_cmd[:n_move]]), axis=0) / DT_S
    assert np.all(np.abs(v) <= 0.2 * lim.dq_max_rad_s + 1e-9)
    assert np.all(np.abs(measured.q_rad[n_move] - q_cmd[n_move]) < 0.01)
    assert_within_limits(q_cmd)
    if name == "angry":  # the shortest: the outside reader reads the same
        np.testing.assert_array_equal(logged_command(out), q_cmd)
    # Tracking, the measured and commanded state of the same instant (the targets).
    assert max(meta["tracking"]["rms_rad"]) < 0.1e-3
    assert max(meta["tracking"]["max_rad"]) < 0.5e-3
    # Annotating the replay log measures its playback, by the session's waypoints: the
    # recording's labels, and its check passes.
    replayed = annotate(out)
    assert replayed.window_s == (play["start_s"], play["end_s"])
    assert replayed.segmented_by == "waypoints" and replayed.passed
    assert replayed.label_values() == shipped.annotation(name).label_values()


def test_a_demo_interrupted_in_a_take_names_the_take_it_cut_short(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A take interrupted keeps what it recorded under its own name; the demo had said
    "interrupted" alone, and the short take then read as the expression (annotate: ok)."""
    from labanrec.cli import demo
    from labanrec.sim.record import RecordingInterrupted, RecordResult

    def cut_short(config: object) -> RecordResult:
        raise RecordingInterrupted(RecordResult(tmp_path / "d" / "happy.mcap", 5.0, 23.34, 10,
                                                False, 1.0))  # fmt: skip

    monkeypatch.setattr(demo, "record", cut_short)
    assert main(["demo", "-o", str(tmp_path / "d"), "--no-video"]) == 130
    err = capsys.readouterr().err
    assert f"{tmp_path / 'd' / 'happy.mcap'} holds 5.00 of its 23.34 s, cut short" in err, err
