"""`ogrg session run PLAN.toml --rig FILE` and `ogrg session resume ID`: a plan's trials one after another.

Between trials the operator resets the scene and answers Enter (go on), s (skip this trial), r (redo the last
one) or q (stop; `session resume` goes on later). In simulation each trial gets its scene anew, and --yes runs
the whole plan unattended. Every trial is a normal `ogrg trial` (ledger row, recording, labels) tagged with the
session id and its slot of the plan (trials.sessions).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ogrg_robot.cli.options import (
    INFERENCE,
    Backend,
    Checkpoint,
    DataDir,
    GraspName,
    GrounderName,
    Inference,
    MgnCheckpoint,
    inference_config,
)
from ogrg_robot.cli.serve import SERVE_PORT, Serve, ServePort, serving
from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    from ogrg_robot.cli.trial import TrialRequest
    from ogrg_robot.session import Slot
    from trials.sessions import SessionBook, SessionLedger

session_app = typer.Typer(no_args_is_help=True, help="Sessions: a plan of trials, run and resumed.")

Yes = Annotated[bool, typer.Option(
    "--yes", "-y", help="Simulation: run unattended (scenes reset themselves). Real rigs: no confirmation before "
                        "each trial's first motion; the operator still resets the scene and answers between trials.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No line per phase; the progress line still.")]
ASK = "reset the scene, then Enter: go on, s: skip, r: redo the last, q: stop"


@session_app.command("run")
def run(
    plan: Annotated[Path, typer.Argument(help="The plan: a TOML file of [[block]]s of instructions and repeats.")],
    rig: Annotated[str, typer.Option("--rig", help="'sim' or a rig TOML file.")] = "sim",
    yes: Yes = False,
    grounder: GrounderName = "auto",
    grasp: GraspName = "auto",
    checkpoint: Checkpoint = None,
    mgn_checkpoint: MgnCheckpoint = None,
    inference: Inference = INFERENCE,
    backend: Backend = None,
    operator: Annotated[str, typer.Option(help="Who runs the session (for the ledger).")] = "",
    quiet: Quiet = False,
    serve: Serve = False,
    serve_port: ServePort = SERVE_PORT,
    data_dir: DataDir = None,
) -> None:
    """Run a session plan: every trial recorded and tagged with the session; resumable after a stop or a crash."""
    from ogrg_robot.rig import load_config
    from ogrg_robot.session import read_plan

    parsed, text = read_plan(plan)
    config = load_config(rig)  # a bad rig file is refused before the session exists
    inference_config(inference=inference, backend=backend)  # ... and so is an unknown inference setting or backend
    options = {"grounder": grounder, "grasp": grasp, "inference": inference, "backend": backend, "operator": operator,
               "checkpoint": None if checkpoint is None else str(checkpoint),
               "mgn_checkpoint": None if mgn_checkpoint is None else str(mgn_checkpoint)}
    book = _book(data_dir)
    _check_attended(config.is_real, yes)
    session_id = book.create(parsed.name, text, str(plan), rig, options)
    typer.echo(f"session {session_id} ({parsed.name}): {len(_slots(text, str(plan)))} trials; "
               f"resume after a stop: ogrg session resume {session_id}")
    with serving(serve, serve_port) as live:
        code = _run_session(book, session_id, yes, quiet, data_dir, live)
    raise typer.Exit(code)


@session_app.command("resume")
def resume(
    session_id: Annotated[str, typer.Argument(help="The session id (or a unique prefix of it).")],
    yes: Yes = False,
    quiet: Quiet = False,
    serve: Serve = False,
    serve_port: ServePort = SERVE_PORT,
    data_dir: DataDir = None,
) -> None:
    """Go on with a stopped or crashed session: the trials that have not finished, with the plan and options it
    began with."""
    from ogrg_robot.rig import load_config

    book = _book(data_dir)
    session = book.claim(session_id)
    _check_attended(load_config(session["rig"]).is_real, yes)
    typer.echo(f"session {session['id']} ({session['name']}): resuming")
    with serving(serve, serve_port) as live:
        code = _run_session(book, session["id"], yes, quiet, data_dir, live)
    raise typer.Exit(code)


@session_app.command("list")
def list_sessions(data_dir: DataDir = None) -> None:
    """The sessions in the ledger, newest first, with how many of their trials have finished."""
    book = _book(data_dir)
    sessions = book.all()
    if not sessions:
        typer.echo("no sessions yet: ogrg session run PLAN.toml --rig FILE")
    for s in sessions:
        done = len(book.done_slots(s["id"]))
        total = len(_slots(s["plan"], s["plan_path"] or s["id"]))
        typer.echo(f"{s['id']}  {s['started_at'][:19].replace('T', ' ')}  {s['status']:<8}  {done}/{total}  "
                   f"{s['name']}  rig {s['rig']}")


def _book(data_dir: Path | None) -> SessionBook:
    from ogrg_robot import paths
    from trials.ledger import Ledger
    from trials.sessions import SessionBook

    return SessionBook(Ledger(paths.ledger_path(paths.data_dir(data_dir))))


def _slots(plan_text: str, where: str) -> list[Slot]:
    from ogrg_robot.session import parse_plan, slots

    return slots(parse_plan(plan_text, where))


def _check_attended(real: bool, yes: bool) -> None:
    """Someone must answer between trials unless a simulated session runs unattended."""
    if (real or not yes) and not sys.stdin.isatty():
        raise OgrgError("a session asks the operator between trials and there is no terminal: run it on one"
                        + ("" if real else ", or pass --yes to run the simulated session unattended"))


def _run_session(book: SessionBook, session_id: str, yes: bool, quiet: bool, data_dir: Path | None,
                 serve_url: str | None = None) -> int:
    """The slots not yet done, in order; returns the exit code (0: the plan is complete). ``serve_url``: the live
    view every trial's recording also streams to."""
    from ogrg_robot.cli.trial import interrupted_exit
    from ogrg_robot.loop import TrialAborted
    from ogrg_robot.signals import stop_signals_as_interrupt
    from trials.sessions import SessionLedger

    session = book.get(session_id)
    plan_slots = _slots(session["plan"], session["plan_path"] or session_id)
    ledger = SessionLedger(book.ledger, session_id)
    queue = [s for s in plan_slots if s.key not in book.done_slots(session_id)]
    attended = not (yes and _is_sim(session["rig"]))  # a real rig's scene is always reset by a person
    last: tuple[Slot, str] | None = None  # the slot and trial id of the latest finished trial
    started, ran = time.monotonic(), 0
    try:
        with stop_signals_as_interrupt():
            while queue:
                slot = queue[0]
                if attended:
                    answer = _ask(slot, len(plan_slots))
                    if answer == "q":
                        book.stop(session_id)
                        typer.echo(f"stopped; go on later: ogrg session resume {session_id}")
                        return 1
                    if answer == "s":
                        book.skip(session_id, slot.key)
                        queue.pop(0)
                        continue
                    if answer == "r":
                        if last is None:
                            typer.echo("nothing to redo yet in this run")
                            continue
                        book.redo(last[1])
                        queue.insert(0, last[0])
                        last = None
                        continue
                ledger.slot = slot.key
                typer.echo(f"trial {slot.number}/{len(plan_slots)}: {slot.instruction}")
                try:
                    _run_one(ledger, session, slot, yes, quiet, data_dir, serve_url)
                except TrialAborted as exc:  # a driver fault: the rig needs a person before anything else runs
                    book.stop(session_id)
                    typer.secho(f"error: {exc}; the session stopped: ogrg session resume {session_id}", err=True,
                                fg="red")
                    _offer_recovery(session["rig"], exc)
                    return 1
                except OgrgError as exc:  # this trial could not run (its row, if any, says why): go on
                    typer.secho(f"error: {exc}", err=True, fg="red")
                queue.pop(0)
                ran += 1
                if ledger.last_trial_id is not None:
                    last = (slot, ledger.last_trial_id)
                typer.echo(_progress(book, session_id, len(plan_slots), (time.monotonic() - started) / ran))
    except KeyboardInterrupt as exc:
        book.stop(session_id)
        typer.secho(f"session stopped; go on later: ogrg session resume {session_id}", err=True, fg="yellow")
        raise interrupted_exit(exc) from exc
    book.finish(session_id)
    typer.echo(f"session {session_id} finished; report: ogrg trials report --session {session_id}")
    return 0


def _offer_recovery(rig: str, exc: BaseException) -> None:
    """After a reflex stopped the arm: offer franky's error recovery (the session itself stays stopped)."""
    from ogrg_robot.cli.arm import offer_recovery
    from ogrg_robot.rig import load_config

    try:
        offer_recovery(load_config(rig), exc)
    except OgrgError as error:  # the recovery failed too: say so, the session's own message stands
        typer.secho(f"error: {error}", err=True, fg="red")


def _is_sim(rig: str) -> bool:
    from ogrg_robot.rig import load_config

    return not load_config(rig).is_real


def _ask(slot: Slot, total: int) -> str:
    while True:
        answer = typer.prompt(f"next {slot.number}/{total}: {slot.instruction!r}; {ASK}", default="",
                              show_default=False).strip().lower()
        if answer in ("", "s", "r", "q"):
            return answer
        typer.echo("answer Enter, s, r or q")


def _run_one(ledger: SessionLedger, session: dict, slot: Slot, yes: bool, quiet: bool,
             data_dir: Path | None, serve_url: str | None = None) -> None:
    from ogrg_robot.cli.trial import run_trial_command

    ledger.last_trial_id = None
    run_trial_command(trial_request(session, slot, yes, quiet, data_dir, serve_url), ledger=ledger)


def trial_request(session: dict, slot: Slot, yes: bool, quiet: bool, data_dir: Path | None,
                  serve_url: str | None = None) -> TrialRequest:
    """The trial of ``slot`` with the options the session began with (sessions stored before --backend existed
    run on the default backend)."""
    from ogrg_robot.cli.trial import TrialRequest

    options = session["options"]
    return TrialRequest(
        instruction=slot.instruction, rig=session["rig"], scene=slot.scene, seed=slot.seed, task="rga",
        grounder=options["grounder"], grasp=options["grasp"],
        checkpoint=None if options["checkpoint"] is None else Path(options["checkpoint"]),
        mgn_checkpoint=None if options["mgn_checkpoint"] is None else Path(options["mgn_checkpoint"]),
        inference=inference_config(inference=options["inference"], backend=options.get("backend")), dry_run=False,
        assume_yes=yes, view=False, operator=options["operator"], grounded=None, grasped=None, data_dir=data_dir,
        no_input=True, quiet=quiet, serve_url=serve_url)


def _progress(book: SessionBook, session_id: str, total: int, seconds_per_trial: float) -> str:
    from trials.sessions import grasp_rate, progress_line

    done = len(book.done_slots(session_id))
    return progress_line(done, total, seconds_per_trial, grasp_rate(book.trials(session_id)))
