"""The virtual hand's plan encodes the Effort settings."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from labanrec.laban.expressions import BUILTIN_EXPRESSIONS
from labanrec.sim.teaching import TEACHING_TABLE, plan_hand
from tests.conftest import RECORDINGS

DT = 0.001


def _speed(plan) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.linalg.norm(np.diff(plan.position_m, axis=0), axis=1) / DT


def _movement_slices(plan):  # type: ignore[no-untyped-def]
    return [
        slice(int(round(e.start_s / DT)), int(round(e.end_s / DT)))
        for e in plan.events
        if e.kind == "movement"
    ]


def test_plan_passes_waypoints_in_order() -> None:
    """The hand rests at A, B, C and A in this order."""
    for e in BUILTIN_EXPRESSIONS.values():
        plan = plan_hand(e, dt_s=DT, seed=0)
        rests = [ev for ev in plan.events if ev.kind == "waypoint"]
        assert [r.label for r in rests] == ["A", "B", "C", "A"]
        for rest, point in zip(rests, e.waypoints_m, strict=True):
            i = int(round(rest.start_s / DT)) + 10
            assert np.linalg.norm(plan.position_m[i] - point) < 0.01


def test_sudden_is_faster_than_sustained() -> None:
    """Sudden movements are shorter and faster than Sustained ones."""
    happy = plan_hand(BUILTIN_EXPRESSIONS["angry"], dt_s=DT)
    shy = plan_hand(BUILTIN_EXPRESSIONS["shy"], dt_s=DT)
    d_sudden = [s.stop - s.start for s in _movement_slices(happy)]
    d_sustained = [s.stop - s.start for s in _movement_slices(shy)]
    for sudden, sustained in zip(d_sudden, d_sustained, strict=True):
        assert sudden * 2.5 < sustained
    assert _speed(happy).max() > 2 * _speed(shy).max()


def test_direct_is_straight_and_indirect_curved() -> None:
    """Direct movements stay on the chord; Indirect ones bulge by the table's height (a
    share of the chord, split into arcs of at most ``indirect_arc_chord_m``)."""
    for name, straight in (("shy", True), ("happy", False)):
        plan = plan_hand(BUILTIN_EXPRESSIONS[name], dt_s=DT, seed=0)
        for sl in _movement_slices(plan):
            path = plan.position_m[sl]
            a, b = path[0], path[-1]
            u = (b - a) / np.linalg.norm(b - a)
            off = path - a
            dist = np.linalg.norm(off - np.outer(off @ u, u), axis=1).max()
            if straight:
                assert dist < 0.01
            else:
                chord_m = float(np.linalg.norm(b - a))
                arcs = np.ceil(chord_m / TEACHING_TABLE.indirect_arc_chord_m)
                height_m = TEACHING_TABLE.indirect_bulge_ratio * chord_m / arcs
                assert abs(dist - height_m) < 0.015


def test_indirect_is_as_curved_with_waypoints_far_apart() -> None:
    """An Indirect movement between waypoints far apart weaves across its chord: its
    straightness stays well on the Indirect side (one arc of the same height would be
    nearly straight over 0.5 m and more), its deviation never above the arc height."""
    happy = BUILTIN_EXPRESSIONS["happy"]
    for params in ((0.55, 0.80, 0.55), (0.8, 0.55, 0.8), (0.08, 0.9, 0.3), (0.5, 0.52, 0.5)):
        plan = plan_hand(replace(happy, line_params=params), dt_s=DT, seed=0)
        for sl in _movement_slices(plan):
            path = plan.position_m[sl]
            chord_m = float(np.linalg.norm(path[-1] - path[0]))
            length_m = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
            assert chord_m / length_m < 0.8, (params, chord_m, chord_m / length_m)
            u = (path[-1] - path[0]) / chord_m
            off = path - path[0]
            dist = np.linalg.norm(off - np.outer(off @ u, u), axis=1).max()
            most_m = TEACHING_TABLE.indirect_bulge_ratio * TEACHING_TABLE.indirect_arc_chord_m
            assert dist < most_m + 0.015


def test_free_has_via_point_speed_minima_and_bound_has_one_peak() -> None:
    """Free movements slow down at each via point; Bound movements are a single stroke."""
    for name, strokes in (("happy", 1 + TEACHING_TABLE.free_via_points), ("angry", 1)):
        plan = plan_hand(BUILTIN_EXPRESSIONS[name], dt_s=DT, seed=0)
        for sl in _movement_slices(plan):
            v = _speed(plan)[sl]
            smooth = np.convolve(v, np.ones(51) / 51, mode="same")
            peaks = np.flatnonzero(
                (smooth[1:-1] > smooth[:-2]) & (smooth[1:-1] >= smooth[2:])
                & (smooth[1:-1] > 0.5 * smooth.max())
            )  # fmt: skip
            assert len(peaks) == strokes, name


def test_hesitant_plans_retreat() -> None:
    """Hesitant plans move backwards along the movement during each retreat."""
    for name in ("spoke-like-hesitant", "arc-like-hesitant"):
        plan = plan_hand(BUILTIN_EXPRESSIONS[name], dt_s=DT, seed=0)
        retreats = [e for e in plan.events if e.kind == "retreat"]
        assert len(retreats) == 3 * TEACHING_TABLE.retreats_per_movement
        for r in retreats:
            i0, i1 = int(r.start_s / DT), int(r.end_s / DT)
            movement = next(e for e in plan.events if e.kind == "movement" and e.label == r.label)
            m0, m1 = int(movement.start_s / DT), int(movement.end_s / DT)
            goal = plan.position_m[m1]
            direction = plan.position_m[m1] - plan.position_m[m0]
            direction /= np.linalg.norm(direction)
            backing = (plan.position_m[i1] - plan.position_m[i0]) @ direction
            assert backing < -0.03  # backs off by several centimetres
            assert np.linalg.norm(plan.position_m[i1] - goal) > np.linalg.norm(
                plan.position_m[i0] - goal
            )


def test_same_seed_same_plan_other_seed_differs() -> None:
    """The plan is a function of the seed."""
    e = BUILTIN_EXPRESSIONS["sad"]
    a, b, c = (plan_hand(e, dt_s=DT, seed=s).position_m for s in (3, 3, 4))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_take_beyond_the_acceleration_limit_fails_its_check() -> None:
    """The check had looked at positions and velocities only, and a take on a user's arm
    whose joint 6 reached 1.54 of its acceleration limit was called 'inside the limits'
    (then refused by replay). Shy checked against an arm whose acceleration limit is a
    tenth of its peak fails, naming the joint; as it is, it passes."""
    from labanrec.robot.arms import builtin_arm
    from labanrec.sim.checks import check_recording

    source = RECORDINGS / "shy.mcap"
    report = check_recording(source)
    assert report.violations == [] and 0.0 < report.acceleration_ratio < 1.0
    panda = builtin_arm("panda")
    tenth = panda.limits.ddq_max_rad_s2 * report.acceleration_ratio / 10
    slow = replace(panda, limits=replace(panda.limits, ddq_max_rad_s2=tenth))
    failed = check_recording(source, slow)
    assert failed.acceleration_ratio == pytest.approx(10.0)
    assert failed.violations == [
        f"acceleration limit exceeded (10.00 of {report.acceleration_joint}'s; labanrec replay "
        "names the --rate that keeps it)"
    ]
