"""Learning from trials (#20): label (from truth, by number), export (ogrg, LeRobot v3), fine-tune, reload."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.grasp.geometric import GeometricGraspPredictor
from ogrg_robot.grounders.oracle import OracleGrounder
from ogrg_robot.loop import Services, run_trial
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.perception import Grounding
from ogrg_robot.record import TrialRecorder
from ogrg_robot.rig import open_rig, sim_config
from ogrg_robot.sim import scenes
from trials import label as lab
from trials.export import SkippedTrial, export_trials
from trials.ledger import Ledger

DEMO = "pass the mustard bottle below the sponge"


class WrongObject:
    """Grounds another object than the instruction names (a model that fails in this setting)."""

    name = "wrong"

    def __init__(self, truth, avoid: int):
        self.truth, self.avoid = truth, avoid

    def ground(self, frame, instruction):
        other = next(o.instance_id for o in self.truth.objects()
                     if o.instance_id != self.avoid and (frame.segmentation == o.instance_id).sum() > 200)
        mask = frame.segmentation == other
        return Grounding(mask=mask, score=mask.astype("float32"))


@pytest.fixture(scope="module")
def trials_dir(tmp_path_factory):
    """Three simulated trials: grounded right, grounded wrong, and one whose labels were never given."""
    root = tmp_path_factory.mktemp("trials")
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    ledger = Ledger(root / "ledger.sqlite")
    truth_target = language.resolve(DEMO, rig.truth.objects())

    def factory(trial_id, metadata):
        return TrialRecorder(root / "recordings" / f"{trial_id}.rrd", trial_id, metadata)

    base = Services(grounder=OracleGrounder(rig.truth), predictor=GeometricGraspPredictor(),
                    kinematics=ArmKinematics(), ledger=ledger, recorder_factory=factory)
    ids = []
    for grounder in (base.grounder, WrongObject(rig.truth, truth_target), base.grounder):
        rig.world.start_case(scenes.demo_scene(), np.asarray(rig.config.home_q))
        ids.append(run_trial(rig, replace(base, grounder=grounder), DEMO).trial_id)
    rig.close()
    # A real rig's trial before anyone labelled it: no labels at all.
    ledger.update(ids[2], grounding_correct=None, grasp_success=None, label_source=None)
    # As if the loop had not labelled them: --from-truth does it from the recordings.
    for trial_id in ids[:2]:
        ledger.update(trial_id, grounding_correct=None, grasp_success=None, label_source=None)
    return root, ids, truth_target


def test_from_truth_labels_and_a_wrong_grounding_gets_the_true_mask(trials_dir):
    root, (right, wrong, _), _ = trials_dir
    ledger = Ledger(root / "ledger.sqlite")
    row = lab.label_from_truth(ledger, right)
    assert row["grounding_correct"] is True and row["grasp_success"] is True
    assert row["label_source"] == "ground_truth" and row["correction_path"] is None
    row = lab.label_from_truth(ledger, wrong)
    assert row["grounding_correct"] is False and row["grasp_success"] is False
    assert "ground truth instance" in row["correction_note"]
    mask = lab.load_mask(row["correction_path"])
    from trials.recorded import read_trial

    recorded = read_trial(row["recording_path"])
    # The true object's mask is not the wrongly grounded one, and is object-sized.
    assert mask.sum() > 200 and (mask & recorded.mask).sum() < 0.05 * mask.sum()


def test_a_correction_by_number_survives_reopening_the_ledger(trials_dir, tmp_path):
    root, (_, wrong, _), _ = trials_dir
    import shutil

    db = tmp_path / "ledger.sqlite"
    shutil.copy(root / "ledger.sqlite", db)
    picture, n = lab.objects_picture(Ledger(db), wrong)
    assert picture.is_file() and n >= 3  # two bottles and the sponge, at least
    with pytest.raises(Exception, match="numbers"):
        lab.correct_by_number(Ledger(db), wrong, n + 1)
    lab.correct_by_number(Ledger(db), wrong, 1, grasped=False)
    row = Ledger(db).get(wrong)  # a new process would open it so
    assert row["grounding_correct"] is False and row["correction_note"].startswith("object 1 on")
    from trials.objects import segment_objects
    from trials.recorded import read_trial

    first = segment_objects(read_trial(row["recording_path"]).frame)[0]
    assert np.array_equal(lab.load_mask(row["correction_path"]), first)


def test_an_old_ledger_gains_the_correction_columns(tmp_path):
    db = tmp_path / "old.sqlite"
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE trials (id TEXT PRIMARY KEY, started_at TEXT NOT NULL, status TEXT NOT NULL)")
        conn.execute("INSERT INTO trials VALUES ('t1', '2026-01-01T00:00:00', 'done')")
    ledger = Ledger(db)
    row = ledger.correct("t1", tmp_path / "m.npz", "object 2")
    assert row["correction_path"] == str(tmp_path / "m.npz") and row["grounding_correct"] is False


def test_export_ogrg_skips_unlabelled_and_corrupt_and_trains(trials_dir, tmp_path, one_torch_thread):
    root, (right, wrong, unlabelled), _ = trials_dir
    ledger = Ledger(root / "ledger.sqlite")
    lab.label_from_truth(ledger, right)
    lab.label_from_truth(ledger, wrong)
    # A labelled trial whose recording is corrupt: skipped with a warning naming it.
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"RRF2" + bytes(60))
    broken = ledger.start(rig="sim", instruction=DEMO)
    ledger.finish(broken, grounding_correct=True, grasp_success=True, recording_path=str(bad), label_source="label")
    out = tmp_path / "export"
    with pytest.warns(SkippedTrial, match=broken):
        result = export_trials(ledger.rows(), out)
    assert result.written == 2 and [t for t, _ in result.skipped] == [broken]
    manifest = json.loads((out / "export.json").read_text())
    assert [e["trial_id"] for e in manifest["trials"]] == [right, wrong]
    assert unlabelled not in json.dumps(manifest)
    with np.load(out / "scene_000000.npz") as a, np.load(out / "scene_000001.npz") as b:
        assert set(a.files) >= {"rgb", "depth", "segmentation", "K", "T_base_camera", "instructions", "grasps"}
        assert json.loads(str(a["instructions"]))[0]["target"] == 1  # confirmed: the grounded mask
        assert a["grasps"].shape == (1, 5) and a["grasps"][0, 3] == 1.0  # a success at the executed pixel
        assert json.loads(str(b["instructions"]))[0]["target"] == 2  # corrected: the true mask
        assert b["grasps"].shape == (0, 5)  # a grasp on the wrong object teaches the MGN nothing
        assert b["masks"].shape[0] == 2
    # Fine-tune two steps from the shipped checkpoints, with simulated scenes mixed in, and reload.
    import ogrg_robot
    from ogrg_robot.cli.train import TrainRequest, run_training
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_mgn, load_ogrg
    from ogrg_robot.model.inference import OGRGGrounder
    from ogrg_robot.model.mgn_grasp import MGNGraspPredictor
    from ogrg_robot.sim.collect import CollectConfig, SceneCollector, scene_path

    weights = Path(ogrg_robot.__file__).parent / "weights"
    sim_dir = tmp_path / "sim"
    sim_dir.mkdir()
    collector = SceneCollector(CollectConfig(out_dir=sim_dir, scenes=1, grasps_per_scene=1, max_objects=3))
    np.savez_compressed(scene_path(sim_dir, 0), **collector.collect_scene(0))
    collector.rig.close()
    for task, init in (("mgn", weights / "mgn-tiny.safetensors"), ("rga", weights / "ogrg-tiny-rga.safetensors")):
        request = TrainRequest(
            task=task, data=[out], preset="tiny", out=tmp_path / f"run-{task}", steps=2, epochs=None, batch_size=1,
            lr=1e-5, weight_decay=None, poly_power=None, workers=0, checkpoint_every=None, seed=0, image_size=None,
            threads=1, resume=False, export=tmp_path / f"{task}.safetensors", init=init, freeze_text=task == "rga",
            reference_loss=0.0, flip_augment=False, version=None, visual_weights=None, text_weights=None,
            depth_weights=None, data_dir=tmp_path, mix_sim=[sim_dir], mix_ratio=0.5)
        assert run_training(request) == 0
    from trials.recorded import read_trial

    recorded = read_trial(ledger.get(right)["recording_path"])
    model, config = load_ogrg(tmp_path / "rga.safetensors")
    grounding = OGRGGrounder(model, load_tokenizer(config.text), config).ground(recorded.frame, DEMO)
    assert grounding.mask.shape == recorded.frame.depth.shape
    mgn, mgn_config = load_mgn(tmp_path / "mgn.safetensors")
    grasp = MGNGraspPredictor(mgn, mgn_config).predict(recorded.frame, Grounding(mask=recorded.mask))
    assert grasp is not None and recorded.mask[int(round(grasp.v)), int(round(grasp.u))]


def test_a_wrong_grounding_left_as_the_simulated_trial_labelled_it_is_named_until_corrected(trials_dir, tmp_path):
    """A simulated trial labels itself from the simulator's verdict, without the right object's mask: the export
    says which trials teach the grounder nothing, and `label --from-truth` gives them their correction."""
    import shutil

    from typer.testing import CliRunner

    from trials.cli import app

    root, (right, wrong, _), _ = trials_dir
    shutil.copy(root / "ledger.sqlite", tmp_path / "ledger.sqlite")
    ledger = Ledger(tmp_path / "ledger.sqlite")
    lab.label_from_truth(ledger, right)
    ledger.update(wrong, grounding_correct=False, grasp_success=False, label_source="ground_truth",
                  correction_path=None, correction_note=None)  # as the loop leaves it
    assert export_trials(ledger.rows(), tmp_path / "a").uncorrected == [wrong]
    run = CliRunner().invoke(app, ["export", str(tmp_path / "b"), "--data-dir", str(tmp_path)])
    assert run.exit_code == 0, run.output
    assert wrong in run.output and "teach the grounder nothing" in run.output and right not in run.output
    lab.label_from_truth(ledger, wrong)
    result = export_trials(ledger.rows(), tmp_path / "c")
    assert result.uncorrected == []
    entries = json.loads((tmp_path / "c" / "export.json").read_text())["trials"]
    assert [e["corrected"] for e in entries] == [False, True]


def test_lerobot_export_reads_back_against_the_v3_schema(trials_dir, tmp_path):
    import pyarrow.parquet as pq

    root, (right, wrong, unlabelled), _ = trials_dir
    ledger = Ledger(root / "ledger.sqlite")
    lab.label_from_truth(ledger, right)
    lab.label_from_truth(ledger, wrong)
    out = tmp_path / "lerobot"
    result = export_trials(ledger.rows(), out, fmt="lerobot")
    assert result.written == 2
    info = json.loads((out / "meta" / "info.json").read_text())
    # The published v3.0 info.json keys and the features every LeRobot frame has.
    assert info["codebase_version"] == "v3.0"
    assert {"robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size", "fps", "splits",
            "data_path", "video_path", "features"} <= set(info)
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert {"timestamp", "frame_index", "episode_index", "index", "task_index"} <= set(info["features"])
    data = pq.read_table(out / "data" / "chunk-000" / "file-000.parquet")
    episodes = pq.read_table(out / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    tasks = pq.read_table(out / "meta" / "tasks.parquet")
    assert set(data.column_names) == set(info["features"])
    assert data.num_rows == info["total_frames"] == sum(episodes.column("length").to_pylist())
    assert {"episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
            "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"} <= set(episodes.column_names)
    assert episodes.column("ogrg/trial_id").to_pylist() == [right, wrong]
    assert tasks.column("task").to_pylist() == [DEMO]
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    # Timestamps follow fps within each episode; the frame decodes back to the recorded image.
    first = data.filter(data.column("episode_index").to_numpy() == 0)
    assert np.allclose(np.diff(first.column("timestamp").to_numpy()), 1 / info["fps"], atol=1e-4)
    import cv2

    png = first.column("observation.images.rgb")[0].as_py()["bytes"]
    from trials.recorded import read_trial

    rgb = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    assert np.array_equal(rgb, read_trial(ledger.get(right)["recording_path"]).frame.rgb)


class FixedGrasp:
    """A grasp predictor that always answers one grasp (as an MGN would, blocked on this scene)."""

    name = "fixed"

    def __init__(self, grasp):
        self.grasp = grasp

    def predict(self, frame, grounding):
        return self.grasp


def test_a_grasp_blocked_on_the_way_down_is_labelled_failed_from_truth_and_exported_as_a_negative(tmp_path):
    # The sugar box beside a soup can of tests/test_checked_pick_turns.py: closing 15 degrees off the box's short
    # side, one open finger comes down on the can and the simulated arm is stopped.
    from test_checked_pick_turns import _scene, _seen

    from ogrg_robot.loop import TrialAborted
    from ogrg_robot.sim.rig import open_sim_rig

    rig = open_sim_rig(sim_config())
    ledger = Ledger(tmp_path / "ledger.sqlite")
    try:
        _, _, blocked, _ = _seen(rig)
        rig.world.start_case(_scene(), np.asarray(rig.config.home_q))

        def factory(trial_id, metadata):
            return TrialRecorder(tmp_path / "recordings" / f"{trial_id}.rrd", trial_id, metadata)

        services = Services(grounder=OracleGrounder(rig.truth), predictor=FixedGrasp(blocked),
                            kinematics=ArmKinematics(), ledger=ledger, recorder_factory=factory)
        with pytest.raises(TrialAborted, match="blocked") as aborted:
            run_trial(rig, services, "pass me the sugar box")
    finally:
        rig.close()
    trial_id = aborted.value.outcome.trial_id
    assert ledger.get(trial_id)["status"] == "aborted"
    row = lab.label_from_truth(ledger, trial_id)
    assert row["grounding_correct"] is True and row["grasp_success"] is False  # a failed grasp, not "unknown"
    out = tmp_path / "export"
    assert export_trials(ledger.rows(), out).written == 1
    with np.load(out / "scene_000000.npz") as scene:
        (u, v, _, label, _), = scene["grasps"]
    assert label == 0.0 and (u, v) == pytest.approx((blocked.u, blocked.v))
