"""`ogrg trials ...`: list trials, label their outcomes, and report success rates.

Mounted by the main CLI with ``app.add_typer(trials.cli.app, name="trials")``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Optional

import typer

from ogrg_robot.errors import OgrgError

app = typer.Typer(no_args_is_help=True, help="The trial ledger: list, label, export, report.")

DataDir = typer.Option(None, "--data-dir", help="Where the ledger and recordings live [env: OGRG_DATA_DIR].")


def _one_line_errors(command):
    """Print an OgrgError as one line and exit 2, whether or not the main CLI wraps us."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except OgrgError as exc:
            typer.secho(f"error: {exc}", err=True, fg="red")
            raise typer.Exit(2) from None

    return wrapper


def _ledger(data_dir: Optional[Path]):
    from ogrg_robot import paths
    from trials.ledger import Ledger

    return Ledger(paths.ledger_path(paths.data_dir(data_dir)))


def _yes_no(value: Optional[str], option: str) -> Optional[bool]:
    if value is None:
        return None
    text = value.strip().lower()
    if text in ("yes", "y", "true", "1"):
        return True
    if text in ("no", "n", "false", "0"):
        return False
    raise OgrgError(f"{option} takes yes or no, not {value!r}")


def _mark(value: Optional[bool]) -> str:
    return "-" if value is None else ("yes" if value else "no")


def format_rows(rows: list[dict]) -> str:
    header = ["id", "started (UTC)", "status", "rig", "method", "kind", "grounded", "grasped", "instruction / reason"]
    body = []
    for r in rows:
        note = r.get("instruction") or ""
        if r.get("status") == "aborted" and r.get("failure_reason"):
            note = f"{note}  [{r['failure_reason']}]".strip()
        elif r.get("failure_reason"):
            note = f"{note}  ({r['failure_reason']})"
        body.append([
            r["id"], (r.get("started_at") or "")[:19].replace("T", " "), r.get("status") or "",
            r.get("rig") or "", r.get("method") or "", r.get("instruction_kind") or "",
            _mark(r.get("grounding_correct")), _mark(r.get("grasp_success")), note[:60],
        ])
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in [header, *body]]
    return "\n".join(lines)


@app.command("list")
@_one_line_errors
def list_trials(
    limit: int = typer.Option(20, "--limit", "-n", help="How many of the newest trials to show."),
    status: Optional[str] = typer.Option(None, help="Only running, done, failed or aborted trials."),
    method: Optional[str] = typer.Option(None, help="Only trials of this method."),
    rig: Optional[str] = typer.Option(None, help="Only trials on this rig."),
    session: Optional[str] = typer.Option(None, "--session", help="Only the trials of this session (its id)."),
    csv_file: Optional[Path] = typer.Option(None, "--csv", help="Write every matching trial (all columns, oldest "
                                                                "first, --limit ignored) to this CSV file."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Recent trials, newest first; or all of them as CSV, one row per trial."""
    from trials.ledger import STATUSES

    if status is not None and status not in STATUSES:
        raise OgrgError(f"--status takes one of {', '.join(STATUSES)}, not {status!r}")
    filters = {k: v for k, v in {"status": status, "method": method, "rig": rig}.items() if v is not None}
    ledger = _ledger(data_dir)
    if session:
        from trials.sessions import SessionBook

        filters["session_id"] = SessionBook(ledger).get(session)["id"]
    if csv_file is not None:
        from trials.export import write_csv

        written = write_csv(ledger.rows(**filters), csv_file)
        typer.echo(f"{written} trials written to {csv_file}")
        return
    rows = ledger.rows(limit=limit, newest_first=True, **filters)
    if not rows:
        typer.echo("no trials yet: run `ogrg trial --instruction ...`")
        return
    typer.echo(format_rows(rows))


@app.command()
@_one_line_errors
def label(
    trial_id: str = typer.Argument(..., help="The trial id (or a unique prefix of it)."),
    grounded: Optional[str] = typer.Option(None, "--grounded", help="Was the right object targeted? yes/no"),
    grasped: Optional[str] = typer.Option(None, "--grasped", help="Was it grasped? yes/no"),
    object_number: Optional[int] = typer.Option(
        None, "--object", help="The grounding was wrong: the right object's number on the trial's picture (saved "
                               "beside its recording when you label it without options); its mask is kept."),
    from_truth: bool = typer.Option(False, "--from-truth", help="Simulation: the labels (and, for a wrong "
                                                                "grounding, the right mask) from ground truth."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Set or correct a trial's outcome labels; without options, save its numbered picture to name the right object."""
    from trials import label as lab

    g, s = _yes_no(grounded, "--grounded"), _yes_no(grasped, "--grasped")
    ledger = _ledger(data_dir)
    if from_truth:
        if g is not None or s is not None or object_number is not None:
            raise OgrgError("--from-truth sets every label itself: give it alone")
        row = lab.label_from_truth(ledger, trial_id)
    elif object_number is not None:
        if g is True:
            raise OgrgError("--object names the right object of a WRONG grounding: drop --grounded yes")
        row = lab.correct_by_number(ledger, trial_id, object_number, grasped=s)
    elif g is None and s is None:
        picture, n = lab.objects_picture(ledger, trial_id)
        typer.echo(f"{n} objects numbered on {picture}: if the grounding was wrong, name the right one with "
                   f"`ogrg trials label {trial_id} --object N`; else give --grounded yes and/or --grasped yes|no")
        return
    else:
        row = ledger.label(trial_id, grounded=g, grasped=s, source="label")
    note = f", corrected: {row['correction_note']}" if row.get("correction_path") else ""
    typer.echo(f"{row['id']}: grounded {_mark(row['grounding_correct'])}, grasped {_mark(row['grasp_success'])}{note}")


@app.command("export")
@_one_line_errors
def export(
    out: Path = typer.Argument(..., help="The folder to write (new, or an earlier export's, which is replaced)."),
    rig: Optional[str] = typer.Option(None, "--rig", help="Only trials on this rig."),
    since: Optional[str] = typer.Option(None, "--since", help="Only trials started on or after this date (UTC)."),
    fmt: str = typer.Option("ogrg", "--format", help="ogrg: scene files `ogrg train --data` reads; lerobot: a "
                                                     "LeRobotDataset v3."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Each labelled trial as a training sample (unlabelled trials are never exported)."""
    import warnings

    from trials.export import SkippedTrial, export_trials

    ledger = _ledger(data_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SkippedTrial)  # said below, one line each
        result = export_trials(ledger.rows(), out, fmt=fmt, rig=rig, since=since)
    for trial, why in result.skipped:
        typer.secho(f"warning: trial {trial} skipped: {why}", err=True, fg="yellow")
    if result.uncorrected:
        shown = ", ".join(result.uncorrected[:5]) + (" ..." if len(result.uncorrected) > 5 else "")
        typer.secho(f"warning: {len(result.uncorrected)} trial(s) grounded the wrong object and carry no correction, "
                    "so they teach the grounder nothing: name the right one with `ogrg trials label ID --object N` "
                    f"(in simulation --from-truth): {shown}", err=True, fg="yellow")
    typer.echo(f"{result.written} trials exported to {out} ({fmt}) in {result.seconds:.1f} s"
               + (f"; {len(result.skipped)} skipped" if result.skipped else ""))


@app.command()
@_one_line_errors
def report(
    by: str = typer.Option("method", "--by", help="Group by method, kind, rig, scene or session."),
    compare: Optional[tuple[str, str]] = typer.Option(None, "--compare", help="Two methods to compare on the same scenes (exact McNemar)."),
    csv: bool = typer.Option(False, "--csv", help="Print CSV instead of the table."),
    json_out: bool = typer.Option(False, "--json", help="Print JSON instead of the table."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Also write a bar chart with 95% intervals to this PNG (a second panel per session where the trials span several)."),
    rig: Optional[str] = typer.Option(None, help="Only trials on this rig."),
    method: Optional[list[str]] = typer.Option(None, "--method", help="Only these methods (repeatable)."),
    session: Optional[str] = typer.Option(None, "--session", help="Only the trials of this session (its id)."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Grounding and grasp success rates with Wilson 95% intervals, like the paper's real-robot table."""
    from trials import report as rep

    if by not in rep.GROUP_COLUMNS:
        raise OgrgError(f"--by takes one of {', '.join(rep.GROUP_COLUMNS)}, not {by!r}")
    if csv and json_out:
        raise OgrgError("--csv and --json print different formats: give one of them")
    filters: dict[str, str | list[str]] = {}
    if rig:
        filters["rig"] = rig
    if method:
        filters["method"] = list(method)
    ledger = _ledger(data_dir)
    if session:
        from trials.sessions import SessionBook

        filters["session_id"] = SessionBook(ledger).get(session)["id"]
    rows = ledger.rows(**filters)
    if not rows:
        raise OgrgError("the ledger has no trials to report (check --data-dir and the filters)")
    groups = rep.group_rates(rows, by=by)
    comparisons = []
    if compare:
        a, b = compare
        known = {r.get("method") for r in rows}
        for name in (a, b):
            if name not in known:
                raise OgrgError(f"--compare: no trials of method {name!r}; methods here: {', '.join(sorted(str(m) for m in known))}")
        comparisons = [rep.compare_methods(rows, a, b, outcome) for outcome in ("grounding", "grasp")]
    if json_out:
        typer.echo(rep.to_json(groups, by=by, comparisons=comparisons))
    elif csv:
        typer.echo(rep.to_csv(groups, by=by), nl=False)
    else:
        typer.echo(rep.format_table(groups, by=by))
        for comparison in comparisons:
            typer.echo("")
            typer.echo(comparison.sentence())
    if plot is not None:
        # Trials from more than one session also get a panel per session (the day-to-day spread).
        sessions = rep.group_rates(rows, by="session") if by != "session" else None
        if sessions is not None and len([g for g in sessions if g.group != "(none)"]) < 2:
            sessions = None
        written = rep.plot(groups, plot, by=by, sessions=sessions)
        typer.echo(f"plot written to {written}", err=True)
