"""The virtual teacher's hand: a path through the waypoints that encodes the Effort.

The paper's trajectories were taught kinesthetically: a person moved the arm through
waypoints on lines A, B and C. labanrec's virtual hand does the same; this module plans
where the hand goes and when. The arm is *not* moved along this plan: the hand pulls the
end effector with a spring (:mod:`labanrec.sim.scene`) and what is recorded is what the
simulated arm did (:mod:`labanrec.sim.session`).

How each setting shapes the hand's motion (numbers in :data:`TEACHING_TABLE`):

- Time: the pace of each movement. Sustained movements are slow (mean speed
  ``sustained_speed_m_s``), Sudden ones quick (``sudden_speed_m_s``); each movement
  lasts path length / mean speed, never less than the minimum duration.
- Space: Direct movements follow the straight segment between two waypoints; Indirect
  ones weave sideways across it in sine arcs, the first towards the robot, one arc for
  every ``indirect_arc_chord_m`` of the segment or part of it, alternating sides, each
  ``indirect_bulge_ratio`` of its own part of the chord high. So every Indirect
  movement is as curved (straightness D/L 0.757) whether its waypoints are near or far
  apart, and never strays more than 0.104 m from its chord: one arc of a fixed height
  over a long segment would be nearly straight (0.1 m over 0.5 m: D/L 0.92, Direct).
- Flow: Bound movements start and end at rest and pass only their two waypoints (one
  minimum-jerk stroke); Free movements pass ``free_via_points`` intermediate via points
  without stopping (a chain of quintic strokes, slowing to ``via_speed_ratio`` of the
  stroke's mean speed at each via point, so each via point is a speed minimum).
- Retreating (Hesitant): ``retreats_per_movement`` times per movement the forward
  stroke halts smoothly (in ``retreat_ramp_s``), the hand backs off by
  ``retreat_depth_m`` in ``retreat_back_s`` (sudden), recovers over
  ``retreat_resume_s`` and the stroke goes on, inside the overall Sustained motion.
  In a Free Retreating movement the via points stay clear of the retreats: where the
  stroke's clock would put one inside a retreat's backing-off or recovery (quick or
  short movements), the teacher hesitates on setting off, the retreats one after
  another, then lets go and sweeps through the via points (:func:`_movement`).
  Spoke-like retreats go straight back, parallel to the chord (along the path of a
  Direct movement; an Indirect one's arcs stand still meanwhile, so the retreat is
  straight there too); Arc-like retreats go back the same way along an arc (height
  ``arc_height_ratio`` of the depth) that rises above it, in the vertical plane.
- Waypoints: the hand rests ``rest_s`` at each waypoint (the teacher's pause).

A seeded, smooth tremor of ``tremor_m`` (a person's hand is never still) and a jitter
of each movement's duration by up to ``duration_jitter`` make takes differ by seed,
while the same seed gives the same take.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from labanrec.laban.expressions import Expression
from labanrec.laban.vocabulary import Directional, Flow, Space, Time, Weight
from labanrec.robot.workspace import LINE_ORDER

FloatArray = npt.NDArray[np.floating[Any]]


@dataclass(frozen=True)
class TeachingTable:
    """The numbers the paper leaves open, chosen so that a person watching is convinced.

    Attributes:
        sustained_speed_m_s: Mean hand speed of a Sustained movement.
        sudden_speed_m_s: Mean hand speed of a Sudden movement.
        min_sustained_s: Shortest Sustained movement.
        min_sudden_s: Shortest Sudden movement.
        rest_s: Rest at each waypoint.
        start_rest_s: Rest at the start pose before the first movement.
        end_rest_s: Rest at the end.
        indirect_bulge_ratio: Height of each arc of an Indirect movement / the part of
            the chord it spans.
        indirect_arc_chord_m: The longest part of the chord one arc spans.
        free_via_points: Intermediate via points of a Free movement.
        via_speed_ratio: Speed at a via point / mean speed of the stroke.
        retreats_per_movement: Retreats in each Hesitant movement.
        retreat_depth_m: How far the hand backs off.
        retreat_back_s: Duration of the backing-off (sudden).
        retreat_resume_s: Duration of the recovery.
        retreat_ramp_s: How long the forward motion takes to halt before a retreat.
        arc_height_ratio: Height of an Arc-like retreat's arc / retreat depth.
        retreat_at: Movement phases (0..1) at which the retreats start.
        tremor_m: Amplitude of the hand's smooth tremor.
        tremor_hz: Corner frequency of the tremor.
        duration_jitter: Relative jitter of movement durations.
        light_wrist_turn_deg: Light Weight: how far the hand turns the free flange (the
            last joint) during each movement, one way in one movement and back in the
            next.
    """

    sustained_speed_m_s: float = 0.09
    sudden_speed_m_s: float = 0.28
    min_sustained_s: float = 2.6
    min_sudden_s: float = 0.65
    rest_s: float = 1.0
    start_rest_s: float = 0.6
    end_rest_s: float = 0.8
    indirect_bulge_ratio: float = 0.40
    indirect_arc_chord_m: float = 0.26
    free_via_points: int = 2
    via_speed_ratio: float = 0.2
    retreats_per_movement: int = 2
    retreat_depth_m: float = 0.08
    retreat_back_s: float = 0.7
    retreat_resume_s: float = 1.1
    retreat_ramp_s: float = 0.25
    arc_height_ratio: float = 0.35
    retreat_at: tuple[float, ...] = field(default=(0.17, 0.5))
    tremor_m: float = 0.0008
    tremor_hz: float = 1.5
    duration_jitter: float = 0.04
    light_wrist_turn_deg: float = 15.0

    def as_dict(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


TEACHING_TABLE = TeachingTable()
"""The documented defaults (README, "Expression table")."""


@dataclass(frozen=True)
class PlanEvent:
    """A labelled instant or interval of the plan.

    Attributes:
        kind: "waypoint", "via_point", "retreat" or "movement".
        label: E.g. "A", "B", "A->B".
        start_s: Start time.
        end_s: End time (equal to start for instants).
    """

    kind: str
    label: str
    start_s: float
    end_s: float


@dataclass(frozen=True)
class HandPlan:
    """Where the virtual hand is at every physics step.

    Attributes:
        dt_s: Sample period.
        position_m: Hand positions (N, 3), base frame.
        events: Waypoints, via points, retreats and movements in time order.
        waypoints_m: The four waypoints (A, B, C, A), (4, 3).
        wrist_turn_rad: (N,) how far the hand has turned the last joint from its start,
            or None: it holds the flange still (Strong Weight).
    """

    dt_s: float
    position_m: FloatArray
    events: tuple[PlanEvent, ...]
    waypoints_m: FloatArray
    wrist_turn_rad: FloatArray | None = None

    @property
    def duration_s(self) -> float:
        return float(len(self.position_m) - 1) * self.dt_s

    def as_dict(self) -> list[dict[str, object]]:
        return [
            {"kind": e.kind, "label": e.label, "start_s": e.start_s, "end_s": e.end_s}
            for e in self.events
        ]


def _quintic(tau: FloatArray, v0: float, v1: float) -> FloatArray:
    """Quintic from 0 to 1 on tau in [0, 1] with end slopes v0, v1 and zero curvature."""
    # s = a3 t^3 + a4 t^4 + a5 t^5 + v0 t with s(1)=1, s'(1)=v1, s''(0)=s''(1)=0.
    a3 = 10 - 6 * v0 - 4 * v1
    a4 = -15 + 8 * v0 + 7 * v1
    a5 = 6 - 3 * v0 - 3 * v1
    return v0 * tau + a3 * tau**3 + a4 * tau**4 + a5 * tau**5


def _min_jerk(tau: FloatArray) -> FloatArray:
    tau = np.clip(tau, 0.0, 1.0)
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def _progress(tau: FloatArray, breaks: tuple[float, ...], via_ratio: float) -> FloatArray:
    """Path progress in [0, 1]: chained quintic strokes meeting at the ``breaks``.

    The strokes run from 0 to the first break, from break to break and from the last
    break to 1, each covering the share of the path that it has of the stroke's clock
    (so all share one mean speed and slow to ``via_ratio`` of it at each break, the via
    points). No breaks: one minimum-jerk stroke.
    """
    if not breaks:
        return _min_jerk(tau)
    edges = np.array((0.0, *breaks, 1.0))
    k = np.clip(np.searchsorted(edges, tau, side="right") - 1, 0, len(breaks))
    s = np.empty_like(tau)
    for i in range(len(breaks) + 1):
        v0 = 0.0 if i == 0 else via_ratio
        v1 = 0.0 if i == len(breaks) else via_ratio
        a, b = edges[i], edges[i + 1]
        mask = k == i
        s[mask] = a + (b - a) * _quintic((tau[mask] - a) / (b - a), v0, v1)
    return s


def _even_breaks(strokes: int) -> tuple[float, ...]:
    """Via points at equal shares of the stroke's clock: 1/strokes, 2/strokes, ..."""
    return tuple(k / strokes for k in range(1, strokes))


def _bulge_direction(p0: FloatArray, p1: FloatArray) -> FloatArray:
    """Horizontal unit vector perpendicular to the chord, pointing towards the robot."""
    chord = p1 - p0
    side = np.array([-chord[1], chord[0], 0.0])
    if np.linalg.norm(side) < 1e-6:
        side = np.array([-1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    mid = 0.5 * (p0 + p1)
    if side @ np.array([mid[0], mid[1], 0.0]) > 0:
        side = -side
    return side


def _rise_direction(p0: FloatArray, p1: FloatArray) -> FloatArray:
    """Unit vector perpendicular to the chord, as close to straight up as possible."""
    chord = (p1 - p0) / max(float(np.linalg.norm(p1 - p0)), 1e-9)
    up = np.array([0.0, 0.0, 1.0]) - chord[2] * chord
    return up / max(float(np.linalg.norm(up)), 1e-9)


def _tremor(rng: np.random.Generator, n: int, dt_s: float, table: TeachingTable) -> FloatArray:
    """Smooth noise (N, 3) of RMS amplitude ``tremor_m``: random-phase sines up to ``tremor_hz``."""
    if table.tremor_m <= 0.0:
        return np.zeros((n, 3))
    t = np.arange(n)[:, None] * dt_s
    out = np.zeros((n, 3))
    for frequency_hz in np.linspace(0.25, table.tremor_hz, 5):
        phase = rng.uniform(0.0, 2 * np.pi, 3)
        amplitude = rng.uniform(0.5, 1.0, 3)
        out += amplitude * np.sin(2 * np.pi * frequency_hz * t + phase)
    rms = float(np.sqrt(np.mean(out**2))) or 1.0
    result: FloatArray = out * (table.tremor_m / rms)
    return result


@dataclass(frozen=True)
class _Segment:
    """The path of one movement, from waypoint ``p0`` to ``p1``.

    Attributes:
        p0: Start waypoint (3,).
        p1: End waypoint (3,).
        chord: ``p1 - p0``.
        bulge_m: Height of the Indirect arcs (0 for Direct).
        bulge_dir: Direction of the first arc (horizontal, towards the robot).
        arcs: How many arcs, alternating sides (one sine over ``arcs`` half periods).
    """

    p0: FloatArray
    p1: FloatArray
    chord: FloatArray
    bulge_m: float
    bulge_dir: FloatArray
    arcs: int = 1

    def at(self, s: FloatArray, arc_s: FloatArray | None = None) -> FloatArray:
        """Points (N, 3) at path progress ``s`` (N,): the chord plus the sine arcs, these
        at progress ``arc_s`` when given (a retreat backs off along the chord alone)."""
        arc_at = s if arc_s is None else arc_s
        arc = (self.bulge_m * np.sin(np.pi * self.arcs * arc_at))[:, None] * self.bulge_dir
        result: FloatArray = self.p0 + s[:, None] * self.chord + arc
        return result

    def length_m(self) -> float:
        """Path length, measured on 512 points."""
        fine = np.linspace(0.0, 1.0, 512)
        return float(np.sum(np.linalg.norm(np.diff(self.at(fine), axis=0), axis=1)))


def _segment(p0: FloatArray, p1: FloatArray, space: Space, table: TeachingTable) -> _Segment:
    """Space: Direct movements follow the chord, Indirect ones weave across it."""
    if space is not Space.INDIRECT:
        return _Segment(p0, p1, p1 - p0, 0.0, _bulge_direction(p0, p1))
    chord_m = float(np.linalg.norm(p1 - p0))
    arcs = max(1, math.ceil(chord_m / table.indirect_arc_chord_m))
    bulge_m = table.indirect_bulge_ratio * chord_m / arcs
    return _Segment(p0, p1, p1 - p0, bulge_m, _bulge_direction(p0, p1), arcs)


def _base_duration_s(
    length_m: float, speed_m_s: float, min_duration_s: float, table: TeachingTable,
    rng: np.random.Generator,
) -> float:  # fmt: skip
    """Time: path length / mean speed, never under the minimum, jittered by the seed."""
    base_s = max(length_m / speed_m_s, min_duration_s)
    base_s *= 1.0 + table.duration_jitter * float(rng.uniform(-1.0, 1.0))
    return base_s


def _pause_s(table: TeachingTable) -> float:
    """How long the stroke's clock stands still for a retreat.

    The clock restarts half way through the recovery, so the hand never comes to a dead
    stop between a recovery and the stroke going on.
    """
    return table.retreat_back_s + 0.5 * table.retreat_resume_s


def _stroke_clock(
    n: int, dt_s: float, base_s: float, phases: tuple[float, ...], table: TeachingTable,
    pause_s: float,
) -> tuple[FloatArray, FloatArray, list[float]]:  # fmt: skip
    """The stroke's own clock over ``n`` steps, and the retreats.

    The clock runs at rate 1, except that it slows smoothly to a halt for each
    hesitation, during which the hand backs off and recovers; it stands still for
    ``pause_s`` from the start of each backing-off.

    Returns:
        tau: Stroke progress time (N,), 0..1, ending at 1.
        h: Retreat profile (N,), 0 (on the path) to 1 (backed off by the full depth).
        back_starts_s: When each backing-off starts, from the movement's start.
    """
    ramp_s = table.retreat_ramp_s
    time_rel = np.arange(1, n + 1) * dt_s
    halted = np.zeros(n)
    h = np.zeros(n)
    back_starts_s: list[float] = []
    for k, phase in enumerate(phases):
        ramp_start = phase * base_s + k * (pause_s + ramp_s)
        back_start = ramp_start + ramp_s
        restart = back_start + pause_s
        halted += _min_jerk((time_rel - ramp_start) / ramp_s)
        halted -= _min_jerk((time_rel - restart) / ramp_s)
        h += _min_jerk((time_rel - back_start) / table.retreat_back_s)
        h -= _min_jerk((time_rel - back_start - table.retreat_back_s) / table.retreat_resume_s)
        back_starts_s.append(back_start)
    tau = np.clip(np.cumsum(1.0 - halted) * dt_s / base_s, 0.0, 1.0)
    tau[-1] = 1.0
    return tau, h, back_starts_s


def _arc_offset(segment: _Segment, lost: FloatArray, table: TeachingTable) -> FloatArray:
    """Arc-like retreats leave the path along an arc that rises above it, going back and
    coming forward: its height follows the ground lost (``lost``, 0 to 1 of the depth),
    so the hand is back on the path where it has won that ground back."""
    rise_dir = _rise_direction(segment.p0, segment.p1)
    height = table.arc_height_ratio * table.retreat_depth_m
    result: FloatArray = (height * np.sin(np.pi * lost) ** 2)[:, None] * rise_dir
    return result


def _ground_lost(
    progress: FloatArray, h: FloatArray, back_starts_s: list[float], dt_s: float,
    depth_per_progress: float,
) -> FloatArray:  # fmt: skip
    """How far behind the point where its last retreat began the hand is (N,), as a
    share of the retreat's depth: ``h`` while the stroke's clock stands still, then less
    as the stroke goes on during the recovery, 0 once that point is passed again."""
    if not back_starts_s:
        return np.zeros_like(h)
    starts = np.minimum(np.round(np.asarray(back_starts_s) / dt_s).astype(int), len(h) - 1)
    last = np.searchsorted(starts, np.arange(len(h)), side="right") - 1
    gained = progress - progress[starts[np.maximum(last, 0)]]
    lost = np.where(last >= 0, h - gained / depth_per_progress, 0.0)
    result: FloatArray = np.clip(lost, 0.0, 1.0)
    return result


@dataclass(frozen=True)
class _Stroke:
    """How one movement is driven: its pace, its via points and its retreats.

    Attributes:
        base_s: The movement's duration without the retreats.
        strokes: Quintic strokes (1 for Bound; Free adds the via points).
        phases: Movement phases at which the retreats start (none unless Hesitant).
        arc: Whether the retreats are Arc-like (else Spoke-like).
    """

    base_s: float
    strokes: int
    phases: tuple[float, ...]
    arc: bool


def _clock(
    stroke: _Stroke, dt_s: float, table: TeachingTable, pause_s: float
) -> tuple[FloatArray, FloatArray, list[float]]:
    """The stroke's clock and retreat profile for a given pause (see :func:`_stroke_clock`)."""
    duration = stroke.base_s + len(stroke.phases) * (pause_s + table.retreat_ramp_s)
    n = max(int(round(duration / dt_s)), 2)
    return _stroke_clock(n, dt_s, stroke.base_s, stroke.phases, table, pause_s)


def _in_recovery(
    tau: FloatArray, back_starts_s: list[float], breaks: tuple[float, ...], dt_s: float,
    table: TeachingTable,
) -> bool:  # fmt: skip
    """Whether a via point falls between a backing-off's start and its recovery's end."""
    episode_s = table.retreat_back_s + table.retreat_resume_s
    for b in breaks:
        t_via = float(np.searchsorted(tau, b)) * dt_s
        if any(start <= t_via <= start + episode_s for start in back_starts_s):
            return True
    return False


def _movement(
    segment: _Segment, stroke: _Stroke, start_s: float, dt_s: float, label: str,
    table: TeachingTable,
) -> tuple[FloatArray, list[PlanEvent]]:  # fmt: skip
    """The hand's positions along one movement and its events (retreats, via points).

    A Free Retreating movement keeps its via points at equal shares of the stroke's
    clock and its retreats at ``retreat_at`` as long as no via point falls inside a
    retreat (from its backing-off to the end of its recovery): a slow, Sustained
    movement, whose strokes between the retreats are long. Where one would (a quick
    movement, whose retreats take most of its time, or a short one at its minimum
    duration), the via points would drown in the recovery and the motion would not show
    them. The teacher then does what a person showing both a hesitation and a free flow
    would: hesitates on setting off, ``retreats_per_movement`` times in a row early in
    the first stroke (at ``retreat_at[0]`` of it), winning the lost ground back each
    time (the stroke goes on as the recovery ends), then lets go: the via points share
    the rest of the stroke evenly, so each slows the hand clear of the retreats.
    """
    chord_m = float(np.linalg.norm(segment.chord))
    breaks = _even_breaks(stroke.strokes)
    pause_s = _pause_s(table)
    tau, h, back_starts_s = _clock(stroke, dt_s, table, pause_s)
    if _in_recovery(tau, back_starts_s, breaks, dt_s, table):
        hesitation = stroke.phases[0] * breaks[0]
        stroke = replace(stroke, phases=(hesitation,) * len(stroke.phases))
        breaks = tuple(hesitation + (1.0 - hesitation) * b for b in breaks)
        pause_s = table.retreat_back_s + table.retreat_resume_s - table.retreat_ramp_s
        tau, h, back_starts_s = _clock(stroke, dt_s, table, pause_s)
    n = len(tau)
    events = [
        PlanEvent("retreat", label, start_s + b, start_s + b + table.retreat_back_s)
        for b in back_starts_s
    ]
    progress = _progress(tau, breaks, table.via_speed_ratio)
    depth_per_progress = table.retreat_depth_m / chord_m
    s = progress - h * depth_per_progress
    offset: FloatArray = np.zeros((n, 3))
    if stroke.arc:
        lost = _ground_lost(progress, h, back_starts_s, dt_s, depth_per_progress)
        offset = _arc_offset(segment, lost, table)
    events.append(PlanEvent("movement", label, start_s, start_s + n * dt_s))
    for b in breaks:
        t_via = start_s + float(np.searchsorted(tau, b)) * dt_s
        events.append(PlanEvent("via_point", label, t_via, t_via))
    return segment.at(s, arc_s=progress) + offset, events


class _Timeline:
    """The plan being assembled: position pieces and events, and the time reached."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        self.pieces: list[FloatArray] = []
        self.events: list[PlanEvent] = []
        self.t_s = 0.0

    def rest(self, duration_s: float, point: FloatArray, label: str) -> None:
        """Hold ``point`` for ``duration_s`` (at least a step): the rest at a waypoint."""
        n = max(int(round(duration_s / self.dt_s)), 1)
        self.pieces.append(np.repeat(point[None, :], n, axis=0))
        self.events.append(PlanEvent("waypoint", label, self.t_s, self.t_s + n * self.dt_s))
        self.t_s += n * self.dt_s

    def move(self, positions: FloatArray, events: list[PlanEvent]) -> None:
        """Append a movement that started at the time reached."""
        self.pieces.append(positions)
        self.events.extend(events)
        self.t_s += len(positions) * self.dt_s


def plan_hand(
    expression: Expression,
    *,
    dt_s: float,
    seed: int = 0,
    table: TeachingTable = TEACHING_TABLE,
    waypoints_m: npt.ArrayLike | None = None,
) -> HandPlan:
    """Plan the virtual hand's path for one teaching take.

    Args:
        expression: What to teach.
        dt_s: Sample period (the physics step).
        seed: Seeds the tremor and the duration jitter.
        table: The teaching numbers.
        waypoints_m: The waypoints (4, 3) in the order A, B, C, A: the expression's on
            the lines scaled to another arm's reach
            (:func:`labanrec.robot.workspace.lines_for`); the expression's own (on the
            Panda's lines) when None. The table is the same for every arm: its speeds
            and distances are those the labels' thresholds are stated in.
    """
    rng = np.random.default_rng(seed)
    source = expression.waypoints_m if waypoints_m is None else waypoints_m
    waypoints = np.asarray(source, dtype=np.float64)
    if waypoints.shape != (len(LINE_ORDER), 3):
        raise ValueError(f"waypoints_m must be ({len(LINE_ORDER)}, 3), got {waypoints.shape}")
    effort = expression.effort
    sudden = effort.time is Time.SUDDEN
    speed = table.sudden_speed_m_s if sudden else table.sustained_speed_m_s
    min_duration = table.min_sudden_s if sudden else table.min_sustained_s
    strokes = 1 + table.free_via_points if effort.flow is Flow.FREE else 1
    phases = table.retreat_at[: table.retreats_per_movement] if expression.is_hesitant else ()
    arc = expression.shape.directional is Directional.ARC

    timeline = _Timeline(dt_s)
    timeline.rest(table.start_rest_s, waypoints[0], LINE_ORDER[0])
    for m in range(len(waypoints) - 1):
        segment = _segment(waypoints[m], waypoints[m + 1], effort.space, table)
        base_s = _base_duration_s(segment.length_m(), speed, min_duration, table, rng)
        label = f"{LINE_ORDER[m]}->{LINE_ORDER[m + 1]}"
        stroke = _Stroke(base_s=base_s, strokes=strokes, phases=phases, arc=arc)
        timeline.move(*_movement(segment, stroke, timeline.t_s, dt_s, label, table))
        final_rest = table.end_rest_s if m == len(waypoints) - 2 else table.rest_s
        timeline.rest(final_rest, waypoints[m + 1], LINE_ORDER[m + 1])

    position = np.concatenate(timeline.pieces, axis=0)
    position = position + _tremor(rng, len(position), dt_s, table)
    position.setflags(write=False)
    events = sorted(timeline.events, key=lambda e: (e.start_s, e.kind))
    turn = None
    if effort.weight is Weight.LIGHT:
        turn = _wrist_turn(events, len(position), dt_s, math.radians(table.light_wrist_turn_deg))
    return HandPlan(dt_s=dt_s, position_m=position, events=tuple(events), waypoints_m=waypoints,
                    wrist_turn_rad=turn)  # fmt: skip


def _wrist_turn(events: list[PlanEvent], n: int, dt_s: float, turn_rad: float) -> FloatArray:
    """Light Weight's flange turn (n,): through each movement a quintic (zero velocity and
    acceleration at its ends) by ``turn_rad``, one way in one movement, back in the next."""
    t = np.arange(n) * dt_s
    out = np.zeros(n)
    movements = [e for e in events if e.kind == "movement" and e.end_s > e.start_s]
    for k, m in enumerate(movements):
        tau = np.clip((t - m.start_s) / (m.end_s - m.start_s), 0.0, 1.0)
        out += (1.0 if k % 2 == 0 else -1.0) * turn_rad * _min_jerk(tau)
    out.setflags(write=False)
    return out
