"""``labanrec record --interactive``: teach by hand in MuJoCo's interactive viewer.

The same teaching session as the headless one (:class:`labanrec.sim.session.TeachingSession`:
the scene, the teach controller holding the expression's Shape, the Strong Weight), but
the virtual hand's spring is cut: the person drags the arm with the mouse (double-click
a link, then Ctrl + right-drag pulls it: MuJoCo's perturbation force takes the virtual
hand's place). The lines A, B, C and the expression's waypoints are drawn.

Keys (in the viewer window):

- ``Space``: start a take; press again to stop it and write the file.
- ``Backspace``: discard the take in progress (start again with ``Space``).
- closing the window: quits; a take in progress is written.

The take is logged with the headless session's own block assembly and written by the
same recorder (:mod:`labanrec.sim.record`), so the headless tests cover both.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import numpy as np

from labanrec.errors import DisplayError
from labanrec.io.blocks import BlockWriter
from labanrec.io.mcapfile import RecordingWriter
from labanrec.io.recording import SESSION_METADATA
from labanrec.sim.record import RecordConfig, RecordResult, session_metadata, write_sim_block
from labanrec.sim.session import SimBlock, TeachingSession

KEY_SPACE = 32
KEY_BACKSPACE = 259
BLOCK_STEPS = 100


def _check_display() -> None:
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise DisplayError(
            "--interactive needs a display (none found: DISPLAY is not set); "
            "run on a desktop, or under a virtual one with xvfb-run"
        )


class _Take:
    """State of the interactive take, driven by the key callback."""

    def __init__(self) -> None:
        self.recording = False
        self.finished = False
        self.discard = False
        self.blocks: list[SimBlock] = []

    def key(self, keycode: int) -> None:
        if keycode == KEY_SPACE:
            if self.recording:
                self.recording = False
                self.finished = True
            else:
                self.recording = True
                self.blocks = []
        elif keycode == KEY_BACKSPACE and self.recording:
            self.recording = False
            self.discard = True


def _close(viewer: Any) -> None:
    """Close the viewer and let its thread finish (exiting with it open crashes GLFW)."""
    viewer.close()
    deadline = time.monotonic() + 2.0
    while viewer.is_running() and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)


def record_interactive(config: RecordConfig, *, max_duration_s: float = 600.0) -> RecordResult:
    """Run an interactive teaching take and write it to ``config.output``.

    Raises:
        DisplayError: no display is available.
    """
    _check_display()
    import mujoco.viewer  # lazy: needs a display; headless takes never load it

    session = TeachingSession(config.expression, seed=config.seed, arm=config.arm)
    model, data, ids = session.model, session.data, session.ids
    model.tendon_stiffness[ids.hand_tendon] = 0.0  # the mouse replaces the virtual hand
    model.tendon_damping[ids.hand_tendon] = 0.0
    data.mocap_pos[ids.hand_mocap] = (0.0, 0.0, -5.0)  # out of sight, out of the mouse's way
    writer = RecordingWriter(  # refuses before the window
        config.output, force=config.force, keep_if_interrupted=True
    )
    take = _Take()
    try:
        viewer = mujoco.viewer.launch_passive(
            model, data, key_callback=take.key, show_left_ui=False, show_right_ui=False
        )
    except Exception as exc:
        writer.abort()
        raise DisplayError(f"cannot open MuJoCo's viewer: {exc}") from None
    nq = len(session.arm.message_joint_names)
    rows: dict[str, list[np.ndarray]] = {
        k: [] for k in ("q", "dq", "act", "ref", "ee", "hand", "f")
    }
    step = 0
    t_take0 = 0.0
    wall0 = time.perf_counter()
    try:
        while viewer.is_running() and not take.finished:
            if take.discard:
                take.discard = False
                rows = {k: [] for k in rows}
            with viewer.lock():
                if step % session.controller.decimation == 0:
                    session.controller.update(data)
                session.controller.step()
                # The mouse's force: MuJoCo's perturbation of the selected link.
                data.xfrc_applied[:] = 0.0
                mujoco.mjv_applyPerturbForce(model, data, viewer.perturb)
                selected = int(viewer.perturb.select)
                dragging = bool(viewer.perturb.active) and selected > 0
                force = data.xfrc_applied[selected, :3].copy() if dragging else np.zeros(3)
                hand = (
                    np.array(viewer.perturb.refpos, dtype=np.float64)
                    if dragging
                    else data.site_xpos[ids.ee_site].copy()
                )
                mujoco.mj_step(model, data)
                if take.recording:
                    if not rows["q"]:
                        t_take0 = data.time
                    rows["q"].append(data.qpos[:nq].copy())
                    rows["dq"].append(data.qvel[:nq].copy())
                    rows["act"].append(data.qfrc_actuator[:nq].copy())
                    rows["ref"].append(session.controller.spring_rad.copy())
                    rows["ee"].append(data.site_xpos[ids.ee_site].copy())
                    rows["hand"].append(hand)
                    rows["f"].append(force)
            step += 1
            if step % 16 == 0:
                if step == 16:  # after the first frame: look at the end effector
                    with viewer.lock():
                        viewer.cam.lookat[:] = data.site_xpos[ids.ee_site]
                        viewer.cam.distance = 1.4
                        viewer.cam.azimuth = 200.0
                        viewer.cam.elevation = -20.0
                viewer.sync()
                lag = data.time - (time.perf_counter() - wall0)
                if lag > 0:
                    time.sleep(lag)
            if rows["q"] and len(rows["q"]) * session.dt_s > max_duration_s:
                take.finished = True
    except BaseException:
        writer.abort()
        raise
    finally:
        _close(viewer)
    if not rows["q"]:
        writer.abort()
        raise DisplayError("no take was recorded (press Space to start and stop a take)")
    return _write_take(session, config, writer, rows, t_take0, time.perf_counter() - wall0)


def _write_take(
    session: TeachingSession,
    config: RecordConfig,
    writer: RecordingWriter,
    rows: dict[str, list[np.ndarray]],
    t_take0: float,
    wall_s: float,
) -> RecordResult:
    """Write a finished interactive take with the headless recorder's block writer."""
    q = np.array(rows["q"])
    n = len(q)
    time_s = (np.arange(n) + 1) * session.dt_s
    ee = np.array(rows["ee"])
    block = session.assemble_block(
        time_s, q, np.array(rows["dq"]), np.array(rows["act"]), np.array(rows["ref"]),
        np.array(rows["hand"]), ee, np.zeros((n, 2)), hand_force_n=np.array(rows["f"]),
    )  # fmt: skip
    blocks = BlockWriter(writer, config.rate_hz, session.dt_s, session.arm)
    with writer:
        meta = session_metadata(session, config)
        meta["time_base"] = (
            f"simulated time from the start of the interactive take (t0 {t_take0:.3f} s)"
        )
        writer.add_metadata(SESSION_METADATA, meta)
        blocks.static(q[0])
        blocks.waypoints(np.asarray(session.plan.waypoints_m))
        for start in range(0, n, BLOCK_STEPS):
            part = slice(start, start + BLOCK_STEPS)
            write_sim_block(
                blocks,
                SimBlock(
                    time_s=block.time_s[part], q_rad=block.q_rad[part],
                    dq_rad_s=block.dq_rad_s[part], effort=block.effort[part],
                    q_ref_rad=block.q_ref_rad[part], hand_m=block.hand_m[part],
                    hand_force_n=block.hand_force_n[part], ee_m=block.ee_m[part],
                ),
                start,
            )  # fmt: skip
    return RecordResult(
        path=config.output,
        duration_s=float(time_s[-1]),
        planned_duration_s=float(time_s[-1]),
        messages=writer.message_count,
        completed=True,
        wall_s=wall_s,
    )
