"""`ogrg replay`: open, summarise or re-run trials' recordings; trial ids are looked up in the ledger here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import typer

from ogrg_robot.cli.options import (
    INFERENCE,
    AllRegions,
    Backend,
    DataDir,
    Inference,
    InputView,
    MaskThreshold,
    MgnPick,
    RegionRule,
    Relations,
    Views,
    inference_config,
)
from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import InferenceConfig


@dataclass(frozen=True)
class ReplayRequest:
    """Everything `ogrg replay` was asked to do."""

    refs: list[str]  # trial ids (or unique prefixes) or .rrd files
    headless: bool
    checkpoint: Path | None  # re-run the models, this grounding checkpoint first
    mgn_checkpoint: Path | None
    grasp: str
    inference: InferenceConfig
    repair: bool
    as_json: bool
    data_dir: Path | None


def replay(
    refs: Annotated[list[str], typer.Argument(help="Trial ids (or unique prefixes) or .rrd files.")],
    headless: Annotated[bool, typer.Option(
        "--headless", help="Print a summary instead of opening the viewer.")] = False,
    checkpoint: Annotated[Path | None, typer.Option(
        help="Re-run grounding with this checkpoint on the recorded frames.")] = None,
    mgn_checkpoint: Annotated[Path | None, typer.Option(
        help="With --checkpoint: the MGN to re-run (default: the shipped one).")] = None,
    grasp: Annotated[str, typer.Option(
        help="With --checkpoint: mgn, geometric or rgs (the checkpoint's RGS maps).")] = "mgn",
    inference: Inference = INFERENCE,
    views: Views = None,
    relations: Relations = None,
    all_regions: AllRegions = None,
    region_rule: RegionRule = None,
    mask_threshold: MaskThreshold = None,
    mgn_pick: MgnPick = None,
    input_view: InputView = None,
    backend: Backend = None,
    repair: Annotated[bool, typer.Option(help="Complete a recording whose writer was killed.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Machine-readable output.")] = False,
    data_dir: DataDir = None,
) -> None:
    """Open a trial's recording, summarise it, or compare other models on its recorded frames."""
    request = ReplayRequest(
        refs=refs, headless=headless, checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint, grasp=grasp,
        inference=inference_config(inference=inference, views=views, relations=relations, all_regions=all_regions,
                                   region_rule=region_rule, mask_threshold=mask_threshold, mgn_pick=mgn_pick,
                                   input_view=input_view, backend=backend),
        repair=repair, as_json=json_out, data_dir=data_dir)
    raise typer.Exit(run_replay(request))


def find_recording(ref: str, data_root: Path) -> Path:
    """A .rrd path as given, or the recording of the trial with this id in the ledger under ``data_root``."""
    from ogrg_robot import paths
    from ogrg_robot.replay import recording_file
    from trials.ledger import Ledger

    path = recording_file(ref)
    if path is not None:
        return path
    row = Ledger(paths.ledger_path(data_root)).get(ref)
    if not row.get("recording_path"):
        raise OgrgError(f"trial {row['id']} has no recording (recording was off or it aborted before perception)")
    recording = Path(row["recording_path"])
    if not recording.is_file():
        raise OgrgError(f"trial {row['id']}'s recording {recording} is missing: was the data directory moved?")
    return recording


def run_replay(request: ReplayRequest) -> int:
    """What `ogrg replay` does; returns the exit code."""
    from ogrg_robot import paths
    from ogrg_robot.replay import run_replay_command

    root = paths.data_dir(request.data_dir)
    recordings = [find_recording(ref, root) for ref in request.refs]
    if request.checkpoint is None:
        return run_replay_command(recordings, headless=request.headless, repair=request.repair,
                                  as_json=request.as_json, echo=typer.echo)
    from ogrg_robot import services as svc

    services = svc.build_services(None, svc.resolve_choice("model", request.grasp, "rga"),
                                  checkpoint=request.checkpoint, mgn_checkpoint=request.mgn_checkpoint,
                                  inference=request.inference)
    return run_replay_command(recordings, headless=request.headless, grounder=services.grounder,
                              predictor=services.predictor, repair=request.repair, as_json=request.as_json,
                              echo=typer.echo)
