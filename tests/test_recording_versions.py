"""Recordings across rerun upgrades: a recording names the versions that wrote it, and replay of one from
another rerun release says how to migrate it instead of failing far from the cause."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun

from ogrg_robot import record as R
from ogrg_robot import replay
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame

BIN = Path(sys.executable).parent
INSTALLED = tuple(int(x) for x in rerun.__version__.split(".")[:3])


def write_recording(path: Path) -> Path:
    depth = np.full((24, 32), 0.8, np.float32)
    frame = RGBDFrame(np.full((24, 32, 3), 90, np.uint8), depth, CameraIntrinsics(30.0, 30.0, 16.0, 12.0, 32, 24),
                      np.eye(4), 0.0)
    with R.TrialRecorder(path, "t-versions", {"rig": "sim"}) as rec:
        rec.log_instruction("pick the red box", "attribute")
        rec.log_frame(frame)
        rec.log_phase("perceive", 0.01)
        rec.log_verdict({"status": "done"})
    return path


def with_writer_version(path: Path, minor: int) -> Path:
    """The file as another rerun release would have headed it: the header's minor version byte changed."""
    data = bytearray(path.read_bytes())
    data[5] = minor
    out = path.with_name(f"v{minor}.rrd")
    out.write_bytes(bytes(data))
    return out


def ogrg(*args: str, data_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OGRG_DATA_DIR": str(data_dir)}
    return subprocess.run([str(BIN / "ogrg"), *args], capture_output=True, text=True, env=env, timeout=120)


def test_a_recording_carries_its_schema_and_rerun_versions(tmp_path):
    path = write_recording(tmp_path / "t.rrd")
    assert replay.rrd_writer_version(path) == INSTALLED  # the file header: what rerun checks
    summary = replay.summarize(path)
    assert summary.metadata["recording_schema"] == R.RECORDING_SCHEMA
    assert summary.metadata["rerun_version"] == rerun.__version__
    assert f"written by: rerun {rerun.__version__}, recording schema {R.RECORDING_SCHEMA}" in summary.format()


def test_a_recording_from_an_older_rerun_names_the_migrate_command_and_reads_after_it(tmp_path):
    old = with_writer_version(write_recording(tmp_path / "t.rrd"), 24)  # rerun 0.24.0
    with pytest.raises(OgrgError, match=r"written by rerun 0\.24\.0 .* `rerun rrd migrate .*v24\.rrd`"):
        replay.summarize(old)
    proc = ogrg("replay", str(old), "--headless", data_dir=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "rerun rrd migrate" in proc.stderr, proc.stderr
    # Doing what it says works: rerun rewrites the file for the installed release.
    migrated = subprocess.run([str(BIN / "rerun"), "rrd", "migrate", str(old)], capture_output=True, text=True,
                              timeout=120)
    assert migrated.returncode == 0, migrated.stdout + migrated.stderr
    assert replay.summarize(old).instruction == "pick the red box"


def test_a_recording_from_a_newer_rerun_says_migrate_cannot_go_back(tmp_path):
    new = with_writer_version(write_recording(tmp_path / "t.rrd"), INSTALLED[1] + 1)
    with pytest.raises(OgrgError, match="newer than the installed .* only upgrades"):
        replay.load_trial_inputs(new)
    with pytest.raises(OgrgError, match="only upgrades"):
        replay.open_viewer(new)


def test_a_recording_of_a_newer_schema_is_refused_in_one_line(tmp_path, monkeypatch):
    ours = R.RECORDING_SCHEMA
    monkeypatch.setattr(R, "RECORDING_SCHEMA", ours + 1)  # written by a later ogrg-robot ...
    path = write_recording(tmp_path / "t.rrd")
    monkeypatch.setattr(R, "RECORDING_SCHEMA", ours)  # ... read by this one
    with pytest.raises(OgrgError, match=f"recording schema {ours + 1}, newer than this ogrg-robot reads \\({ours}\\)"):
        replay.summarize(path)


def test_a_file_that_is_not_a_recording_gives_one_line(tmp_path):
    junk = tmp_path / "notes.rrd"
    junk.write_text("these are my notes, not a recording\n")
    with pytest.raises(OgrgError, match="is not a rerun recording"):
        replay.summarize(junk)
    proc = ogrg("replay", str(junk), "--headless", data_dir=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "not a rerun recording" in proc.stderr and "Traceback" not in proc.stderr
