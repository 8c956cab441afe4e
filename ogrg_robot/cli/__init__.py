"""The `ogrg` command line: the command layer. Thin: each command parses its options into one typed request
and hands it to a function that builds the objects and calls the library.

    trial.py     ogrg trial          one perceive -> ground -> grasp -> verify trial, recorded
    collect.py   ogrg collect        simulated training and test scenes
    train.py     ogrg train          RGA, MGN or RGS training (defaults: ogrg_robot.train.defaults)
    evaluate.py  ogrg eval           grasp protocols, grounding oIoU, RGS on OCID-VLG
    replay.py    ogrg replay         recordings: summary, viewer, models re-run on them
    model.py     ogrg model          preset sizes; export a run
    rig.py       ogrg rig check      a rig's devices
    arm.py       ogrg arm recover    the arm's error recovery after a reflex
    session.py   ogrg session        a plan of trials, run and resumed
    rgs.py       ogrg rgs            RGS eval, its simulated fixture (train: `ogrg train --task rgs`)
    options.py   the options several commands share (model choice, inference options, data directory)

``ogrg trials`` and ``ogrg calibrate`` come from the ``trials`` and ``calibration`` packages. This layer is the
only part of ``ogrg_robot`` that uses them: it reads calibrations and opens ledgers, and hands them down.
Heavy imports (torch, pybullet, rerun, drivers) happen inside the commands so that `ogrg --help` stays instant.
"""

from __future__ import annotations

import sys

import typer
from typer.exceptions import TyperException

from ogrg_robot.cli import arm, collect, evaluate, model, replay, rgs, rig, session, train, trial
from ogrg_robot.errors import OgrgError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Language-guided grasping with OGRG on a Franka arm with a soft gripper, or its simulation.")
app.command()(trial.trial)
app.command()(collect.collect)
app.command()(train.train)
app.command("eval")(evaluate.evaluate)
app.command()(replay.replay)
app.add_typer(model.model_app, name="model")
app.add_typer(rig.rig_app, name="rig")
app.add_typer(arm.arm_app, name="arm")
app.add_typer(session.session_app, name="session")
app.add_typer(rgs.rgs_app, name="rgs", help="RGS on OCID-VLG: eval, a simulated fixture in its layout, and train "
                                        "(the same as `ogrg train --task rgs`).")


def _add_subapps() -> None:
    from calibration.cli import app as calibrate_app
    from trials.cli import app as trials_app

    app.add_typer(trials_app, name="trials", help="The trial ledger: list, label, report.")
    app.add_typer(calibrate_app, name="calibrate", help="Hand-eye calibration of the fixed camera.")


def main() -> None:
    _add_subapps()
    try:
        code = app(standalone_mode=False)
    except OgrgError as exc:
        typer.secho(f"error: {exc}", err=True, fg="red")
        sys.exit(2)
    except KeyboardInterrupt:
        typer.secho("aborted: the arm was stopped and the trial marked aborted", err=True, fg="yellow")
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        sys.exit(130)
    except TyperException as exc:  # usage errors (an unknown option, a missing value): Typer's own message
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        else:
            typer.secho(f"error: {exc.format_message()}", err=True, fg="red")
        sys.exit(exc.exit_code)
    sys.exit(code if isinstance(code, int) else 0)
