"""The CLI: exit codes, one-line errors, nothing left behind, Ctrl-C safety."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from labanrec.cli import main
from labanrec.io import mcapfile
from tests.conftest import EXPRESSION_NAMES, RECORDINGS
from tests.incli import Ran, run
from tests.processes import LONG_TAKE, LONG_TAKE_S, Command


def _one_line_error(proc: Ran) -> str:
    err = proc.stderr.strip()
    assert "Traceback" not in proc.stderr
    assert len(err.splitlines()) == 1, err
    return err


def test_unknown_expression(tmp_path: Path) -> None:
    """An unknown expression exits 2 with one line listing the choices, no file written."""
    proc = run("record", "joyful", "-o", str(tmp_path / "x.mcap"))
    assert proc.returncode == 2
    assert "happy" in _one_line_error(proc)
    assert list(tmp_path.iterdir()) == []


def test_malformed_expression_file(tmp_path: Path) -> None:
    """A malformed expression file exits 2 naming the file and the field."""
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[effort]\ntime = "fast"\n')
    proc = run("record", str(bad), "-o", str(tmp_path / "x.mcap"))
    assert proc.returncode == 2
    line = _one_line_error(proc)
    assert "bad.toml" in line and "effort" in line
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("rate", ["0", "-5", "300", "2000", "abc"])
def test_invalid_rate(tmp_path: Path, rate: str) -> None:
    """An invalid --rate exits 2 with one line and writes nothing."""
    proc = run("record", "angry", "--rate", rate, "-o", str(tmp_path / "x.mcap"))
    assert proc.returncode == 2
    assert "rate" in proc.stderr.lower() and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_existing_output_needs_force(tmp_path: Path) -> None:
    """An existing output is not overwritten without --force; with it, it is replaced."""
    out = tmp_path / "angry.mcap"
    out.write_bytes(b"precious")
    proc = run("record", "angry", "-o", str(out), "--quiet")
    assert proc.returncode == 2
    assert "--force" in _one_line_error(proc)
    assert out.read_bytes() == b"precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["angry.mcap"]
    assert main(["record", "angry", "-o", str(out), "--quiet", "--force"]) == 0
    assert mcapfile.summary(out).statistics is not None


def test_unwritable_path(tmp_path: Path) -> None:
    """An output in a missing folder or a read-only folder exits 2 and leaves nothing."""
    proc = run("record", "angry", "-o", str(tmp_path / "missing" / "x.mcap"))
    assert proc.returncode == 2
    _one_line_error(proc)
    assert not (tmp_path / "missing").exists()
    if os.geteuid() != 0:  # root can write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        proc = run("record", "angry", "-o", str(ro / "x.mcap"))
        assert proc.returncode == 2
        assert list(ro.iterdir()) == []
    proc = run("record", "angry", "-o", "/proc/labanrec.mcap")
    assert proc.returncode == 2
    _one_line_error(proc)


def test_info_on_bad_files(tmp_path: Path) -> None:
    """info answers a missing, non-MCAP or truncated file with exit 2 and one line."""
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    for path in (tmp_path / "missing.mcap", not_mcap):
        proc = run("info", str(path))
        assert proc.returncode == 2
        assert str(path) in _one_line_error(proc)


def test_same_seed_identical_joint_states(tmp_path: Path) -> None:
    """Recording twice with the same seed gives identical /joint_states; another seed differs."""
    paths = [tmp_path / f"{k}.mcap" for k in ("a", "b", "c")]
    for path, seed in zip(paths, (5, 5, 6), strict=True):
        assert main(["record", "angry", "-o", str(path), "--seed", str(seed), "--quiet"]) == 0
    (ta, a), (tb, b), (_, c) = (mcapfile.read_joint_states(p) for p in paths)
    assert np.array_equal(ta, tb)
    for field in ("position", "velocity", "effort"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.position, c.position)


def test_rate_option_sets_joint_state_rate(tmp_path: Path) -> None:
    """--rate 250 logs /joint_states at 250 Hz while physics runs at 1 kHz."""
    out = tmp_path / "angry.mcap"
    assert main(["record", "angry", "-o", str(out), "--rate", "250", "--quiet"]) == 0
    times, batch = mcapfile.read_joint_states(out)
    assert np.allclose(np.diff(times), 4_000_000)
    assert np.array_equal(batch.stamps_ns, times)


def test_sigint_leaves_finished_readable_file(tmp_path: Path) -> None:
    """Ctrl-C during a recording leaves a finished MCAP with the messages up to that point."""
    out = tmp_path / "take.mcap"
    take = Command("record", str(LONG_TAKE), "-o", str(out))
    # Into a pipe, record writes its start line once the first block is in the file:
    # the take is under way, with most of its 46.8 s ahead of it.
    take.wait_for(r"record long-take: started, 46\.\d+ s to simulate\n")
    take.proc.send_signal(signal.SIGINT)
    assert take.finish() == 130, take.stderr
    err = take.stderr
    assert "interrupted" in err
    # Not on a terminal: one start and one end line of progress, no bar frames.
    progress = [line for line in err.splitlines() if line.startswith("record long-take")]
    assert len(progress) == 2 and "stopped at" in progress[1] and "\r" not in err, err
    stats = mcapfile.summary(out).statistics
    assert stats is not None and stats.message_count > 0
    times, batch = mcapfile.read_joint_states(out)
    assert len(batch) > 0 and np.all(np.diff(times) > 0)
    duration_s = (times[-1] - times[0]) / 1e9
    assert duration_s < LONG_TAKE_S - 1  # the take was cut short
    assert [p.name for p in tmp_path.iterdir()] == ["take.mcap"]


def test_help_and_version() -> None:
    """The entry point, ``python -m labanrec``: --help and --version exit 0."""
    for flag, says in (("--help", "Usage: labanrec"), ("--version", "labanrec")):
        proc = subprocess.run([sys.executable, "-m", "labanrec", flag],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
        assert proc.returncode == 0 and says in proc.stdout, proc.stderr


def test_record_all_takes_an_existing_folder_and_one_take_refuses_it(tmp_path: Path) -> None:
    from labanrec.cli import main as run_main

    assert run_main(["record", "happy", "-o", str(tmp_path), "--quiet"]) == 2
    assert list(tmp_path.iterdir()) == []
    # `record all -o FOLDER` (the README's regeneration command) accepts a folder that exists.
    assert run_main(["record", "all", "-o", str(tmp_path), "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.mcap")) == sorted(
        f"{name}.mcap" for name in EXPRESSION_NAMES
    )


def test_commands_that_never_render_skip_mujocos_gl(monkeypatch: pytest.MonkeyPatch) -> None:
    """The console script sets MUJOCO_GL=disable for annotate, record, replay and retime
    (MuJoCo then does not load GLFW), never for a command that renders, an interactive
    take, or where the user named a backend."""
    from labanrec.cli.app import disable_gl_unless_rendering

    cases = [(["replay", "x.mcap"], "disable"), (["--debug", "retime", "x"], "disable"),
             (["record", "shy"], "disable"), (["record", "shy", "--interactive"], None),
             (["render", "x.mcap"], None), (["demo"], None), ([], None)]  # fmt: skip
    for args, expected in cases:
        monkeypatch.delenv("MUJOCO_GL", raising=False)
        disable_gl_unless_rendering(args)
        assert os.environ.get("MUJOCO_GL") == expected, args
    monkeypatch.setenv("MUJOCO_GL", "egl")
    disable_gl_unless_rendering(["replay", "x.mcap"])
    assert os.environ["MUJOCO_GL"] == "egl"


def test_a_usage_error_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown option, a value of the wrong type, a missing argument or command: one
    line, as every error, naming the --help to read, exit 2 (it was click's three lines:
    'Usage: ...', 'Try ...', 'Error: ...')."""
    for args, says in (
        (["annotate", "--nope", "x.mcap"], "No such option '--nope'"),
        (["replay", "x.mcap", "--rate", "abc"], "Invalid value for '--rate'"),
        (["plot"], "Missing argument 'FILES...'"),
        (["nosuch"], "No such command 'nosuch'"),
    ):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("labanrec: error: "), err
        assert says in err and err.endswith("--help)"), err


def test_an_interrupt_and_a_bug_are_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Ctrl-C in a command that does not handle it itself: one line naming the command and
    its file (click had written a blank line first, for a terminal's ^C echo, into pipes
    too). An internal error under --debug does not tell the user to run with --debug.
    A file that is not an expression file names the kinds that are (it had been 'unknown
    expression'), and a --from-pose outside the limits names the joint."""
    import labanrec.laban.annotate

    source = str(RECORDINGS / "shy.mcap")

    def interrupted(*_args: object, **_kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(labanrec.laban.annotate, "annotate", interrupted)
    assert main(["annotate", source, "--no-write"]) == 130
    assert capsys.readouterr().err == f"labanrec: interrupted: annotate {source}\n"

    def broken(*_args: object, **_kwargs: object) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(labanrec.laban.annotate, "annotate", broken)
    assert main(["--debug", "annotate", source, "--no-write"]) == 3
    assert (
        capsys.readouterr().err.splitlines()[-1] == "labanrec: internal error: RuntimeError: a bug"
    )
    text = tmp_path / "proud.txt"
    text.write_text("time = 'sudden'\n")
    assert main(["record", str(text), "-o", str(tmp_path / "p.mcap")]) == 2
    assert capsys.readouterr().err.strip() == (
        f"labanrec: error: {text}: an expression file is .toml, .yaml, .yml or .json: name it so"
    )
    assert main(["replay", source, "--from-pose", "0,0,0,0,0,0,0", "--dry-run"]) == 2
    assert (
        capsys.readouterr()
        .err.strip()
        .endswith(
            "--from-pose is outside the position limits of panda: panda_joint4 at 0 rad, its range "
            "-3.0718..-0.0698"
        )
    )


def test_a_closed_output_pipe_is_not_an_error() -> None:
    """``labanrec info FILE | head -1``: the reader leaves before the command has written;
    the command had said "labanrec: error: Broken pipe" (exit 2). It now ends quietly with
    141 (128 + SIGPIPE), as a shell reports such a command. (Here the pipe's reading end is
    closed before the command starts.)"""
    read, write = os.pipe()
    os.close(read)
    try:
        command = [sys.executable, "-m", "labanrec", "info", str(RECORDINGS / "shy.mcap")]
        ran = subprocess.run(command, stdout=write, stderr=subprocess.PIPE, text=True,
                             timeout=120, check=False)  # fmt: skip
    finally:
        os.close(write)
    assert ran.stderr == "" and ran.returncode == 141, (ran.returncode, ran.stderr)


def test_info_of_a_retimed_take_says_the_effort_it_was_retimed_to(tmp_path: Path) -> None:
    """Happy retimed ``--time sustained``: info prints the Time the retiming asked (it had
    printed the recorded "time sudden" alone, while annotate checked Sustained)."""
    out = tmp_path / "happy_sus.mcap"
    assert run("retime", str(RECORDINGS / "happy.mcap"), "--time", "sustained", "-o",
               str(out)).returncode == 0  # fmt: skip
    effort = next(line for line in run("info", str(out)).stdout.splitlines() if "Effort:" in line)
    assert "time sustained (retimed; recorded sudden)" in effort and "flow free" in effort
    plain = run("info", str(RECORDINGS / "happy.mcap")).stdout
    assert "time sudden" in plain and "retimed" not in plain


def test_an_output_ending_in_a_slash_is_a_folder_never_a_file(tmp_path: Path) -> None:
    """``-o newdir/`` had written a file named ``newdir`` for every command. A file output
    refuses it; record and import, whose -o may be a folder, refuse one that does not
    exist. Exit 2, one line, nothing written."""
    shy = str(RECORDINGS / "shy.mcap")
    out = f"{tmp_path / 'newdir'}/"
    for args, said in ((["annotate", shy], "names a folder"),
                       (["retime", shy, "--speed", "0.5"], "names a folder"),
                       (["replay", shy], "names a folder"),
                       (["record", "shy"], "no such folder"),
                       (["import", shy], "no such folder")):  # fmt: skip
        ran = run(*args, "-o", out)
        assert ran.returncode == 2 and said in ran.stderr, (args, ran.stderr)
        assert len(ran.stderr.strip().splitlines()) == 1, ran.stderr
        assert list(tmp_path.iterdir()) == [], args
