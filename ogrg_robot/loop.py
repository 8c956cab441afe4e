"""One trial: perceive -> ground -> grasp -> plan -> execute -> verify.

Every step is a plain call on objects passed in; the ledger row exists before the first
motion and is completed (or marked aborted) whatever happens.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ogrg_robot.canonical import CanonicalView
from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import JointTrajectory, RGBDFrame
from ogrg_robot.motion.execute import closed_gripper_warning, execute_plan
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.pick import Move, PickPlan, PlanFailure, plan_pick
from ogrg_robot.motion.watch import GripWatch
from ogrg_robot.perception import GraspPredictor, Grounder, Grounding, PixelGrasp
from ogrg_robot.record_sources import rig_clock, scene_objects
from ogrg_robot.rig import Rig
from ogrg_robot.signals import interruption_reason

if TYPE_CHECKING:
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.record import TrialRecorder


@dataclass
class TrialOutcome:
    trial_id: str
    status: str  # "running", then "done" | "failed" (no motion possible: e.g. unreachable grasp) | "aborted"
    target: int | None = None  # instance id the grounder picked (simulated rigs)
    grounding_correct: bool | None = None
    grasp_success: bool | None = None
    failure_reason: str | None = None
    phases: dict[str, float] = field(default_factory=dict)
    recording_path: str | None = None

    @property
    def summary(self) -> str:
        parts = [f"trial {self.trial_id}: {self.status}"]
        if self.grounding_correct is not None:
            parts.append("right object" if self.grounding_correct else "WRONG object")
        if self.grasp_success is not None:
            parts.append("grasped" if self.grasp_success else "not grasped")
        if self.failure_reason:
            parts.append(self.failure_reason)
        return "; ".join(parts)


class TrialAborted(DriverError):
    """A driver fault stopped a trial (the arm was stopped, the row marked aborted).

    ``outcome`` is what was known by then, e.g. whether the grounding was right.
    """

    outcome: TrialOutcome

    def __init__(self, message: str, outcome: TrialOutcome) -> None:
        super().__init__(message)
        self.outcome = outcome


class TrialLedger(Protocol):
    """Where the loop books its trials: one row per trial (``trials.ledger.Ledger`` is one)."""

    def start(self, trial_id: str | None = None, **fields: Any) -> str:
        """Insert a running row; returns the trial id."""
        ...

    def update(self, trial_id: str, **fields: Any) -> None: ...

    def finish(self, trial_id: str, **fields: Any) -> None:
        """Complete the row: ``status`` (done or failed), the outcome fields, finished now."""
        ...

    def abort(self, trial_id: str, reason: str) -> bool:
        """Mark a running row aborted with its reason; False if it had already ended."""
        ...


@dataclass(frozen=True)
class PhaseEvent:
    """A phase of the loop began (``elapsed_s`` None) or ended; ground's end names its target."""

    phase: str
    elapsed_s: float | None
    target: int | None = None  # ground: the instance the mask covers most (simulated rigs)
    confidence: float | None = None  # ground: the mean score over the mask
    mask_pixels: int | None = None  # ground


@dataclass
class Services:
    """What the loop needs besides the rig: perception, motion and bookkeeping."""

    grounder: Grounder
    predictor: GraspPredictor | None  # None: the grounder's RGS maps give the grasp
    kinematics: ArmKinematics
    ledger: TrialLedger | None = None
    recorder_factory: Callable[[str, dict], TrialRecorder] | None = None  # (trial_id, metadata) -> recorder
    confirm: Callable[[str], bool] | None = None  # asked once before the first motion of a real trial
    await_handover: Callable[[str], None] | None = None  # real rigs: returns when the operator holds the object
    operator: str = ""
    checkpoint_hash: str = ""
    view: CanonicalView | None = None  # what the models see: the frame re-drawn from this camera (None: as taken)
    on_phase: Callable[[PhaseEvent], None] | None = None  # told as each phase begins and ends (live output)


class _Phases:
    def __init__(self, recorder: TrialRecorder | None, listener: Callable[[PhaseEvent], None] | None = None) -> None:
        self.durations: dict[str, float] = {}
        self._recorder = recorder
        self._listener = listener
        self._notes: dict[str, Any] = {}

    def note(self, **fields: Any) -> None:
        """What the running phase found, told to the listener when it ends."""
        self._notes.update(fields)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        if self._recorder is not None:
            self._recorder.log_phase_start(name)
        self._notes = {}
        try:  # the listener too: an interrupt while it prints still ends the phase
            if self._listener is not None:
                self._listener(PhaseEvent(name, None))
            yield
        finally:
            elapsed = time.perf_counter() - start
            self.durations[name] = self.durations.get(name, 0.0) + elapsed
            if self._recorder is not None:
                self._recorder.log_phase(name, elapsed)
            if self._listener is not None:
                self._listener(PhaseEvent(name, elapsed, **self._notes))


def true_target(rig: Rig, instruction: str) -> int | None:
    """The instance the instruction names, from simulated ground truth (None on real rigs)."""
    if rig.truth is None:
        return None
    from ogrg_robot.language import resolve

    return resolve(instruction, rig.truth.objects())


def predicted_instance(grounding: Grounding, segmentation: np.ndarray | None) -> int | None:
    """The ground-truth instance that most of the predicted mask covers."""
    if segmentation is None or grounding.empty:
        return None
    ids, counts = np.unique(segmentation[grounding.mask], return_counts=True)
    keep = ids >= 0
    if not keep.any():
        return None
    return int(ids[keep][np.argmax(counts[keep])])


def grounding_confidence(grounding: Grounding) -> float | None:
    """The mean score over the mask (None without a score map or a mask)."""
    if grounding.score is None or grounding.empty:
        return None
    return float(np.asarray(grounding.score, dtype=float)[np.asarray(grounding.mask, bool)].mean())


def method_name(services: Services) -> str:
    grasp = services.predictor.name if services.predictor is not None else "rgs-maps"
    return f"{services.grounder.name}+{grasp}"


def run_trial(rig: Rig, services: Services, instruction: str, *, dry_run: bool = False,
              scene_id: str = "", instruction_kind: str = "", until_verify: bool = False,
              expected_target: int | None = None) -> TrialOutcome:
    """Run one trial and record it.

    Outcomes (wrong object, no grasp, no safe plan, dry run) are returned. Bad input
    (OgrgError) is recorded and re-raised; KeyboardInterrupt and driver faults stop the arm
    (keeping the gripper as it is), mark the trial aborted, and are re-raised after the
    bookkeeping is written. ``until_verify`` stops after the lift check (evaluation does not
    need the hand-over). ``expected_target``: the instance the instruction names, when an evaluation knows it
    from its own reference (simulation; default: the parser's reading of the simulated truth).
    """
    if not instruction.strip():
        raise OgrgError('the instruction is empty: say which object to pick, e.g. --instruction "pass the red cup"')
    metadata: dict[str, Any] = {
        "instruction": instruction,
        "rig": rig.name,
        "method": method_name(services),
        "checkpoint_hash": services.checkpoint_hash,
        "dry_run": dry_run,
        "table_z": rig.config.workspace.table_z,  # replay re-runs the grasp check against the same table
    }
    trial_id = _start_row(services, rig, metadata, scene_id, instruction_kind)
    recorder = services.recorder_factory(trial_id, metadata) if services.recorder_factory else None
    if recorder is not None:  # one clock for the whole recording: the rig's (simulated time in simulation)
        recorder.attach(rig_clock(rig), scene_objects(rig))
    phases = _Phases(recorder, services.on_phase)
    outcome = TrialOutcome(trial_id=trial_id, status="running",
                           recording_path=str(recorder.path) if recorder is not None else None)
    if services.ledger is not None and outcome.recording_path:
        services.ledger.update(trial_id, recording_path=outcome.recording_path)
    named_in_simulation: int | None = None  # the instance a simulated truth says the grasp is for, once it moves
    try:
        if recorder is not None:
            recorder.log_instruction(instruction, instruction_kind)
        with phases("perceive"):
            frame = rig.camera.capture()
            if services.view is not None:
                frame = services.view.apply(frame)
            if recorder is not None:
                recorder.log_frame(frame)
        with phases("ground"):
            grounding = services.grounder.ground(frame, instruction)
            if recorder is not None:
                recorder.log_grounding(grounding)
            outcome.target = predicted_instance(grounding, frame.segmentation)
            phases.note(target=outcome.target, confidence=grounding_confidence(grounding),
                        mask_pixels=int(np.asarray(grounding.mask, bool).sum()))
        expected = expected_target if expected_target is not None else true_target(rig, instruction)
        if expected is not None:
            outcome.grounding_correct = outcome.target == expected
        if grounding.empty:
            return _finish(services, outcome, phases, "failed", "the grounder found no object matching the instruction")
        with phases("grasp"):
            grasp = _predict_grasp(services, frame, grounding)
        if grasp is None:
            return _finish(services, outcome, phases, "failed", "no feasible grasp on the grounded object")
        if not np.isfinite(grasp.depth):
            return _finish(services, outcome, phases, "failed", "no valid depth at the grasp point (NaN depth)")
        T_base_tool = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera, rig.config.workspace.table_z)
        if recorder is not None:
            recorder.log_grasp(grasp, T_base_tool)
        limits = limits_for(rig.arm.model)
        with phases("plan"):
            ws = rig.config.workspace
            plan = plan_pick(T_base_tool, rig.arm.joint_state().q, services.kinematics, limits,
                             ws, rig.config.speed_scale, np.asarray(rig.config.home_q),
                             None if rig.config.place_q is None else np.asarray(rig.config.place_q),
                             collision=services.kinematics.collision_checker(ws.table_z, rig.config.obstacles,
                                                                             ws.clearance),
                             # Real rigs only: a finger meeting the table is a handled contact there, not a reflex.
                             # Simulated figures stay as measured (on the shifted validation cases the guard
                             # changed none: docs/experiments.md).
                             guard_force_n=rig.config.contact.guard if rig.is_real else None)
        if isinstance(plan, PlanFailure):
            return _finish(services, outcome, phases, "failed", f"no safe plan: {plan.reason}")
        if recorder is not None:
            recorder.log_plan(plan.trajectories())
        if dry_run:
            return _finish(services, outcome, phases, "done", "dry run: planned, not executed")
        question = f"Move the robot to grasp at {np.round(T_base_tool[:3, 3], 3).tolist()} m?"
        refusal, before_release = _real_rig_consent(rig, services, question) if rig.is_real else (None, None)
        if refusal is not None:
            return _finish(services, outcome, phases, "aborted", refusal)
        # franky plans its own path between the plan's rest points: an arm that can check that path before each
        # move (FrankyArm.path_check) gets the checks the plan passed, so what franky executes is checked too.
        if rig.is_real and hasattr(rig.arm, "path_check"):
            setattr(rig.arm, "path_check", _executed_path_check(plan, services, rig))
        # The gripper is watched while it holds: a lost valve link stops the arm and aborts with what was lost.
        with phases("execute"), GripWatch(rig.arm, rig.gripper) as watch:
            truth = rig.truth
            if truth is not None:
                named_in_simulation = expected
            lifted = execute_plan(plan, watch.arm, rig.gripper, lifted=truth.lifted if truth is not None else None,
                                  stop_at_verify=until_verify, recorder=recorder, before_release=before_release)
        if named_in_simulation is not None:
            outcome.grasp_success = named_in_simulation in lifted
        return _finish(services, outcome, phases, "done", None)
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP under ``signals.stop_signals_as_interrupt``
        _abort(rig, services, outcome, phases, interruption_reason(exc), recorder)
        raise
    except DriverError as exc:
        if named_in_simulation is not None and rig.truth is not None:
            # A grasp the arm stopped on (a finger blocked on the way down) is a failed grasp, and the simulation
            # knows it: the label the MGN learns from trials (``ogrg trials label --from-truth``) must say so.
            outcome.grasp_success = named_in_simulation in rig.truth.lifted()
        _abort(rig, services, outcome, phases, f"driver error: {exc}", recorder)
        raise TrialAborted(str(exc), outcome) from exc
    except OgrgError as exc:  # bad input found before any motion: the row says why
        _finish(services, outcome, phases, "failed", str(exc))
        raise
    except BaseException as exc:
        _abort(rig, services, outcome, phases, f"crashed: {type(exc).__name__}: {exc}", recorder)
        raise
    finally:
        if recorder is not None:
            recorder.log_verdict({"status": outcome.status, "grounding_correct": outcome.grounding_correct,
                                  "grasp_success": outcome.grasp_success, "failure_reason": outcome.failure_reason})
            recorder.close()


def _real_rig_consent(rig: Rig, services: Services,
                      question: str) -> tuple[str | None, Callable[[], None] | None]:
    """Before a real rig moves: (why not, or None; what to wait for before the hand-over opens the gripper).

    The gripper never opens by surprise: one that reads closed is opened only when the operator confirms, and at
    the hand-over it opens when the operator is ready, unless the rig's place_q sets the object down."""
    before_release: Callable[[], None] | None = None
    if rig.config.place_q is None:
        wait = services.await_handover
        if wait is None:
            return ("no one to hand the object to: run on a terminal (the hand-over waits for Enter), or set place_q "
                    "in the rig file to put it down"), None
        before_release = lambda: wait("Take hold of the object, then press Enter to open the gripper")  # noqa: E731
    if services.confirm is not None and not services.confirm(question):
        return "operator declined the first motion", None
    warning = closed_gripper_warning(rig.gripper)
    if warning is not None and (services.confirm is None or not services.confirm(f"{warning}: open it now?")):
        return f"{warning}; it was not opened (empty it by hand, or confirm opening it)", None
    return None, before_release


def _executed_path_check(plan: PickPlan, services: Services,
                         rig: Rig) -> Callable[[np.ndarray, JointTrajectory], str | None]:
    """The plan's own checks for the path an arm will execute of one of its moves: the tool point in the workspace
    box, and the collision checker the plan was checked with (arm, tool, table, obstacles; the held object on the
    moves the planner checked holding it: the lift and the hand-over)."""
    ws, kin = rig.config.workspace, services.kinematics
    checker = kin.collision_checker(ws.table_z, rig.config.obstacles, ws.clearance)
    held = plan.held
    moves = {id(step.trajectory): step.label for step in plan.steps if isinstance(step, Move)}

    def check(q: np.ndarray, trajectory: JointTrajectory) -> str | None:
        label = moves.get(id(trajectory))
        if label is None:  # a lift planned again from a contact stop: on the checked lift's line (PickPlan.rejoin)
            return None
        where = ws.first_outside(kin.tool_poses(q)[:, :3, 3])
        if where is not None:
            return f"the tool point would leave the workspace box at {where}"
        contact = checker.first_contact_path(q, held if label in ("lift", "handover") else None)
        if contact is None:
            return None
        return f"{contact.describe()} {100 * contact.sample / max(len(q) - 1, 1):.0f}% of the way"

    return check


def _predict_grasp(services: Services, frame: RGBDFrame, grounding: Grounding) -> PixelGrasp | None:
    if services.predictor is not None:
        return services.predictor.predict(frame, grounding)
    from ogrg_robot.grasp.codec import pixel_grasp_from_maps

    return pixel_grasp_from_maps(grounding, frame)


def _start_row(services: Services, rig: Rig, metadata: dict[str, Any], scene_id: str, kind: str) -> str:
    if services.ledger is None:
        return f"t{time.strftime('%Y%m%d-%H%M%S')}-{np.random.randint(1 << 16):04x}"
    return services.ledger.start(rig=rig.name, operator=services.operator, method=metadata["method"],
                                 checkpoint_hash=services.checkpoint_hash, instruction=metadata["instruction"],
                                 instruction_kind=kind, scene_id=scene_id)


def _finish(services: Services, outcome: TrialOutcome, phases: _Phases, status: str, reason: str | None) -> TrialOutcome:
    outcome.status = status
    outcome.failure_reason = reason
    outcome.phases = dict(phases.durations)
    if services.ledger is not None:
        labelled = outcome.grounding_correct is not None or outcome.grasp_success is not None
        services.ledger.finish(outcome.trial_id, status=status,
                               predicted_target=outcome.target,
                               grounding_correct=outcome.grounding_correct, grasp_success=outcome.grasp_success,
                               failure_reason=reason, phase_durations=outcome.phases,
                               **({"label_source": "ground_truth"} if labelled else {}))
    return outcome


def _abort(rig: Rig, services: Services, outcome: TrialOutcome, phases: _Phases, reason: str,
           recorder: TrialRecorder | None) -> None:
    try:
        rig.arm.stop()  # the gripper stays as it is: opening could drop what it holds
    except DriverError as exc:  # the arm is gone too: the row is still written, and says so
        reason = f"{reason}; stopping the arm failed: {exc}"
    outcome.status = "aborted"
    outcome.failure_reason = reason
    outcome.phases = dict(phases.durations)
    if services.ledger is not None:
        services.ledger.abort(outcome.trial_id, reason)
    if recorder is not None:
        recorder.log_event(f"aborted: {reason}", "ERROR")
