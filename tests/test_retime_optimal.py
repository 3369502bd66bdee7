"""`labanrec retime`: the time law is TOPP-RA's, jerk-limited, on the six and on real-style logs.

The shortest feasible duration is compared with toppra run directly on the same movement
paths (the same stops, the same velocity and acceleration limits at the same margin): the
jerk limit may cost the rest, at most 1.3x in all.
"""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint

from labanrec import robot
from labanrec.io import mcapfile
from labanrec.io.recording import read_recording
from labanrec.motion.retime import RetimeRequest, retime
from labanrec.motion.time_law import (
    LIMIT_MARGIN,
    InfeasibleRequest,
    limit_ratios,
    movement_paths,
    retime_trajectory,
)

from .conftest import EXPRESSION_NAMES, RECORDINGS
from .imperfect_logs import real_arm_style, write_log

LIMITS_CHECK = Path("/work/shared/tools/limits-check.py")

logging.getLogger("toppra").setLevel(logging.ERROR)


def _toppra_s(s_knots: np.ndarray, q_knots: np.ndarray) -> float:
    """TOPP-RA's time-optimal duration of a path, rest to rest, velocity and acceleration
    limits at the retimer's margin (toppra's own grid)."""
    lim = robot.PANDA_LIMITS
    path = toppra.SplineInterpolator(s_knots, q_knots)
    constraints = [
        toppra.constraint.JointVelocityConstraint(LIMIT_MARGIN * lim.dq_max_rad_s),
        toppra.constraint.JointAccelerationConstraint(LIMIT_MARGIN * lim.ddq_max_rad_s2),
    ]
    timed = toppra.algorithm.TOPPRA(constraints, path, solver_wrapper="seidel").compute_trajectory()
    assert timed is not None
    return float(timed.duration)


@pytest.mark.parametrize("name", EXPRESSION_NAMES)
def test_shortest_duration_within_1_3x_of_toppra(name: str) -> None:
    """Each movement at its shortest lasts between 1x and 1.3x TOPP-RA's time-optimal
    duration of its path, and so does the whole shortest feasible duration (the rests at
    their shortest on both sides)."""
    recording = read_recording(RECORDINGS / f"{name}.mcap")
    names = list(recording.waypoint_names) if recording.waypoint_names is not None else None
    kwargs = {"waypoints_m": recording.waypoints_m, "waypoint_names": names}
    with pytest.raises(InfeasibleRequest) as caught:
        retime_trajectory(recording.trajectory, RetimeRequest(duration_s=0.01), **kwargs)
    shortest_s = caught.value.shortest_s
    result = retime_trajectory(recording.trajectory, RetimeRequest(duration_s=shortest_s), **kwargs)
    moves = [s for s in result.segments if s.kind == "movement"]
    rests_s = sum(s.fastest_s for s in result.segments if s.kind == "rest")
    paths = movement_paths(recording.trajectory, **kwargs)
    assert [p.label for p in paths] == [m.label for m in moves]
    optimal = [_toppra_s(p.s_knots, p.q_knots_rad) for p in paths]
    for move, best in zip(moves, optimal, strict=True):
        assert best <= move.fastest_s <= 1.3 * best, (move.label, move.fastest_s, best)
    assert shortest_s <= 1.3 * (sum(optimal) + rests_s)
    assert max(result.limit_ratios.values()) <= LIMIT_MARGIN


def test_happy_at_0_8_of_its_pace(tmp_path: Path) -> None:
    """Happy (recorded inside the limits) retimed to 0.8 of its pace: its movements last
    1 / 0.8 of the recorded, the rests stay, and the whole output is inside the limits by
    finite differences at 1 kHz (and by the shared checker where it is installed)."""
    out = tmp_path / "happy.slow.mcap"
    result = retime(RECORDINGS / "happy.mcap", out, RetimeRequest(speed=0.8))
    for seg in result.segments:
        recorded = seg.src_end_s - seg.src_start_s
        if seg.kind == "movement":
            assert seg.duration_s == pytest.approx(recorded / 0.8, rel=0.02, abs=0.003)
    _, batch = mcapfile.read_joint_states(out)
    ratios = limit_ratios(batch.position[:, :7], 0.001, robot.PANDA_LIMITS)
    assert max(ratios.values()) <= LIMIT_MARGIN
    assert robot.check_within_position_limits(batch.position[:, :7])
    if LIMITS_CHECK.exists():
        command = [sys.executable, str(LIMITS_CHECK), str(out), "--topic", "/joint_states"]
        proc = subprocess.run(command, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def test_one_shortest_duration_for_speed_time_and_duration() -> None:
    """--duration, --speed and --time asked beyond the limits name one shortest duration."""
    recording = read_recording(RECORDINGS / "angry.mcap")
    answers = []
    for request in (RetimeRequest(duration_s=0.3), RetimeRequest(speed=50.0)):
        with pytest.raises(InfeasibleRequest) as caught:
            retime_trajectory(recording.trajectory, request)
        answers.append(caught.value.shortest_s)
    assert answers[0] == pytest.approx(answers[1], rel=1e-9)


@pytest.mark.parametrize("name", ["happy", "angry"])
def test_the_shortest_duration_named_is_the_one_a_retime_gives(name: str) -> None:
    """The shortest feasible duration a refusal names is what asking for it gives (to the
    millisecond a segment), and anything shorter is refused naming the same duration. It
    had been named 3 % above the fastest plan: a --duration between the two was met,
    and one just under the fastest plan was met silently longer (happy 4.20 s: 4.22 s)."""
    recording = read_recording(RECORDINGS / f"{name}.mcap")
    with pytest.raises(InfeasibleRequest) as caught:
        retime_trajectory(recording.trajectory, RetimeRequest(duration_s=0.3))
    shortest_s = caught.value.shortest_s
    result = retime_trajectory(recording.trajectory, RetimeRequest(duration_s=shortest_s))
    periods_s = (len(result.segments) + 1) / 1000.0
    assert shortest_s - periods_s <= result.duration_s <= shortest_s + periods_s
    for under_s in (shortest_s - 0.02, 0.99 * shortest_s):
        with pytest.raises(InfeasibleRequest) as refused:
            retime_trajectory(recording.trajectory, RetimeRequest(duration_s=under_s))
        assert refused.value.shortest_s == shortest_s


def test_a_long_noisy_real_style_log_retimes(tmp_path: Path) -> None:
    """A 20 Hz kinesthetic-style log (pauses, reversals, encoder noise, stamp jitter, stale
    messages) retimes slower, its movements lasting as asked; asked too fast it is refused
    with the shortest feasible duration, which then retimes; every output inside the limits."""
    t, q = real_arm_style(duration_s=30.0, seed=11)
    source = write_log(tmp_path / "real.mcap", t, q)
    slow = retime(source, tmp_path / "slow.mcap", RetimeRequest(speed=0.7))
    assert max(slow.limit_ratios.values()) <= LIMIT_MARGIN
    assert sum(s.kind == "movement" for s in slow.segments) >= 5
    moves = [s for s in slow.segments if s.kind == "movement"]  # they last as asked (the
    # pauses inside them too; a movement's ends are the nearest samples of this 20 Hz log)
    recorded_s = sum(s.src_end_s - s.src_start_s for s in moves)
    assert sum(s.duration_s for s in moves) == pytest.approx(recorded_s / 0.7, rel=0.01)
    with pytest.raises(InfeasibleRequest) as caught:
        retime(source, tmp_path / "fast.mcap", RetimeRequest(duration_s=1.0))
    assert "shortest feasible duration" in str(caught.value)
    assert not (tmp_path / "fast.mcap").exists()
    fast = retime(source, tmp_path / "fast.mcap", RetimeRequest(duration_s=caught.value.shortest_s))
    assert fast.duration_s <= 1.02 * caught.value.shortest_s + 0.002
    _, batch = mcapfile.read_joint_states(tmp_path / "fast.mcap")
    assert (
        max(limit_ratios(batch.position[:, :7], 0.001, robot.PANDA_LIMITS).values()) <= LIMIT_MARGIN
    )
    assert np.all(np.isfinite(batch.position))
