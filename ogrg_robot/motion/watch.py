"""The gripper watched while it holds: a lost link stops the arm at once and aborts the plan.

A valve terminal that loses its link may reset its outputs (its fault reaction), and with a
monostable valve the jaws then open mid-carry. ``GripWatch`` polls ``gripper.check()`` from a
thread every ``gripper.check_period_s`` while the gripper is closed; the first ``DriverError``
stops the arm from that thread (the arm's follow is still blocking the trial's thread) and is
kept. ``GripWatch.arm`` is the arm to execute the plan with: it refuses to start a motion once
the watch has found a fault, and replaces the arm's own error for a motion cut short by the
stop (e.g. "stopped short of the end") with what the watch found.
"""

from __future__ import annotations

import threading
from types import TracebackType

from ogrg_robot.errors import DriverError
from ogrg_robot.hardware import Arm, FollowResult, Gripper, JointState, JointTrajectory


class GripWatch:
    """Context manager: watch ``gripper`` while it is closed; on a fault stop ``arm`` and keep why."""

    def __init__(self, arm: Arm, gripper: Gripper, period_s: float | None = None) -> None:
        self.gripper = gripper
        self.period_s = float(period_s if period_s is not None else gripper.check_period_s)
        self.arm = WatchedArm(arm, self)
        self.fault: str | None = None
        self.moving: str | None = None  # the label of the motion under way, for the fault's message
        self._lock = threading.Lock()
        self._done = threading.Event()
        self._faulted = threading.Event()  # set once ``fault`` is set and the arm was told to stop
        self._thread: threading.Thread | None = None

    def __enter__(self) -> GripWatch:
        if type(self.gripper).check is Gripper.check:
            return self  # nothing to poll (a simulated gripper): no thread
        self._thread = threading.Thread(target=self._run, name="grip-watch", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join(timeout=max(5.0, 10 * self.period_s))
        if exc is None or isinstance(exc, DriverError):  # Ctrl-C and bugs keep their own meaning
            self.raise_if_faulted(exc)

    def wait_fault(self, timeout_s: float) -> bool:
        """Whether a fault was found (and the arm told to stop) within ``timeout_s``."""
        return self._faulted.wait(timeout_s)

    def raise_if_faulted(self, cause: BaseException | None = None) -> None:
        with self._lock:
            fault = self.fault
        if fault is not None:
            raise DriverError(fault) from cause

    def _run(self) -> None:
        while not self._done.wait(self.period_s):
            if not self.gripper.is_closed:
                continue  # open jaws hold nothing: a link lost now shows at the next close
            try:
                self.gripper.check()
            except DriverError as exc:
                self._stop(str(exc))
                return

    def _stop(self, what: str) -> None:
        during = f" during '{self.moving}'" if self.moving else ""
        reason = f"{what} (found while holding{during}); the arm was stopped"
        with self._lock:
            self.fault = reason
        try:
            self.arm.inner.stop()
        except DriverError as exc:  # the row must still say both
            with self._lock:
                self.fault = f"{reason}, but stopping it failed: {exc}"
        self._faulted.set()


class WatchedArm(Arm):
    """``inner`` with the watch's verdict checked around every motion."""

    def __init__(self, inner: Arm, watch: GripWatch) -> None:
        self.inner = inner
        self.watch = watch
        self.model = inner.model

    def joint_state(self) -> JointState:
        return self.inner.joint_state()

    def follow(self, trajectory: JointTrajectory) -> FollowResult:
        self.watch.raise_if_faulted()  # never start a motion after the watch stopped the arm
        self.watch.moving = trajectory.label or "trajectory"
        try:
            result = self.inner.follow(trajectory)
        except DriverError as exc:
            self.watch.raise_if_faulted(exc)  # the stop cut the motion short: the watch says why
            raise
        finally:
            self.watch.moving = None
        self.watch.raise_if_faulted()
        return result

    def stop(self) -> None:
        self.inner.stop()

    def recover(self) -> None:
        self.inner.recover()
