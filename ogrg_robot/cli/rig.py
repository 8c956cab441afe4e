"""`ogrg rig check`: connect to each device of a rig file and report what is wrong."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated

import typer

rig_app = typer.Typer(no_args_is_help=True, help="Check a rig's devices.")


@rig_app.command("check")
def rig_check(rig_file: Annotated[Path, typer.Argument(help="A rig TOML file.")]) -> None:
    """Connect to each device of a rig, read one state from each, report fixes for failures."""
    from calibration.file import calibrated_pose
    from ogrg_robot.rig import load_config
    from ogrg_robot.rig_check import check_rig, format_report

    config = load_config(rig_file)
    results = check_rig(config, calibration=functools.partial(calibrated_pose, config))
    typer.echo(format_report(results, config))
    raise typer.Exit(0 if all(r.ok for r in results) else 1)
