"""Issue #20's demonstration: learn from your own trials on a rig the shipped model has never seen.

The rig: rigs/shifts/tilt55.toml, a camera beside the table tilted 55 degrees (training draws 0-30 degrees, the
shifted benchmark 30-38). Steps, each skipped when its output exists (rerun to resume):
  1. TRIALS recorded trials there with the shipped models (paper-protocol scenes and instructions of seed 9100,
     never the test seed 4242), in a data folder of their own: a ledger and a recording per trial, as `ogrg trial`
     writes them;
  2. each labelled from the ground truth in its recording (`ogrg trials label ID --from-truth`), a wrong grounding
     with the right object's mask;
  3. for each N in LEVELS: the first N labelled trials exported (`ogrg trials export`), the RGA and the MGN
     fine-tuned on them from the shipped weights with simulated scenes mixed in (`ogrg train --init ...
     --mix-sim ... --mix-ratio 0.5`), then `ogrg eval` on CASES fresh cases (seed 4242) of the tilted rig and of
     the clean one. N = 0 is the shipped models.
  4. A table with Wilson intervals (scipy) and a plot of success against N.

    python benchmarks/adapt_from_trials.py [--trials 200] [--levels 0 50 100 200] [--cases 300] [--out runs/adapt]
        [--mix-sim DIR ...] [--rga-steps 300] [--mgn-steps 600 | --mgn-passes P] [--mgn-lr 2.5e-4] [--seed 0]

A run's defaults are the first recipe's; the newest figures in docs/results.md are `--mgn-passes 4 --mix-sim
runs/data/train-rand-21-600 runs/data/train-grasps-v2 --out runs/adapt-j` (0540fe5; adapt-g: the same at 4bfe335,
adapt-e at 806dc83, older ones with train-rand-21, all before step 2 corrected every wrong grounding).
Another recipe wants its own --out (the trials can be shared: copy OUT/trials and OUT/n0).

About 30 minutes on two idle cores (trials ~4 min, each level's fine-tune ~3 min and its two evaluations ~4 min).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "rigs/shifts/tilt55.toml"
WEIGHTS = ROOT / "ogrg_robot/weights"
OGRG = [str(Path(sys.executable).parent / "ogrg")]  # the venv's command
TRIAL_SEED = 9100  # the trials' scenes: never the test seed
TEST_SEED = 4242


def run(cmd: list[str], log: Path) -> None:
    """Run one ogrg command, its output in ``log``; stop the script if it fails."""
    print("+", " ".join(str(c) for c in cmd), flush=True)
    with open(log, "w") as out:
        done = subprocess.run([str(c) for c in cmd], check=False, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT)
    if done.returncode:
        sys.exit(f"failed ({done.returncode}): see {log}")


def record_trials(data_dir: Path, trials: int) -> None:
    """``trials`` recorded trials on the tilted rig with the shipped models (skipped when the ledger has them)."""
    from ogrg_robot import paths
    from ogrg_robot import services as svc
    from ogrg_robot.assets import panda_urdf_path
    from ogrg_robot.evaluate import open_eval_rig, paper_cases, run_cases
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.record import TrialRecorder
    from ogrg_robot.rig import load_config
    from trials.ledger import Ledger

    ledger = Ledger(paths.ledger_path(data_dir))
    if len(ledger) >= trials:
        return
    if len(ledger):
        sys.exit(f"{data_dir} holds {len(ledger)} of {trials} trials from a stopped run: remove it and rerun")
    rig = open_eval_rig(load_config(str(RIG)))
    try:
        kinematics = ArmKinematics.for_rig(rig.config.tool, rig.is_real)
        recordings = paths.recordings_dir(data_dir)

        def recorder(trial_id: str, metadata: dict) -> TrialRecorder:
            return TrialRecorder(recordings / f"{trial_id}.rrd", trial_id, metadata, urdf_path=panda_urdf_path(),
                                 fk=kinematics.fk)

        services = svc.build_services(rig, svc.resolve_choice("auto", "auto", "rga"), kinematics=kinematics,
                                      ledger=ledger, recorder_factory=recorder)
        # Cases that draw no valid instruction are skipped, so ask for a few more than needed.
        cases = paper_cases(trials + trials // 10, TRIAL_SEED)
        done = 0

        def count() -> None:
            nonlocal done
            done += 1
            print(f"\rtrials: {done}", end="", flush=True)

        run_cases(TRIAL_SEED, cases, rig, services, on_case=count)
        print()
    finally:
        rig.close()


def label_all(data_dir: Path) -> list[dict]:
    """Label every trial from its recording's ground truth, a wrong grounding with the right object's mask; the
    ledger's rows, oldest first.

    A simulated trial labels itself from the simulator's verdict when it ends, but without that mask: a wrongly
    grounded trial left so would teach the grounder nothing (before 2026-12-25, 35-39 of 40 were)."""
    from ogrg_robot import paths
    from ogrg_robot.errors import OgrgError
    from trials.label import label_from_truth
    from trials.ledger import Ledger

    ledger = Ledger(paths.ledger_path(data_dir))
    for row in ledger.rows():
        uncorrected = not row.get("grounding_correct") and not row.get("correction_path")
        if row.get("label_source") != "ground_truth" or uncorrected:
            try:
                label_from_truth(ledger, row["id"])
            except OgrgError as exc:  # e.g. the named object hidden from the camera: no mask to learn from
                print(f"warning: {exc}", file=sys.stderr)
    return ledger.rows()


def wilson(successes: int, n: int) -> tuple[float, float]:
    from scipy.stats import binomtest

    ci = binomtest(successes, n).proportion_ci(method="wilson")
    return 100 * ci.low, 100 * ci.high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 50, 100, 200])
    parser.add_argument("--cases", type=int, default=300)
    parser.add_argument("--out", type=Path, default=ROOT / "runs/adapt")
    parser.add_argument("--mix-sim", type=Path, nargs="+", default=[ROOT / "runs/data/train-rand-21"],
                        help="folders of simulated scenes mixed into the fine-tunes (collected with `ogrg collect`)")
    parser.add_argument("--rga-steps", type=int, default=300)
    parser.add_argument("--mgn-steps", type=int, default=600)
    parser.add_argument("--mgn-passes", type=float, default=None,
                        help="size the MGN's fine-tune by passes over the trials instead (steps = passes x N x 2 / 32)")
    parser.add_argument("--mgn-lr", type=float, default=2.5e-4)
    parser.add_argument("--seed", type=int, default=0,
                        help="the fine-tunes' seed (data order, random ops): another seed measures their spread")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    if max(args.levels) > args.trials:
        sys.exit(f"--levels go up to {max(args.levels)} but --trials is {args.trials}")
    for folder in args.mix_sim:
        if not (folder / "manifest.json").exists() and not any(folder.glob("scene_*.npz")):
            sys.exit(f"no simulated scenes in {folder}: collect some with `ogrg collect --out {folder}`")
    mix = [arg for folder in args.mix_sim for arg in ("--mix-sim", folder)]
    out: Path = args.out
    data_dir = out / "trials"
    out.mkdir(parents=True, exist_ok=True)

    record_trials(data_dir, args.trials)
    rows = [r for r in label_all(data_dir) if r.get("label_source") == "ground_truth"][: args.trials]
    print(f"{len(rows)} labelled trials: {sum(bool(r['grasp_success']) for r in rows)} lifted, "
          f"{sum(bool(r['grounding_correct']) for r in rows)} grounded")

    from trials.export import MANIFEST, export_trials

    results = []
    for n in args.levels:
        level = out / f"n{n}"
        level.mkdir(exist_ok=True)
        rga, mgn = WEIGHTS / "ogrg-tiny-rga.safetensors", WEIGHTS / "mgn-tiny.safetensors"
        if n:
            export = level / "export"
            if not (export / MANIFEST).exists():
                export_trials(rows[:n], export)
            rga, mgn = level / "rga.safetensors", level / "mgn.safetensors"
            if not rga.exists():
                run([*OGRG, "train", "--task", "rga", "--data", export, *mix, "--mix-ratio", "0.5",
                     "--init", WEIGHTS / "ogrg-tiny-rga.safetensors", "--freeze-text", "--image-size", "160",
                     "--steps", args.rga_steps, "--batch-size", "8", "--lr", "1e-4", "--threads", "2",
                     "--seed", args.seed, "--out", level / "run-rga"], level / "train-rga.log")
                run([*OGRG, "model", "export", level / "run-rga", rga, "--mask-threshold", "0.4"],
                    level / "export-rga.log")
            if not mgn.exists():
                steps = args.mgn_steps if args.mgn_passes is None else max(10, round(args.mgn_passes * n * 2 / 32))
                run([*OGRG, "train", "--task", "mgn", "--data", export, *mix, "--mix-ratio", "0.5",
                     "--init", WEIGHTS / "mgn-tiny.safetensors", "--steps", steps, "--batch-size", "32",
                     "--lr", args.mgn_lr, "--threads", "2", "--seed", args.seed, "--out", level / "run-mgn",
                     "--export", mgn],
                    level / "train-mgn.log")
        for setting, rig in (("tilted-55", RIG), ("clean", "sim")):
            report = level / f"eval-{setting}.json"
            if not report.exists():
                run([*OGRG, "eval", "--protocol", "paper", "--cases", args.cases, "--seed", TEST_SEED, "--rig", rig,
                     "--checkpoint", rga, "--mgn-checkpoint", mgn, "--workers", "2", "--json", report],
                    level / f"eval-{setting}.log")
            r = json.loads(report.read_text())
            cases = sum(s["n"] for s in r["settings"].values())
            lifted = round(r["overall_grasp_success"] * cases / 100)
            results.append({"setting": setting, "labelled_trials": n, "cases": cases,
                            "grounding": r["overall_grounding"], "grasp_success": r["overall_grasp_success"],
                            "wilson": wilson(lifted, cases)})
    (out / "results.json").write_text(json.dumps(results, indent=1))
    print(f"{'setting':<11}{'labelled':>9}{'cases':>7}{'grounded %':>12}{'grasp %':>9}  95% Wilson")
    for r in results:
        print(f"{r['setting']:<11}{r['labelled_trials']:>9}{r['cases']:>7}{r['grounding']:>12.1f}"
              f"{r['grasp_success']:>9.1f}  [{r['wilson'][0]:.1f}, {r['wilson'][1]:.1f}]")
    plot(results, out / "adapt-from-trials.png")


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    for setting in dict.fromkeys(r["setting"] for r in results):
        rows = [r for r in results if r["setting"] == setting]
        x = [r["labelled_trials"] for r in rows]
        y = [r["grasp_success"] for r in rows]
        err = [[v - r["wilson"][0] for v, r in zip(y, rows)], [r["wilson"][1] - v for v, r in zip(y, rows)]]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=setting)
    ax.set_xlabel("labelled trials on the tilted rig")
    ax.set_ylabel("grasp success % (300 cases)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    print(f"plot: {path}")


if __name__ == "__main__":
    main()
