"""The trial loop on the simulated rig: success end to end, dry runs, failures as outcomes, Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.grasp.geometric import GeometricGraspPredictor
from ogrg_robot.grounders.oracle import OracleGrounder
from ogrg_robot.loop import Services, TrialAborted, run_trial
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.record import TrialRecorder
from ogrg_robot.replay import summarize
from ogrg_robot.rig import Workspace, open_rig, sim_config
from ogrg_robot.sim import scenes
from trials.ledger import Ledger

DEMO = "pass the mustard bottle below the sponge"


@pytest.fixture
def demo_rig():
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    yield rig
    rig.close()


def services_for(rig, tmp_path=None, **overrides) -> Services:
    kin = ArmKinematics()
    ledger = recorder_factory = None
    if tmp_path is not None:
        ledger = Ledger(tmp_path / "ledger.sqlite")

        def recorder_factory(trial_id, metadata):
            return TrialRecorder(tmp_path / f"{trial_id}.rrd", trial_id, metadata)

    base = Services(grounder=OracleGrounder(rig.truth), predictor=GeometricGraspPredictor(), kinematics=kin,
                    ledger=ledger, recorder_factory=recorder_factory)
    return replace(base, **overrides)


def test_demo_trial_grasps_the_bottle_below_the_sponge(demo_rig, tmp_path):
    services = services_for(demo_rig, tmp_path)
    expected = language.resolve(DEMO, demo_rig.truth.objects())
    outcome = run_trial(demo_rig, services, DEMO)
    assert outcome.status == "done"
    assert outcome.target == expected
    assert outcome.grounding_correct and outcome.grasp_success
    row = services.ledger.get(outcome.trial_id)
    assert row["status"] == "done" and row["grounding_correct"] == 1 and row["grasp_success"] == 1
    assert set(outcome.phases) >= {"perceive", "ground", "grasp", "plan", "execute"}
    assert os.path.getsize(row["recording_path"]) > 0
    # The recording says where the table was, for a replay's grasp check.
    assert summarize(row["recording_path"]).metadata["table_z"] == demo_rig.config.workspace.table_z


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1, 2])
def test_mixed_protocol_cases_succeed_end_to_end(index):
    """The first cases of the README's oracle benchmark (`ogrg eval --protocol mixed --seed 1000`)."""
    from ogrg_robot.evaluate import mixed_cases

    case = mixed_cases(index + 1, seed=1000)[index]
    rig = open_rig(sim_config(), scene=case.spec)
    try:
        instruction = language.generate(rig.truth.objects(), np.random.default_rng([1000, index, 1]), kind=case.kind)
        outcome = run_trial(rig, services_for(rig), instruction.text, until_verify=True)
        assert outcome.target == instruction.target
        assert outcome.grasp_success, outcome.summary
    finally:
        rig.close()


def test_dry_run_plans_but_does_not_move(demo_rig):
    q_before = demo_rig.arm.joint_state().q.copy()
    outcome = run_trial(demo_rig, services_for(demo_rig), DEMO, dry_run=True)
    assert outcome.status == "done" and "dry run" in outcome.failure_reason
    assert "plan" in outcome.phases and "execute" not in outcome.phases
    np.testing.assert_allclose(demo_rig.arm.joint_state().q, q_before, atol=1e-6)
    assert demo_rig.truth.lifted() == []


def test_a_grasp_outside_the_workspace_is_an_outcome_not_a_crash(demo_rig, tmp_path):
    demo_rig.config.workspace = Workspace(lo=(0.25, -0.35, 0.0), hi=(0.40, 0.35, 0.7))  # excludes the bottles
    services = services_for(demo_rig, tmp_path)
    outcome = run_trial(demo_rig, services, DEMO)
    assert outcome.status == "failed"
    assert "no safe plan" in outcome.failure_reason and "workspace" in outcome.failure_reason
    assert demo_rig.truth.lifted() == []
    row = services.ledger.get(outcome.trial_id)  # the ledger says so too, with the reason and what was known
    assert row["status"] == "failed" and row["failure_reason"] == outcome.failure_reason and row["finished_at"]
    assert row["grounding_correct"] is True and row["grasp_success"] is None


def test_empty_and_unknown_instructions_are_refused(demo_rig, tmp_path):
    services = services_for(demo_rig, tmp_path)
    with pytest.raises(OgrgError, match="empty"):
        run_trial(demo_rig, services, "   ")
    with pytest.raises(OgrgError, match="giraffe"):
        run_trial(demo_rig, services, "pass the giraffe")
    (row,) = services.ledger.rows()
    assert row["status"] == "failed" and "giraffe" in row["failure_reason"]  # recorded, never lost


class _InterruptingArm:
    """The real simulated arm, but the operator presses Ctrl-C (a real SIGINT) during 'descend'."""

    def __init__(self, arm):
        self._arm = arm

    def __getattr__(self, name):
        return getattr(self._arm, name)

    def follow(self, trajectory):
        if trajectory.label == "descend":
            os.kill(os.getpid(), signal.SIGINT)  # delivered while the physics steps the motion
        return self._arm.follow(trajectory)


BLOCKED = "joint 4 lags its target by 0.041 rad during 'descend': the arm is blocked (collision)"


class _BlockedArm(_InterruptingArm):
    """The real simulated arm, blocked (a collision) during 'descend'."""

    def follow(self, trajectory):
        if trajectory.label == "descend":
            self._arm.stop()
            raise DriverError(BLOCKED)
        return self._arm.follow(trajectory)


def test_a_driver_fault_aborts_the_trial_and_the_outcome_travels_on_the_exception(demo_rig, tmp_path):
    services = services_for(demo_rig, tmp_path)
    demo_rig.arm = _BlockedArm(demo_rig.arm)
    with pytest.raises(TrialAborted) as raised:
        run_trial(demo_rig, services, DEMO)
    fault = raised.value.__cause__
    assert isinstance(fault, DriverError) and str(raised.value) == str(fault)  # the driver's own message
    outcome = raised.value.outcome
    assert outcome.status == "aborted" and outcome.grounding_correct is True and "execute" in outcome.phases
    (row,) = services.ledger.rows()
    assert row["status"] == "aborted" and row["failure_reason"] == f"driver error: {fault}"


class _GoneArm(_BlockedArm):
    """Blocked during 'descend', and its controller gone: stopping it fails too."""

    def stop(self):
        raise DriverError("the arm's controller does not answer")


def test_an_arm_that_cannot_be_stopped_still_leaves_an_aborted_row_that_says_so(demo_rig, tmp_path):
    services = services_for(demo_rig, tmp_path)
    arm = demo_rig.arm
    demo_rig.arm = _GoneArm(arm)
    try:
        with pytest.raises(TrialAborted):
            run_trial(demo_rig, services, DEMO)
    finally:
        demo_rig.arm = arm
    (row,) = services.ledger.rows()
    assert row["status"] == "aborted"
    assert row["failure_reason"] == f"driver error: {BLOCKED}; stopping the arm failed: the arm's controller does not answer"


def test_evaluation_counts_a_blocked_arm_as_a_failed_attempt_with_its_grounding(monkeypatch):
    from ogrg_robot.evaluate import eval_grasp
    from ogrg_robot.sim.arm import SimArm

    follow = SimArm.follow

    def blocked_on_descend(arm, trajectory):
        if trajectory.label == "descend":
            arm.stop()
            raise DriverError(BLOCKED)
        return follow(arm, trajectory)

    monkeypatch.setattr(SimArm, "follow", blocked_on_descend)
    report = eval_grasp(services_for, protocol="mixed", cases=1, seed=1000, progress=False)
    (result,) = report.results
    assert result.grounding_correct is True and result.grasp_success is False
    assert result.failure_reason == BLOCKED  # the driver's message, as for any blocked attempt


def test_sigint_mid_motion_marks_the_trial_aborted_and_keeps_the_recording(demo_rig, tmp_path):
    # Python turns SIGINT into KeyboardInterrupt only if SIGINT was not ignored when it started,
    # and a shell starts background jobs with it ignored (`.ci/run &`): install that handler here.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_mid_motion(demo_rig, tmp_path)
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupt_mid_motion(demo_rig, tmp_path):
    services = services_for(demo_rig, tmp_path)
    demo_rig.arm = _InterruptingArm(demo_rig.arm)
    with pytest.raises(KeyboardInterrupt):
        run_trial(demo_rig, services, DEMO)
    (row,) = services.ledger.rows()
    assert row["status"] == "aborted" and "Ctrl-C" in row["failure_reason"]
    q = demo_rig.arm.joint_state()
    assert np.abs(q.dq).max() < 0.05  # the arm was stopped
    verify = subprocess.run([os.path.join(os.path.dirname(sys.executable), "rerun"), "rrd", "verify",
                             row["recording_path"]], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr


def test_nan_depth_at_the_grasp_is_a_failed_outcome_not_a_wild_motion(demo_rig):
    class NoDepthHere(GeometricGraspPredictor):
        def predict(self, frame, grounding):  # the camera returned a hole where the grasp is
            grasp = super().predict(frame, grounding)
            grasp.depth = float("nan")
            return grasp

    q_before = demo_rig.arm.joint_state().q.copy()
    outcome = run_trial(demo_rig, services_for(demo_rig, predictor=NoDepthHere()), DEMO)
    assert outcome.status == "failed" and "NaN depth" in outcome.failure_reason
    np.testing.assert_allclose(demo_rig.arm.joint_state().q, q_before, atol=1e-6)
