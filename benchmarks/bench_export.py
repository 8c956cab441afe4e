"""Time `ogrg trials export` on N labelled trials (issue #20: 200 trials in under a minute).

The trials are cheap: one simulated trial is run and recorded (oracle grounder, geometric grasp), and its
recording is copied N times under new ledger rows, each labelled. What is timed is only the export, which reads
and decodes every recording (the cost that grows with N), so the copies time the same work as N distinct trials.

    .venv/bin/python benchmarks/bench_export.py [--trials 200] [--format ogrg|lerobot]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--format", default="ogrg", choices=("ogrg", "lerobot"))
    args = parser.parse_args()
    from ogrg_robot.grasp.geometric import GeometricGraspPredictor
    from ogrg_robot.grounders.oracle import OracleGrounder
    from ogrg_robot.loop import Services, run_trial
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.record import TrialRecorder
    from ogrg_robot.rig import open_rig, sim_config
    from ogrg_robot.sim import scenes
    from trials.export import export_trials
    from trials.ledger import Ledger

    root = Path(tempfile.mkdtemp(prefix="bench-export-"))
    ledger = Ledger(root / "ledger.sqlite")
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    services = Services(grounder=OracleGrounder(rig.truth), predictor=GeometricGraspPredictor(),
                        kinematics=ArmKinematics(), ledger=ledger,
                        recorder_factory=lambda i, m: TrialRecorder(root / "rec" / f"{i}.rrd", i, m))
    first = run_trial(rig, services, "pass the mustard bottle below the sponge")
    rig.close()
    source = Path(ledger.get(first.trial_id)["recording_path"])
    for k in range(args.trials - 1):
        copy = root / "rec" / f"copy-{k:04d}.rrd"
        shutil.copy(source, copy)
        trial_id = ledger.start(rig="sim", instruction="pass the mustard bottle below the sponge")
        ledger.finish(trial_id, recording_path=str(copy), grounding_correct=True,
                      grasp_success=bool(k % 2), label_source="ground_truth")
    start = time.perf_counter()
    result = export_trials(ledger.rows(), root / "out", fmt=args.format)
    seconds = time.perf_counter() - start
    print(f"{result.written} trials exported ({args.format}) in {seconds:.1f} s "
          f"({1000 * seconds / max(1, result.written):.0f} ms per trial; limit 60 s for 200)")
    shutil.rmtree(root)
    np.testing.assert_equal(result.written, args.trials)


if __name__ == "__main__":
    main()
