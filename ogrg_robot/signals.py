"""Stop signals as Ctrl-C: SIGTERM (systemd, docker stop, a session's supervisor) and SIGHUP (the terminal
closed) raise ``Terminated``, a KeyboardInterrupt, so a trial stops the arm, keeps the gripper as it is, marks
its ledger row aborted and closes its recording exactly as it does on Ctrl-C."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

STOP_SIGNALS = {signal.SIGTERM: "terminated (SIGTERM)", signal.SIGHUP: "the terminal closed (SIGHUP)"}
CTRL_C_REASON = "interrupted by the operator (Ctrl-C)"


class Terminated(KeyboardInterrupt):
    """A stop signal arrived; ``reason`` goes into the ledger, ``exit_code`` is the shell's 128 + signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(STOP_SIGNALS.get(signal.Signals(signum), signal.Signals(signum).name))
        self.signum = signum
        self.reason = str(self)
        self.exit_code = 128 + signum


def interruption_reason(exc: KeyboardInterrupt) -> str:
    """What the ledger says of an interruption: the signal's reason, else Ctrl-C."""
    return exc.reason if isinstance(exc, Terminated) else CTRL_C_REASON


def exit_code(exc: KeyboardInterrupt) -> int:
    return exc.exit_code if isinstance(exc, Terminated) else 128 + signal.SIGINT


@contextmanager
def stop_signals_as_interrupt() -> Iterator[None]:
    """While inside: SIGTERM and SIGHUP raise ``Terminated`` once; a repeat is ignored so that the abort's own
    bookkeeping (stop the arm, the ledger row, the recording) is not cut short. The old handlers come back after."""
    raised = False

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal raised
        if not raised:
            raised = True
            raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
