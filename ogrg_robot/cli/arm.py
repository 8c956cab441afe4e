"""`ogrg arm recover --rig FILE`: clear the arm's reflex or user stop (franky's error recovery), and the offer to
do so after a trial stopped on one.

Only the arm is opened: the gripper stays as it is (it may hold something) and the camera is not needed.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Annotated

import typer

from ogrg_robot.errors import OgrgError, ReflexError

if TYPE_CHECKING:
    from ogrg_robot.rig import RigConfig

arm_app = typer.Typer(no_args_is_help=True, help="The arm on its own: error recovery after a reflex.")

RECOVER_QUESTION = ("the arm stopped on a reflex or a user stop: once the cause is cleared (the stop button "
                    "released, the arm free), recover it now?")


@arm_app.command("recover")
def recover(rig: Annotated[str, typer.Option("--rig", help="The rig TOML file whose arm to recover.")]) -> None:
    """Clear the arm's reflex or user stop so that it moves again (franky's recover_from_errors)."""
    from ogrg_robot.rig import load_config

    config = load_config(rig)
    typer.echo(recover_arm(config))


def recover_arm(config: RigConfig) -> str:
    """Connect to ``config``'s arm alone, run its error recovery, disconnect; what happened, in one line."""
    from ogrg_robot.rig import build_device, device_spec

    if not config.is_real:
        raise OgrgError(f"rig '{config.name}' is simulated: its arm has no reflexes to recover from")
    arm = build_device("arm", device_spec(config, "arm"))
    arm.connect()
    try:
        arm.recover()
    finally:
        arm.disconnect()
    return f"the arm of rig '{config.name}' recovered: it can move again"


def reflex_of(exc: BaseException) -> ReflexError | None:
    """The reflex behind a trial's abort (``TrialAborted`` keeps the driver's error as its cause), if it was one."""
    seen = exc
    while seen is not None:
        if isinstance(seen, ReflexError):
            return seen
        seen = seen.__cause__  # type: ignore[assignment]
    return None


def offer_recovery(config: RigConfig, exc: BaseException,
                   ask: Callable[[str], bool] | None = None) -> bool | None:
    """After an abort: when a reflex caused it and someone can answer, offer franky's error recovery.

    Returns None when there was nothing to offer (not a reflex, no terminal), else whether the arm recovered.
    ``ask`` defaults to a yes/no question on the terminal (default no: the cause must be cleared first).
    """
    if reflex_of(exc) is None:
        return None
    if ask is None:
        if not sys.stdin.isatty():
            typer.echo(f"to move the arm again, clear the cause, then: ogrg arm recover --rig {config.source}")
            return None
        ask = lambda question: typer.confirm(question, default=False)  # noqa: E731
    if not ask(RECOVER_QUESTION):
        typer.echo(f"not recovered; later: ogrg arm recover --rig {config.source}")
        return False
    typer.echo(recover_arm(config))
    return True
