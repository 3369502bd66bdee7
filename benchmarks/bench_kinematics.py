"""Benchmark forward kinematics of many samples: today's tree against an earlier commit's.

Prints, measured in this run on this machine, for this tree and for ``BASE`` (default
30fbacb, the per-sample Pinocchio loop; exported with ``git archive``), each in a fresh
process, best of 3 after a warm-up, the two trees' processes alternating ``ROUNDS`` times
(the best of all kept: other jobs on the machine slow one run or the other):

- ``ArmKinematics.ee_positions`` on 10 000 random Panda joint samples inside the limits;
- ``descriptors.kinematics`` (forward kinematics and derivatives) of the six shipped
  recordings, summed;
- ``labanrec.laban.annotate.annotate`` of the six shipped recordings, summed.

Run: ``python benchmarks/bench_kinematics.py [BASE]``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.baseline import package_at  # noqa: E402

BASE = "30fbacb"
ROUNDS = 3

MEASURE = """
import json, sys, time
from pathlib import Path
import numpy as np
from labanrec.io.trajectory import load_trajectory
from labanrec.laban import descriptors
from labanrec.laban.annotate import annotate
from labanrec.robot.arms import builtin_arm
from labanrec.robot.kinematics import ArmKinematics

def best(run):
    run()
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return min(times)

arm = builtin_arm("panda")
kin = ArmKinematics(arm)
lo, hi = np.asarray(arm.limits.q_min_rad), np.asarray(arm.limits.q_max_rad)
q = np.random.default_rng(0).uniform(lo, hi, size=(10_000, arm.dof))
files = sorted(Path(sys.argv[1]).glob("*.mcap"))
trajectories = [load_trajectory(f) for f in files]
out = {
    "ee_positions": best(lambda: kin.ee_positions(q)),
    "kinematics": best(lambda: [descriptors.kinematics(t) for t in trajectories]),
    "annotate": best(lambda: [annotate(f) for f in files]),
    "files": len(files),
}
print(json.dumps(out))
"""


def measure(tree: Path) -> dict[str, float]:
    """The timings of ``MEASURE`` run with ``tree``'s labanrec, in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(
        [sys.executable, "-c", MEASURE, str(ROOT / "recordings")],
        capture_output=True, text=True, check=True, cwd=tree, env=env,
    )  # fmt: skip
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    base = sys.argv[1] if len(sys.argv) > 1 else BASE
    with tempfile.TemporaryDirectory() as folder:
        package_at(base, Path(folder))
        runs = [(measure(Path(folder)), measure(ROOT)) for _ in range(ROUNDS)]
    keys = ("ee_positions", "kinematics", "annotate", "files")
    before = {key: min(run[0][key] for run in runs) for key in keys}
    after = {key: min(run[1][key] for run in runs) for key in keys}
    print(f"| measure, best of 3 | before ({base}) | after | ratio |")
    print("|---|---|---|---|")
    rows = (
        ("ee_positions, 10 000 Panda samples", "ee_positions"),
        (f"descriptors.kinematics, the {after['files']:.0f} shipped recordings", "kinematics"),
        (f"annotate, the {after['files']:.0f} shipped recordings", "annotate"),
    )
    for label, key in rows:
        print(f"| {label} | {before[key] * 1e3:.1f} ms | {after[key] * 1e3:.1f} ms | "
              f"{before[key] / after[key]:.1f}x |")  # fmt: skip


if __name__ == "__main__":
    main()
