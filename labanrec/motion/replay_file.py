"""The replay log: what the simulated arm did while replaying a recording.

Channels: ``/joint_states`` (measured: position, velocity, the applied joint torque),
``/joint_command`` (commanded: position, velocity, torque, the seven arm joints),
``/tf`` and ``/tf_static`` (measured), ``/robot_description``, ``/scene/markers``,
``/waypoints`` and ``/scene/points`` (when the source has waypoints), and
``/labanrec/phases`` (schemaless JSON, ``schemas/json/labanrec.phase.schema.json``: one
message per phase, log time = its start), and ``/labanrec/log`` (``rcl_interfaces/msg/Log``:
a line where each phase starts and the result at the end, for Rerun and Foxglove, which
do not decode schemaless JSON).
Metadata: the source's ``labanrec.session`` (so the annotator knows the expression), its
``labanrec.retime`` when it was retimed (the Effort the retiming asked for), and
``labanrec.replay`` (``schemas/json/labanrec.replay.schema.json``): the source file and
its SHA-256, the options, the gains, the phases, the tracking error (RMS and maximum per
joint in rad, at the end effector in mm) and the result.

The log is written as the replay runs (:class:`ReplayLogWriter`): the joint topics block by
block, then the phases, the log lines and the metadata, which need the result, at the end
of the file (MCAP readers return messages in log-time order, so the phases still come
first when read).
"""

from __future__ import annotations

import queue
import threading
from pathlib import Path
from types import TracebackType

from labanrec.io import mcapfile
from labanrec.io.blocks import BlockWriter
from labanrec.io.mcapfile import RecordingWriter
from labanrec.io.recording import (
    REPLAY_METADATA,
    RETIME_METADATA,
    SESSION_METADATA,
    Recording,
)
from labanrec.motion.playback import (
    CONTROL_RATE_HZ,
    DT_S,
    LoggedRows,
    ReplayOptions,
    ReplayResult,
    impedance_gains,
)
from labanrec.robot.arm import Arm
from labanrec.robot.limits import FloatArray
from labanrec.version import __version__

PHASE_TOPIC = "/labanrec/phases"
LOG_TOPIC = "/labanrec/log"
LOG_NAME = "labanrec.replay"


def arm_record(arm: Arm) -> dict[str, object]:
    """The arm a replay or a retiming planned for: its name, joints and where its limits
    come from (the ``arm`` entry of ``labanrec.replay`` and ``labanrec.retime``)."""
    return {"name": arm.name, "joint_names": list(arm.joint_names),
            "limits_source": arm.limits_source}  # fmt: skip


def replay_metadata(
    source: Recording, options: ReplayOptions, result: ReplayResult
) -> dict[str, object]:
    """The ``labanrec.replay`` metadata record."""
    arm = source.arm
    kp, kd = impedance_gains(arm)
    return {
        "schema_version": 1,
        "labanrec_version": __version__,
        "source": source.path.name,
        "source_sha256": source.sha256,
        "source_topic": source.topic,
        "source_fingers_topic": source.fingers_topic,
        "options": options.as_dict(),
        "arm": arm_record(arm),
        "controller": {
            "kp_nm_rad": kp.tolist(),
            "kd_nms_rad": kd.tolist(),
            "rate_hz": CONTROL_RATE_HZ,
        },
        "phases": [{"name": p.name, "start_s": p.start_s, "end_s": p.end_s} for p in result.phases],
        "tracking": result.tracking,
        "command": result.command,
        "result": "completed" if result.completed else "stopped",
        "reason": result.reason,
        "duration_s": result.duration_s,
    }


class ReplayLogWriter:
    """Writes a replay log while the replay runs.

    The joint rows go to ``/joint_states``, ``/tf`` and ``/joint_command`` block by block
    on a worker thread (:meth:`rows`, a :data:`~labanrec.motion.playback.RowSink`), so
    their encoding overlaps the simulation (``mujoco.rollout`` releases the GIL) and the
    chunks' compression; :meth:`finish` then adds the phases, the log lines and the
    metadata, which need the result, and moves the file into place. Until then the log is a
    temporary file: :meth:`abort` (or any exception, Ctrl-C included, in the ``with``
    block) removes it, so a refused replay, or one interrupted while it plans, leaves nothing
    behind (one interrupted while it simulates is stopped and its log finished:
    :func:`~labanrec.motion.playback.request_stop`).

    Example::

        with ReplayLogWriter(recording, out, options, force=False) as log:
            result = replay_trajectory(recording.trajectory, options, on_rows=log.rows)
            log.finish(result)
    """

    def __init__(self, source: Recording, output: Path, options: ReplayOptions, *,
                 force: bool) -> None:  # fmt: skip
        self._source, self._options = source, options
        self._writer = RecordingWriter(output, force=force)
        try:  # all of it: an interrupt as the worker starts had left the empty temporary file
            self._blocks = BlockWriter(self._writer, CONTROL_RATE_HZ, DT_S, source.arm)
            self._queue: queue.SimpleQueue[LoggedRows | None] = queue.SimpleQueue()
            self._error: BaseException | None = None
            self._started = False
            self._thread = threading.Thread(target=self._drain, name="labanrec-replay-log",
                                            daemon=True)  # fmt: skip
            self._thread.start()
        except BaseException:
            self._writer.abort()
            raise

    def rows(self, block: LoggedRows) -> None:
        """Queue rows for writing (they must follow the last ones; not copied, so not to
        be changed afterwards)."""
        self._raise_worker_error()
        self._queue.put(block)

    def _drain(self) -> None:
        """On the worker: write each queued block, until the end mark (None)."""
        while (block := self._queue.get()) is not None:
            if self._error is not None:
                continue  # drained, not written, after a failure
            try:
                self._write(block)
            except BaseException as exc:  # handed to the caller's thread
                self._error = exc

    def _begin(self, q0: FloatArray | None) -> None:
        """The static topics, once: the robot, its fixed frames and the scene at ``q0``
        (the first measured state; None: a log without rows), the waypoints."""
        self._started = True
        if q0 is not None:
            self._blocks.static(q0)
        if self._source.waypoints_m is not None:
            self._blocks.waypoints(self._source.waypoints_m)

    def _write(self, block: LoggedRows) -> None:
        if not self._started:
            self._begin(block.q_rad[0])
        _, stamps = self._blocks.joints(block.time_s, block.q_rad, block.dq_rad_s,
                                        block.effort_nm, block.first_step)  # fmt: skip
        self._writer.write_joint_states("/joint_command", stamps, self._source.arm.joint_names,
                                        block.q_cmd_rad, block.dq_cmd_rad_s,
                                        block.tau_cmd_nm)  # fmt: skip

    def _stop_worker(self) -> None:
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()

    def _raise_worker_error(self) -> None:
        if self._error is not None:
            raise self._error

    def finish(self, result: ReplayResult) -> None:
        """Write what needs the result (phases, log lines, metadata); finish the file."""
        self._stop_worker()
        self._raise_worker_error()
        writer, source = self._writer, self._source
        if not self._started:
            self._begin(result.q_rad[0] if len(result.q_rad) else None)
        if source.session:
            writer.add_metadata(SESSION_METADATA, source.session)
        retimed = source.metadata.get(RETIME_METADATA)
        if retimed:
            writer.add_metadata(RETIME_METADATA, retimed)
        writer.add_metadata(REPLAY_METADATA, replay_metadata(source, self._options, result))
        for phase in result.phases:
            writer.write_json_schemaless(
                PHASE_TOPIC,
                {
                    "phase": phase.name,
                    "start_s": phase.start_s,
                    "end_s": phase.end_s,
                    "start_ns": int(round(phase.start_s * 1e9)),
                    "end_ns": int(round(phase.end_s * 1e9)),
                },
                int(round(phase.start_s * 1e9)),
            )
            stop = phase.name == "safety_stop"
            text = f"{phase.name} ({phase.start_s:.2f}-{phase.end_s:.2f} s)"
            writer.write_log(
                LOG_TOPIC,
                int(round(phase.start_s * 1e9)),
                mcapfile.LOG_ERROR if stop else mcapfile.LOG_INFO,
                LOG_NAME,
                f"{text}: {result.reason}" if stop else text,
            )
        end_ns = int(round(result.phases[-1].end_s * 1e9)) if result.phases else 0
        if result.completed:
            writer.write_log(LOG_TOPIC, end_ns, mcapfile.LOG_INFO, LOG_NAME, "replay completed")
        else:
            writer.write_log(LOG_TOPIC, end_ns, mcapfile.LOG_ERROR, LOG_NAME,
                             f"replay stopped: {result.reason}")  # fmt: skip
        writer.finish()

    def abort(self) -> None:
        """Stop writing and remove the temporary file (nothing reaches the output)."""
        self._stop_worker()
        self._writer.abort()

    def __enter__(self) -> ReplayLogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Abort unless :meth:`finish` ran (an exception, Ctrl-C included, leaves nothing)."""
        self.abort()
