"""Replay reads recordings back: summaries, the recorded inputs, and a model re-run on them."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import record as R
from ogrg_robot import replay
from ogrg_robot.cli.replay import find_recording
from ogrg_robot.errors import OgrgError
from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import CameraIntrinsics, JointState, RGBDFrame
from ogrg_robot.perception import Grounding, PixelGrasp
from trials.ledger import Ledger

RERUN = str(Path(sys.executable).with_name("rerun"))
H, W = 60, 80


def two_box_frame() -> RGBDFrame:
    """A table at 0.8 m seen from above with two boxes: left (red) and right (blue)."""
    rgb = np.full((H, W, 3), 200, np.uint8)
    depth = np.full((H, W), 0.8, np.float32)
    depth[20:40, 10:25] = 0.72
    rgb[20:40, 10:25] = (220, 30, 30)
    depth[22:38, 50:70] = 0.74
    rgb[22:38, 50:70] = (30, 30, 220)
    depth[0, :] = np.nan
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.5, 0.0, 0.8]
    return RGBDFrame(rgb, depth, CameraIntrinsics(70.0, 70.0, 40.0, 30.0, W, H), T, 3.25)


class ColourGrounder:
    """Grounds 'red' or 'blue' by colour (a stand-in for a checkpoint; same protocol)."""

    def __init__(self, colour: str | None = None):
        self.colour = colour
        self.name = f"colour-{colour or 'from-instruction'}"

    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        colour = self.colour or ("red" if "red" in instruction else "blue")
        channel = 0 if colour == "red" else 2
        mask = (frame.rgb[..., channel] > 150) & (frame.rgb[..., 1] < 100)
        return Grounding(mask, score=mask.astype(np.float32))


class CentroidGrasp:
    """A grasp at the mask's centroid, closing at ``angle``."""

    def __init__(self, angle: float = 0.0):
        self.angle = angle
        self.name = f"centroid-{angle:.2f}"

    def predict(self, frame: RGBDFrame, grounding: Grounding) -> PixelGrasp | None:
        vs, us = np.nonzero(grounding.mask)
        if len(us) == 0:
            return None
        u, v = float(us.mean()), float(vs.mean())
        return PixelGrasp(u, v, self.angle, 0.04, float(frame.depth[int(v), int(u)]), 0.8)


def record_trial(path: Path, trial_id: str, instruction: str, grounder, predictor, finish: bool = True,
                 **metadata) -> None:
    frame = two_box_frame()
    metadata = {"rig": "sim", "method": grounder.name, "scene_id": "two-boxes", **metadata}
    with R.TrialRecorder(path, trial_id, metadata) as rec:
        rec.log_instruction(instruction, "attribute")
        rec.log_frame(frame)
        rec.log_phase("perceive", 0.04)
        grounding = grounder.ground(frame, instruction)
        rec.log_grounding(grounding)
        rec.log_phase("ground", 0.21)
        grasp = predictor.predict(frame, grounding)
        rec.log_grasp(grasp, grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera))
        rec.log_phase("grasp", 0.03)
        q = np.zeros(7)
        rec.log_joint_states([JointState(q + 0.01 * i, np.zeros(7), 0.1 * i) for i in range(11)], "approach")
        rec.log_phase("execute", 1.0)
        if finish:
            rec.log_verdict({"grounding_correct": True, "grasp_success": False})


def test_summary_lists_entities_phases_verdict_and_instruction(tmp_path):
    path = tmp_path / "t1.rrd"
    record_trial(path, "t1", "pick the red box", ColourGrounder(), CentroidGrasp())
    summary = replay.summarize(path)
    assert summary.trial_id == "t1"
    assert summary.instruction == "pick the red box" and summary.instruction_kind == "attribute"
    assert list(summary.phases) == ["perceive", "ground", "grasp", "execute"]
    assert summary.phases["ground"] == pytest.approx(0.21)
    assert summary.verdict == {"grounding_correct": True, "grasp_success": False}
    assert summary.metadata["scene_id"] == "two-boxes"
    assert "/" + R.RGB in summary.entities and "/" + R.TARGET_MASK in summary.entities
    assert summary.duration_s >= 1.0  # the 1 s motion is on the timeline
    assert summary.complete
    text = summary.format()
    assert "pick the red box" in text and "ground 0.21 s" in text and "grasp_success" in text


def test_recorded_inputs_come_back_as_they_were_logged(tmp_path):
    path = tmp_path / "t2.rrd"
    record_trial(path, "t2", "pick the red box", ColourGrounder(), CentroidGrasp(0.4))
    frame, instruction, mask, grasp = replay.load_trial_inputs(path)
    original = two_box_frame()
    assert instruction == "pick the red box"
    assert np.array_equal(frame.rgb, original.rgb)
    assert np.array_equal(np.isnan(frame.depth), np.isnan(original.depth))
    assert np.allclose(frame.depth, original.depth, equal_nan=True)
    assert frame.intrinsics == original.intrinsics
    assert np.allclose(frame.T_base_camera, original.T_base_camera, atol=1e-6)
    assert np.array_equal(mask, ColourGrounder().ground(original, "red").mask)
    expected = CentroidGrasp(0.4).predict(original, ColourGrounder().ground(original, "red"))
    assert (grasp.u, grasp.v, grasp.angle, grasp.width, grasp.depth) == pytest.approx(
        (expected.u, expected.v, expected.angle, expected.width, expected.depth))


class TableAwareGrasp(CentroidGrasp):
    """Notes the table height it predicts with, as the MGN's collision check reads it."""

    def __init__(self):
        super().__init__(0.0)
        self.table_z = 0.0
        self.seen: list[float] = []

    def predict(self, frame, grounding):
        self.seen.append(self.table_z)
        return super().predict(frame, grounding)


def test_rerun_checks_grasps_against_the_recorded_rigs_table(tmp_path):
    """A rig whose table is 12 cm above its base: the re-run grasp check must ignore that table, not z = 0."""
    raised, older = tmp_path / "raised.rrd", tmp_path / "older.rrd"
    record_trial(raised, "raised", "pick the red box", ColourGrounder(), CentroidGrasp(), table_z=0.12)
    record_trial(older, "older", "pick the red box", ColourGrounder(), CentroidGrasp())  # recorded before table_z
    predictor = TableAwareGrasp()
    rows = replay.compare_with([raised, older], ColourGrounder(), predictor)
    assert [r["trial_id"] for r in rows] == ["raised", "older"]
    assert predictor.seen == [0.12, 0.0] and predictor.table_z == 0.0


def test_rerun_with_another_model_reports_what_changes(tmp_path):
    paths = []
    for i, instruction in enumerate(["pick the red box", "pick the blue box"]):
        paths.append(tmp_path / f"trial{i}.rrd")
        record_trial(paths[-1], f"trial{i}", instruction, ColourGrounder(), CentroidGrasp(0.0))

    same = replay.compare_with(paths, ColourGrounder(), CentroidGrasp(0.0))
    assert [r["target_changed"] for r in same] == [False, False]
    assert [r["grasp_changed"] for r in same] == [False, False]
    assert same[0]["mask_iou"] == pytest.approx(1.0) and same[0]["grasp_distance_px"] == pytest.approx(0.0)

    # A "model" that always grounds the blue box: trial 0's target and grasp move, trial 1's do not.
    blue = replay.compare_with(paths, ColourGrounder("blue"), CentroidGrasp(0.0))
    assert [r["target_changed"] for r in blue] == [True, False]
    assert [r["grasp_changed"] for r in blue] == [True, False]
    assert blue[0]["mask_iou"] == 0.0 and blue[0]["grasp_distance_px"] > 30

    # Same target, grasp turned by 30 degrees: only the grasp changes; 10 degrees is within tolerance.
    turned = replay.compare_with(paths[:1], ColourGrounder(), CentroidGrasp(np.radians(30)))[0]
    assert not turned["target_changed"] and turned["grasp_changed"]
    assert turned["grasp_angle_change_deg"] == pytest.approx(30.0)
    slight = replay.compare_with(paths[:1], ColourGrounder(), CentroidGrasp(np.radians(10)))[0]
    assert not slight["grasp_changed"]
    table = replay.format_comparison(blue)
    assert "1/2 targets and 1/2 grasps changed" in table


def test_a_half_turn_is_the_same_grasp():
    assert replay.grasp_angle_change_deg(np.radians(85), np.radians(-85)) == pytest.approx(10.0)
    assert replay.grasp_angle_change_deg(0.0, np.pi) == pytest.approx(0.0)


def test_trial_id_resolves_through_the_ledger(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    trial_id = ledger.start(rig="sim", method="m")
    path = tmp_path / "recordings" / f"{trial_id}.rrd"
    record_trial(path, trial_id, "pick the red box", ColourGrounder(), CentroidGrasp())
    ledger.finish(trial_id, recording_path=str(path))
    assert find_recording(trial_id, tmp_path) == path
    assert find_recording(str(path), tmp_path) == path
    with pytest.raises(OgrgError, match="no trial 'nope'"):
        find_recording("nope", tmp_path)
    with pytest.raises(OgrgError, match="does not exist"):
        find_recording(str(tmp_path / "missing.rrd"), tmp_path)


def test_open_viewer_runs_the_rerun_binary_on_the_file(tmp_path, monkeypatch):
    path = tmp_path / "t.rrd"
    record_trial(path, "t", "pick the red box", ColourGrounder(), CentroidGrasp())
    launched = []
    monkeypatch.setattr(replay.subprocess, "Popen", lambda cmd, **kw: launched.append(cmd))
    replay.open_viewer(path)
    assert Path(launched[0][0]).name == "rerun" and Path(launched[0][0]).exists()
    assert launched[0][1:] == [str(path)]


def test_a_recording_whose_writer_was_killed_still_reads_and_can_be_repaired(tmp_path):
    """kill -9 leaves no footer; the data logged so far reads, and ensure_footer completes the file."""
    path = tmp_path / "killed.rrd"
    script = tmp_path / "writer.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time, numpy as np
        sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
        from test_replay import two_box_frame
        from ogrg_robot.hardware import JointState
        from ogrg_robot.record import TrialRecorder
        rec = TrialRecorder({str(path)!r}, "killed", {{"rig": "sim"}})
        rec.log_instruction("pick the red box", "attribute")
        rec.log_frame(two_box_frame())
        rec.rec.flush()
        print("ready", flush=True)
        i = 0
        while True:
            rec.log_joint_states([JointState(np.zeros(7) + 0.001 * i, np.zeros(7), 0.0)], "approach")
            i += 1
            time.sleep(0.01)
    """))
    child = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
    finally:
        child.kill()
        child.wait(timeout=30)
    summary = replay.summarize(path)
    assert not summary.complete and summary.instruction == "pick the red box"
    assert subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True).returncode != 0
    assert replay.ensure_footer(path)
    result = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    frame, instruction, _, _ = replay.load_trial_inputs(path)
    assert instruction == "pick the red box" and np.array_equal(frame.rgb, two_box_frame().rgb)
    assert not replay.ensure_footer(path)  # already complete


def test_replay_command_prints_summaries_and_comparisons(tmp_path):
    ledger = Ledger(tmp_path / "ledger.sqlite")
    trial_id = ledger.start(rig="sim", method="colour")
    path = tmp_path / f"{trial_id}.rrd"
    record_trial(path, trial_id, "pick the red box", ColourGrounder(), CentroidGrasp())
    ledger.finish(trial_id, recording_path=str(path))
    lines: list[str] = []
    assert replay.run_replay_command([find_recording(trial_id, tmp_path)], headless=True, echo=lines.append) == 0
    assert f"trial {trial_id}" in lines[0] and "phases: perceive" in lines[0]
    lines.clear()
    code = replay.run_replay_command([path], grounder=ColourGrounder("blue"), predictor=CentroidGrasp(),
                                     echo=lines.append)
    assert code == 0 and "1/1 targets and 1/1 grasps changed" in lines[0]
    # Without a grasp predictor the grasp comes from the grounder's RGS maps, as in the loop; this one has none.
    with pytest.raises(OgrgError, match="no RGS grasp maps"):
        replay.run_replay_command([path], grounder=ColourGrounder(), echo=lines.append)


class MapsGrounder(ColourGrounder):
    """The colour mask with RGS maps whose quality peaks at the mask's centre, closing at 30 degrees."""

    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        grounding = super().ground(frame, instruction)
        vs, us = np.nonzero(grounding.mask)
        yy, xx = np.mgrid[: frame.depth.shape[0], : frame.depth.shape[1]]
        quality = np.exp(-((xx - us.mean()) ** 2 + (yy - vs.mean()) ** 2) / 8.0).astype(np.float32)
        grounding.maps = {"quality": quality, "angle": np.full_like(quality, np.radians(30)),
                          "width_px": np.full_like(quality, 10.0)}
        return grounding


def test_a_rerun_without_a_grasp_predictor_takes_the_grasp_from_the_rgs_maps(tmp_path):
    path = tmp_path / "t.rrd"
    record_trial(path, "t", "pick the red box", ColourGrounder(), CentroidGrasp())
    (row,) = replay.compare_with([path], MapsGrounder(), None)
    assert row["predictor"] == "rgs-maps" and not row["target_changed"]
    assert row["grasp_distance_px"] < 1.5 and row["grasp_angle_change_deg"] == pytest.approx(30.0, abs=1e-3)


def test_phases_that_take_no_trial_time_are_summarised_in_the_order_they_ran(tmp_path):
    """In simulation the world stands still while the models run: every phase ends at one time stamp."""
    path = tmp_path / "still.rrd"
    with R.TrialRecorder(path, "still", {"rig": "sim"}) as rec:
        rec.attach(lambda: 5.0)
        for name, took in (("perceive", 0.03), ("ground", 0.4), ("grasp", 0.02), ("plan", 0.05)):
            rec.log_phase_start(name)
            rec.log_phase(name, took)
    summary = replay.summarize(path)
    assert list(summary.phases) == ["perceive", "ground", "grasp", "plan"]
    assert summary.phases["ground"] == pytest.approx(0.4)
