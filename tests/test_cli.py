"""The `ogrg` command as a user runs it: help, the README's first trial, clear one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

OGRG = str(Path(sys.executable).parent / "ogrg")


def run(*args: str, data_dir: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OGRG_DATA_DIR": str(data_dir)}
    return subprocess.run([OGRG, *args], capture_output=True, text=True, env=env, timeout=timeout)


def test_help_lists_the_commands(tmp_path):
    proc = run("--help", data_dir=tmp_path)
    assert proc.returncode == 0
    for command in ("trial", "collect", "train", "eval", "replay", "calibrate", "trials", "rig", "model"):
        assert command in proc.stdout


def test_readme_trial_grasps_the_right_bottle_and_is_recorded(tmp_path):
    proc = run("trial", "--instruction", "pass the mustard bottle below the sponge", data_dir=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "method: ogrg+mgn" in proc.stdout  # the shipped model is the simulated rig's default
    assert "right object; grasped" in proc.stdout
    assert "pybullet build time" not in proc.stdout
    (recording,) = (tmp_path / "recordings").glob("*.rrd")
    report = run("trials", "report", "--json", data_dir=tmp_path)
    assert report.returncode == 0 and '"n": 1' in report.stdout.replace("  ", " ")
    replay = run("replay", recording.stem, "--headless", data_dir=tmp_path)
    assert replay.returncode == 0 and "grasp_success" in replay.stdout


def test_bad_input_gives_one_line_errors(tmp_path):
    for args, words in [
        (("trial", "--instruction", ""), "instruction is empty"),
        (("trial", "--instruction", "pass the giraffe", "--grounder", "oracle"), "giraffe"),
        (("trial", "--instruction", "pass the giraffe", "--grounder", "model"), "giraffe"),  # not a guess
        (("trial", "--instruction", "pass the mustard bottle", "--grounder", "oracle"), "3 objects match"),
        (("trial", "--instruction", "pass the red cup", "--rig", str(tmp_path / "none.toml")), "does not exist"),
        (("trial", "--instruction", "x", "--checkpoint", str(tmp_path / "bad.safetensors"), "--grounder", "model"),
         "checkpoint"),
        (("model", "export", str(tmp_path), str(tmp_path / "run.safetensors")), "no training checkpoint"),
    ]:
        if "bad.safetensors" in " ".join(args):
            (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
        proc = run(*args, data_dir=tmp_path)
        assert proc.returncode != 0
        assert words in proc.stderr, (args, proc.stderr)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
