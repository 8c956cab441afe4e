"""A trial recording holds every documented entity, reads back with rerun's reader and verifies."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import record as R
from ogrg_robot.assets import panda_urdf_path
from ogrg_robot.hardware import CameraIntrinsics, JointState, JointTrajectory, RGBDFrame
from ogrg_robot.perception import Grounding, PixelGrasp

RERUN = str(Path(sys.executable).with_name("rerun"))
Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)


def read_entities(path: Path) -> tuple[str, set[str]]:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (store,) = reader.recordings()
    return store.recording_id, {chunk.entity_path for chunk in reader.stream()}


def synthetic_frame(h: int = 48, w: int = 64) -> RGBDFrame:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = np.full((h, w), 0.8, np.float32)
    depth[10:20, 20:30] = 0.74  # an object on the table
    depth[:2] = np.nan  # no reading at the top rows
    T_base_camera = np.eye(4)
    T_base_camera[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking straight down
    T_base_camera[:3, 3] = [0.5, 0.0, 0.8]
    return RGBDFrame(rgb, depth, CameraIntrinsics(60.0, 60.0, w / 2, h / 2, w, h), T_base_camera, 12.5)


def panda_fk():
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(panda_urdf_path()))
    data = model.createData()
    tool = model.getFrameId("panda_grasptarget")

    def fk(q7: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, np.concatenate([q7, [0.04, 0.04]]))
        return pin.updateFramePlacement(model, data, tool).homogeneous.copy()

    return fk


def trajectory(label: str, q_from: np.ndarray, q_to: np.ndarray, n: int = 30) -> JointTrajectory:
    s = np.linspace(0.0, 1.0, n)
    blend = 3 * s**2 - 2 * s**3  # starts and ends at rest
    q = q_from + np.outer(blend, q_to - q_from)
    return JointTrajectory(s * 1.5, q, np.gradient(q, axis=0), np.zeros_like(q), label)


def record_full_trial(path: Path, trial_id: str, urdf: bool = True, fk=None) -> None:
    frame = synthetic_frame()
    mask = np.zeros(frame.depth.shape, bool)
    mask[10:20, 20:30] = True
    grounding = Grounding(mask, score=mask.astype(float) * 0.9, maps={"quality": np.random.rand(12, 16)})
    grasp = PixelGrasp(25.0, 15.0, 0.3, 0.05, 0.74, 0.9, maps={"affordance": np.random.rand(6, 48, 64)})
    q_grasp = Q_HOME + np.array([0.2, 0.3, 0.0, 0.2, 0.0, -0.1, 0.0])
    plan = [trajectory("approach", Q_HOME, q_grasp), trajectory("lift", q_grasp, Q_HOME)]
    metadata = {"rig": "sim", "method": "ogrg", "checkpoint_hash": "abc123", "operator": "test", "scene_id": "s1"}
    with R.TrialRecorder(path, trial_id, metadata, urdf_path=panda_urdf_path() if urdf else None, fk=fk) as rec:
        rec.log_instruction("pick the box left of the mug", "spatial")
        rec.log_phase_start("perceive")
        rec.log_frame(frame)
        rec.log_phase("perceive", 0.05)
        rec.log_phase_start("ground")
        rec.log_grounding(grounding)
        rec.log_phase("ground", 0.12)
        rec.log_grasp(grasp, np.eye(4))
        rec.log_plan(plan)
        for segment in plan:
            states = [JointState(q, np.zeros(7), 100.0 + t) for t, q in zip(segment.times, segment.q)]
            rec.log_joint_states(states, segment.label)
            rec.log_gripper("close" if segment.label == "approach" else "open")
        rec.log_verdict({"status": "done", "grounding_correct": True, "grasp_success": True, "lifted": ["box"]})


def expected_entities(with_robot: bool, with_fk: bool) -> set[str]:
    paths = {
        R.SUMMARY, R.PHASE_STATE, R.STEP_STATE, R.TARGET_POINTS,
        R.METADATA, R.INSTRUCTION, R.PHASES, R.VERDICT, R.EVENTS, R.GRASP_PARAMS,
        f"{R.PHASE_DURATIONS}/perceive", f"{R.PHASE_DURATIONS}/ground",
        R.WORLD, R.CAMERA, R.IMAGE, R.RGB, R.DEPTH, R.TARGET_MASK, R.GRASP_2D, R.POINTS,
        R.GRASP_POSE, R.GRASP_GRIPPER,
        R.GRIPPER_COMMAND, R.GRIPPER_CLOSED,
        R.SCORE_MAP, f"{R.MAPS}/quality", f"{R.MAPS}/affordance_max",
        *(R.joint_entity(R.PLANNED_JOINTS, k) for k in range(7)),
        *(R.joint_entity(R.MEASURED_JOINTS, k) for k in range(7)),
    }
    if with_robot:
        paths |= {R.ROBOT, R.ROBOT_STATIC_TF}
        paths |= {f"{R.ROBOT_JOINTS}/panda_joint{k}" for k in range(1, 8)}
        paths |= {f"{R.ROBOT_JOINTS}/panda_finger_joint{k}" for k in (1, 2)}
        paths |= {f"{R.ROBOT}/panda_link{k}/collision_0" for k in range(8)}
        paths |= {f"{R.ROBOT}/panda_hand/collision_0"}
    if with_fk:
        paths |= {R.TOOL, f"{R.PLANNED_TOOL_PATH}/0_approach", f"{R.PLANNED_TOOL_PATH}/1_lift",
                  f"{R.EXECUTED_TOOL_PATH}/0_approach", f"{R.EXECUTED_TOOL_PATH}/1_lift"}
    return {"/" + p for p in paths}


def test_full_trial_recording_holds_every_entity_and_verifies(tmp_path):
    path = tmp_path / "trial-a.rrd"
    record_full_trial(path, "trial-a", urdf=True, fk=panda_fk())
    recording_id, entities = read_entities(path)
    assert recording_id == "trial-a"
    missing = expected_entities(with_robot=True, with_fk=True) - entities
    assert not missing, f"entities missing from the recording: {sorted(missing)}"
    # Only one mesh set is kept, moved under ROBOT: nothing of the URDF stays at the root.
    assert not any(e.startswith("/panda") for e in entities)
    result = rrd_verify(path)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_layout_shows_the_summary_scene_maps_and_robot_and_only_the_maps_logged(tmp_path):
    from ogrg_robot.replay import stored_layouts

    path = tmp_path / "trial-b.rrd"
    record_full_trial(path, "trial-b", urdf=False)
    *_, final = stored_layouts(path)
    origins = {v.origin.strip("/") for v in final}
    assert {R.SUMMARY, R.IMAGE, R.WORLD, R.SCORE_MAP, f"{R.MAPS}/affordance_max", f"{R.MAPS}/quality"} <= origins
    assert f"{R.MAPS}/angle" not in origins  # this trial logged no angle map
    names = {v.name for v in final}
    assert "score (0 to 1)" in names  # the range is in the tab's name


def test_a_map_of_any_name_gets_a_view_of_its_own(tmp_path):
    from ogrg_robot.replay import stored_layouts

    path = tmp_path / "trial-m.rrd"
    with R.TrialRecorder(path, "trial-m", {}) as rec:
        rec.log_grounding(Grounding(np.zeros((8, 8), bool), maps={"sin2": np.zeros((8, 8))}))
    *_, final = stored_layouts(path)
    assert f"{R.MAPS}/sin2" in {v.origin.strip("/") for v in final}
    assert rrd_verify(path).returncode == 0


def test_without_urdf_or_fk_the_robot_is_left_out_and_the_file_is_valid(tmp_path):
    path = tmp_path / "trial-c.rrd"
    record_full_trial(path, "trial-c", urdf=False, fk=None)
    _, entities = read_entities(path)
    assert expected_entities(with_robot=False, with_fk=False) <= entities
    assert not any(e.startswith("/" + R.ROBOT) or e.startswith("/" + R.TOOL) for e in entities)
    assert rrd_verify(path).returncode == 0


def test_robot_joints_follow_the_measured_states(tmp_path):
    """The URDF joint transforms are logged once per (thinned) measured state, over time."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    path = tmp_path / "trial-d.rrd"
    record_full_trial(path, "trial-d", urdf=True)
    rows = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == f"/{R.ROBOT_JOINTS}/panda_joint1":
            batch = chunk.to_record_batch()
            rows += batch.column(R.TIMELINE).cast(pa.int64()).to_pylist()
            assert set(sum(batch.column("Transform3D:child_frame").to_pylist(), [])) == {"panda_link1"}
    assert len(rows) == 60  # two motions of 30 states, 50 ms apart: none thinned
    assert rows == sorted(rows)


def test_two_trials_in_one_process_do_not_mix(tmp_path):
    frame = synthetic_frame()
    a = R.TrialRecorder(tmp_path / "a.rrd", "trial-one", {"method": "a"})
    b = R.TrialRecorder(tmp_path / "b.rrd", "trial-two", {"method": "b"})
    a.log_instruction("first", "attribute")
    b.log_instruction("second", "spatial")
    a.log_frame(frame)
    b.log_phase("ground", 0.2)
    a.close()
    b.close()
    a.close()  # closing twice is harmless
    id_a, ents_a = read_entities(tmp_path / "a.rrd")
    id_b, ents_b = read_entities(tmp_path / "b.rrd")
    assert (id_a, id_b) == ("trial-one", "trial-two")
    assert "/" + R.RGB in ents_a and "/" + R.RGB not in ents_b
    assert f"/{R.PHASE_DURATIONS}/ground" in ents_b and f"/{R.PHASE_DURATIONS}/ground" not in ents_a
    for p in ("a.rrd", "b.rrd"):
        assert rrd_verify(tmp_path / p).returncode == 0


def test_an_exception_inside_the_block_is_logged_and_the_file_closed(tmp_path):
    from ogrg_robot.replay import RecordingFile

    path = tmp_path / "boom.rrd"
    with pytest.raises(RuntimeError):
        with R.TrialRecorder(path, "trial-boom", {}) as rec:
            rec.log_frame(synthetic_frame())
            raise RuntimeError("driver fault")
    assert rec.closed
    assert rrd_verify(path).returncode == 0
    events = [v.as_py()[0] for _, v in RecordingFile(path).column(R.EVENTS, "TextLog:text")]
    assert any("driver fault" in e for e in events)


def test_grasp_rectangle_spans_the_opening_along_the_closing_direction():
    grasp = PixelGrasp(u=100.0, v=50.0, angle=np.pi / 2, width=0.05, depth=0.5)
    corners = R.grasp_rectangle_px(grasp, fx=600.0)
    # Closing along -v (angle 90 deg, v down): the opening of 0.05 m at 0.5 m is 60 px along v.
    along = corners[3] - corners[0]
    assert np.allclose(along, [0.0, -60.0], atol=1e-9)
    assert np.allclose(corners.mean(axis=0), [100.0, 50.0])


class FakeClock:
    """A clock the test moves by hand, as the simulator's world time moves when it steps."""

    def __init__(self, t: float = 40.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_with_the_rigs_clock_motions_and_gripper_land_where_they_happened(tmp_path):
    from ogrg_robot.replay import RecordingFile

    clock = FakeClock()
    path = tmp_path / "g.rrd"
    with R.TrialRecorder(path, "trial-g", {}) as rec:
        rec.attach(clock)
        clock.t += 0.5
        rec.log_phase_start("execute")
        clock.t += 0.2
        rec.log_gripper("open")  # given when the phase began, done 0.2 s later
        clock.t += 0.3
        plan = trajectory("descend", Q_HOME, Q_HOME + 0.1)
        states = [JointState(q, np.zeros(7), clock.t + t) for t, q in zip(plan.times, plan.q)]
        clock.t = states[-1].timestamp + 0.5  # the gripper's settle time after the motion
        rec.log_joint_states(states, "descend")
        rec.log_gripper("close")
    recording = RecordingFile(path)
    joint_times = recording.timeline(R.joint_entity(R.MEASURED_JOINTS, 0))
    assert joint_times[0] == pytest.approx(1.0) and joint_times[-1] == pytest.approx(2.5)
    gripper = [(t, v.as_py()) for t, v in recording.column(R.GRIPPER_CLOSED, "Scalars:scalars")]
    assert gripper == [(pytest.approx(0.7), [0.0]), (pytest.approx(2.5), [0.0]), (pytest.approx(3.0), [1.0])]
    steps = [(t, v.as_py()) for t, v in recording.column(R.STEP_STATE, "StateChange:state")]
    assert steps == [(pytest.approx(0.5), ["open"]), (pytest.approx(1.0), ["descend"]), (pytest.approx(2.5), ["close"])]


def test_a_clock_that_fails_mid_trial_keeps_the_timeline_going(tmp_path):
    from ogrg_robot.errors import DriverError
    from ogrg_robot.replay import RecordingFile

    clock = FakeClock()
    path = tmp_path / "lost.rrd"
    with R.TrialRecorder(path, "trial-lost", {}) as rec:
        rec.attach(clock)
        clock.t += 2.0
        rec.log_event("moving")

        def lost() -> float:
            raise DriverError("connection lost")

        rec._clock = lost  # the arm's connection drops: its clock can no longer be read
        rec.log_event("aborted: connection lost", "ERROR")
        rec.log_verdict({"status": "aborted", "failure_reason": "driver error: connection lost"})
    recording = RecordingFile(path)
    times = recording.timeline(R.EVENTS)
    assert times[0] == pytest.approx(2.0) and times == sorted(times)
    assert recording.text(R.SUMMARY).startswith("# Aborted: driver error: connection lost")


# -- whole simulated trials with the shipped models, read back with rerun's reader -----------------

TRIALS = {"rga": "pass the mustard bottle below the sponge", "rgs": "pass the sponge"}
VIEW_DATA = {  # what each kind of view draws
    "TextDocument": ("TextDocument:text",),
    "TextLog": ("TextLog:text",),
    "TimeSeries": ("Scalars:scalars",),
    "StateTimeline": ("StateChange:state",),
    "2D": ("Image:buffer", "DepthImage:buffer", "SegmentationImage:buffer", "LineStrips2D:strips"),
    "3D": ("Points3D:positions", "Boxes3D:half_sizes", "LineStrips3D:strips", "Pinhole:image_from_camera"),
}


@pytest.fixture(scope="module")
def trial_recordings(tmp_path_factory):
    """One full trial (through the hand-over) per task on the demo scene, recorded as `ogrg trial` records."""
    import torch

    from ogrg_robot import services
    from ogrg_robot.loop import run_trial
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.rig import open_rig, sim_config
    from ogrg_robot.sim import scenes

    folder = tmp_path_factory.mktemp("trials")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    recordings = {}
    try:
        for task, instruction in TRIALS.items():
            rig = open_rig(sim_config(), scene=scenes.demo_scene())
            kinematics = ArmKinematics()

            def factory(trial_id, metadata, task=task):
                return R.TrialRecorder(folder / f"{task}.rrd", trial_id, metadata, urdf_path=panda_urdf_path(),
                                       fk=kinematics.fk)

            choice = services.Choice("model", "mgn", "rga") if task == "rga" else services.resolve_choice("auto", "auto", "rgs")
            try:
                svc = services.build_services(rig, choice, kinematics=kinematics, recorder_factory=factory)
                outcome = run_trial(rig, svc, instruction)
            finally:
                rig.close()
            assert outcome.status == "done" and outcome.grasp_success, outcome.summary
            recordings[task] = folder / f"{task}.rrd"
    finally:
        torch.set_num_threads(threads)
    return recordings


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_the_gripper_closes_after_the_hand_is_lowest_and_before_the_lift(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile

    recording = RecordingFile(trial_recordings[task])
    tool = recording.column(R.TOOL, "Transform3D:translation")
    times = np.array([t for t, _ in tool])
    z = np.array([v.as_py()[0][2] for _, v in tool])
    lowest = int(np.argmax(z <= z.min() + 0.001))  # the hand reaches its lowest point (within 1 mm)
    lift = lowest + int(np.argmax(z[lowest:] > z.min() + 0.003))  # the first sample 3 mm above it after that
    assert lift > lowest, "the hand never rose after its lowest point"
    gripper = [(t, v.as_py()[0]) for t, v in recording.column(R.GRIPPER_CLOSED, "Scalars:scalars")]
    closed = next(i for i, (_, value) in enumerate(gripper) if value == 1.0)
    closing_starts, closed_at = gripper[closed - 1][0], gripper[closed][0]  # the command runs from one to the other
    assert times[lowest] <= closing_starts <= closed_at < times[lift]


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_times_on_the_trial_timeline_never_go_backwards_within_an_entity(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile

    recording = RecordingFile(trial_recordings[task])
    backwards = {}
    for entity in recording.entities:
        times = recording.timeline(entity)
        steps = np.diff(times)
        if len(steps) and steps.min() < 0:
            backwards[entity] = float(steps.min())
    assert not backwards, f"times going backwards (largest step back, s): {backwards}"
    assert max(recording.times()) > 2.0  # the motion's simulated seconds, not the wall clock's fraction


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_every_text_view_of_the_stored_layouts_holds_exactly_one_document(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile, stored_layouts

    recording = RecordingFile(trial_recordings[task])
    documents = [e for e in recording.entities if "TextDocument:text" in recording.components(e)]
    layouts = stored_layouts(trial_recordings[task])
    assert len(layouts) == 2  # the one written at the start and the trial's own, written at the end
    for views in layouts:
        text_views = [v for v in views if v.kind == "TextDocument"]
        assert text_views
        for view in text_views:
            shown = [e for e in documents if view.includes(e)]
            assert len(shown) == 1, f"view {view.name!r} shows {shown}"


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_every_view_of_the_layout_has_data(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile, stored_layouts

    recording = RecordingFile(trial_recordings[task])
    *_, views = stored_layouts(trial_recordings[task])
    empty = [v.name for v in views
             if not any(v.includes(e) and recording.components(e) & set(VIEW_DATA[v.kind]) for e in recording.entities)]
    assert not empty, f"views without data: {empty}"
    maps = {v.origin.strip("/").removeprefix(R.MAPS + "/") for v in views if v.origin.strip("/").startswith(R.MAPS)}
    # Only the views of the maps the method logs: the MGN's affordances, or the RGS model's maps.
    assert maps == ({"score", "affordance_max"} if task == "rga" else {"score", "quality", "angle", "width_px"})


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_the_summary_says_the_outcome_first_then_the_instruction_object_grasp_and_phases(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile

    text = RecordingFile(trial_recordings[task]).text(R.SUMMARY)
    lines = text.splitlines()
    assert lines[0] == "# Success: the right object was grasped and lifted"
    assert f'**Instruction:** "{TRIALS[task]}"' in text
    grounded = next(line for line in lines if line.startswith("- **Grounded:**"))
    assert ("mustard_bottle" if task == "rga" else "sponge") in grounded and "confidence 0." in grounded
    assert any(line.startswith("- **Grasp:** at (") for line in lines)
    for phase in ("perceive", "ground", "grasp", "plan", "execute"):
        assert any(line.startswith(f"| {phase} |") for line in lines)


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TRIALS))
def test_the_grasped_object_rises_with_the_hand_and_is_let_go_at_the_hand_over(trial_recordings, task):
    from ogrg_robot.replay import RecordingFile

    recording = RecordingFile(trial_recordings[task])
    target = "mustard_bottle_" if task == "rga" else "sponge_"
    (entity,) = [e for e in recording.entities if e.startswith(f"/{R.OBJECTS}/{target}") and e.endswith("/target")]
    poses = recording.column(entity.removesuffix("/target"), "Transform3D:translation")
    z = np.array([v.as_py()[0][2] for _, v in poses])
    times = np.array([t for t, _ in poses])
    steps = {v.as_py()[0]: t for t, v in recording.column(R.STEP_STATE, "StateChange:state")}  # last time of each
    assert z.max() > z[0] + 0.1  # lifted and carried to the hand-over
    assert steps["lift"] <= times[int(np.argmax(z))] <= steps["open"]  # highest while held
    assert z[-1] < z.max() - 0.1  # let go
