"""`ogrg eval`: the simulated grasp protocols, grounding oIoU on collected scenes, or RGS on OCID-VLG."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ogrg_robot.cli.options import (
    INFERENCE,
    AllRegions,
    Backend,
    Checkpoint,
    GraspName,
    GrounderName,
    Inference,
    InputView,
    MaskThreshold,
    MgnCheckpoint,
    MgnPick,
    RegionRule,
    Relations,
    Task,
    Views,
    inference_config,
)
from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import InferenceConfig

if TYPE_CHECKING:
    from ogrg_robot.loop import Services
    from ogrg_robot.rig import Rig

PROTOCOLS = ("paper", "mixed", "grounding", "phrasings")


@dataclass(frozen=True)
class EvalRequest:
    """Everything `ogrg eval` was asked to do."""

    protocol: str  # PROTOCOLS
    cases: int
    seed: int
    scenes: Path | None  # grounding: collected test scenes; rgs: the OCID-VLG root
    task: str
    grounder: str
    grasp: str
    checkpoint: Path | None
    mgn_checkpoint: Path | None
    inference: InferenceConfig
    workers: int  # grasp protocols: processes, one simulated rig each
    json_out: Path | None
    rig: str = "sim"  # grasp protocols: "sim" or a simulated rig's file
    sim: bool = False  # --rig names a real rig's file: run its simulated twin
    domain: str = "clean"  # grasp protocols: clean, or drawn per case from sim.randomize.RANGES
    vary: str = "all"  # with a domain: the factors drawn from it (sim.randomize.Factors.only)
    unseen_backgrounds: str = "seeds"  # the paper protocol's unseen tables: evaluate.UNSEEN_BACKGROUNDS


def default_workers() -> int:
    return min(2, os.cpu_count() or 1)  # 2 halves the time on two cores; each rig is ~1 GB


def evaluate(
    protocol: Annotated[str, typer.Option(
        help="paper (the paper's grasp table), mixed, grounding, or phrasings (instructions written as people talk: "
             "grounded and grasped per phrasing family; by default the development set phrasings.json, "
             "--scenes ogrg_robot/data/phrasings-test.json for the held-out test set).")] = "paper",
    cases: Annotated[int, typer.Option(help="Grasp cases (split evenly over the protocol's settings); phrasings: the first N instructions.")] = 1600,
    cases_per_setting: Annotated[int | None, typer.Option(
        help="Grasp protocols: this many cases in each setting (the paper's table: 1600 per cell), instead of "
             "--cases over all of them.")] = None,
    seed: Annotated[int, typer.Option(help="Evaluation seed (scenes differ from the training seeds).")] = 1000,
    scenes: Annotated[Path | None, typer.Option(
        "--scenes", "--data", help="grounding: collected test scenes; phrasings: a phrasing set (default "
                                   "ogrg_robot/data/phrasings.json, the development set the spoken-language step was "
                                   "tuned on; ogrg_robot/data/phrasings-test.json is the held-out test set, for "
                                   "reporting); --task rgs: the OCID-VLG root.")] = None,
    task: Task = "rga",
    grounder: GrounderName = "auto",
    grasp: GraspName = "auto",
    checkpoint: Checkpoint = None,
    mgn_checkpoint: MgnCheckpoint = None,
    inference: Inference = INFERENCE,
    views: Views = None,
    relations: Relations = None,
    all_regions: AllRegions = None,
    region_rule: RegionRule = None,
    mask_threshold: MaskThreshold = None,
    mgn_pick: MgnPick = None,
    input_view: InputView = None,
    backend: Backend = None,
    workers: Annotated[int | None, typer.Option(
        help="Grasp protocols: processes, one simulated rig each (default: 2, or 1 on a one-core machine). They run "
             "the same cases; with a network a few can end differently, as its float sums change with the threads "
             "each process gets.")] = None,
    json_out: Annotated[Path | None, typer.Option(
        "--json", help="Also write the results as JSON (grasp protocols: each case, its outcome and failure).")] = None,
    rig: Annotated[str, typer.Option(
        help="Grasp protocols: 'sim' (the built-in simulated rig) or a simulated rig's file, e.g. "
             "rigs/sim-tilted.toml (its camera pose, image and depth noise).")] = "sim",
    sim: Annotated[bool, typer.Option(
        "--sim", help="--rig names a real rig's file: evaluate on the simulated rig with its calibrated camera.")] = False,
    domain: Annotated[str, typer.Option(
        help="Grasp protocols: clean (the rig's camera) or shifted (each case's camera pose, lens, light, noise "
             "and clutter drawn beyond every range training samples; sim/randomize.py documents both).")] = "clean",
    vary: Annotated[str, typer.Option(
        help="With --domain: the factors drawn from it, comma-separated from pose, intrinsics, lighting, "
             "depth_noise, rgb_noise (and blur), clutter; the others keep the training camera's (at 640x480).")
    ] = "all",
    unseen_backgrounds: Annotated[str, typer.Option(
        help="--protocol paper: the unseen cells' tables. seeds: other seeds of the six training texture families "
             "(the figures in docs/results.md); families: texture families training never draws (marble, woven, "
             "terrazzo, chevron, brushed, smudged; ogrg_robot/sim/textures.py). Same objects and layouts either "
             "way. For grounding, collect test scenes with `ogrg collect --backgrounds heldout-families`.")
    ] = "seeds",
) -> None:
    """Evaluate on the simulated rig (grasp success per setting, grounding oIoU per kind), or RGS on OCID-VLG."""
    if cases_per_setting is not None:
        cases = total_cases(protocol, cases_per_setting)
    request = EvalRequest(
        protocol=protocol, cases=cases, seed=seed, scenes=scenes, task=task, grounder=grounder, grasp=grasp,
        checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint,
        inference=inference_config(inference=inference, views=views, relations=relations, all_regions=all_regions,
                                   region_rule=region_rule, mask_threshold=mask_threshold, mgn_pick=mgn_pick,
                                   input_view=input_view, backend=backend),
        workers=default_workers() if workers is None else workers, json_out=json_out, rig=rig, sim=sim, domain=domain,
        vary=vary, unseen_backgrounds=unseen_backgrounds)
    raise typer.Exit(run_eval_command(request))


def total_cases(protocol: str, per_setting: int) -> int:
    """--cases for ``per_setting`` cases in each of a grasp protocol's settings (cases go round the settings)."""
    from ogrg_robot.evaluate import PAPER_SETTINGS
    from ogrg_robot.sim.collect import KINDS

    settings = {"paper": len(PAPER_SETTINGS), "mixed": len(KINDS)}
    if protocol not in settings:
        raise OgrgError(f"--cases-per-setting is for the grasp protocols (paper, mixed), not '{protocol}'")
    if per_setting < 1:
        raise OgrgError(f"--cases-per-setting {per_setting}: give 1 or more")
    return per_setting * settings[protocol]


def run_eval_command(request: EvalRequest) -> int:
    """What `ogrg eval` does; returns the exit code."""
    if request.protocol not in PROTOCOLS:
        raise OgrgError(f"unknown protocol '{request.protocol}'; choose one of {', '.join(PROTOCOLS)}")
    check_unseen_backgrounds(request)
    if request.task == "rgs":
        if request.scenes is None or request.checkpoint is None:
            raise OgrgError("--task rgs needs --scenes OCID_VLG_ROOT and --checkpoint RGS.safetensors")
        from ogrg_robot.cli.rgs import rgs_eval_command

        return rgs_eval_command(request.checkpoint, request.scenes, out_json=request.json_out)
    if request.protocol == "grounding":
        return _eval_grounding(request)
    if request.protocol == "phrasings":
        return _eval_phrasings(request)
    return _eval_grasp(request)


def check_unseen_backgrounds(request: EvalRequest) -> None:
    """--unseen-backgrounds names a known pool, and only the paper protocol takes one other than the default."""
    from ogrg_robot.evaluate import check_unseen_backgrounds as check_name

    check_name(request.unseen_backgrounds)
    if request.unseen_backgrounds == "seeds" or (request.protocol == "paper" and request.task != "rgs"):
        return
    where = "--task rgs" if request.task == "rgs" else f"--protocol {request.protocol}"
    hint = ""
    if request.protocol == "grounding" and request.task != "rgs":  # it scores the scenes it is given
        hint = ": collect its scenes with `ogrg collect --backgrounds heldout-families` and pass --scenes"
    raise OgrgError(f"--unseen-backgrounds {request.unseen_backgrounds} is for --protocol paper (its unseen cells); "
                    f"{where} has none{hint}")


def _eval_grounding(request: EvalRequest) -> int:
    from ogrg_robot import evaluate as ev
    from ogrg_robot import services as svc

    if request.scenes is None:
        raise OgrgError("--protocol grounding needs --scenes DIR (collect one with `ogrg collect`)")
    model = svc.make_grounder("model", None, request.checkpoint, request.task, inference=request.inference)
    scores = ev.eval_grounding(model, request.scenes)
    typer.echo(ev.grounding_table({model.name: scores.oiou}))
    typer.echo("named object picked: " + ", ".join(f"{k} {v:.1f}%" for k, v in scores.named.items()))
    if request.json_out:
        request.json_out.write_text(scores.to_json())
    return 0


def services_factory(request: EvalRequest) -> Callable[[Rig], Services]:
    """What builds the services of each case's rig: a partial of ``build_services``, so that worker processes
    can build their own."""
    import functools

    from ogrg_robot import services as svc

    return functools.partial(svc.build_services, choice=svc.resolve_choice(request.grounder, request.grasp,
                                                                           request.task),
                             checkpoint=request.checkpoint, mgn_checkpoint=request.mgn_checkpoint,
                             inference=request.inference)


def _eval_grasp(request: EvalRequest) -> int:
    from ogrg_robot import evaluate as ev
    from ogrg_robot.rig import load_config
    from ogrg_robot.sim.randomize import Factors

    factors = Factors.only(request.vary)
    if request.vary != "all" and request.domain == "clean":
        raise OgrgError(f"--vary {request.vary} draws factors from a domain: add --domain shifted")
    config = load_config(request.rig)
    if request.sim and config.is_real:
        from calibration.file import calibrated_pose
        from ogrg_robot.cli.options import warn
        from ogrg_robot.sim.rig import sim_twin

        config = sim_twin(config, calibrated_pose(config, warn=warn))
    report = ev.eval_grasp(services_factory(request), protocol=request.protocol, cases=request.cases,
                           seed=request.seed, workers=request.workers, rig_config=config, domain=request.domain,
                           factors=factors, unseen_backgrounds=request.unseen_backgrounds)
    typer.echo(f"method: {report.method}")
    typer.echo(report.table())
    failures = report.failures()
    if failures:
        typer.echo("not lifted, by reason (cases: grounded right + on the wrong object):")
        for kind, right, wrong in failures[:8]:
            typer.echo(f"  {right + wrong:>5} ({right} + {wrong})  {kind}")
    if request.json_out:
        request.json_out.write_text(report.to_json())
    return 0


def _eval_phrasings(request: EvalRequest) -> int:
    """The held-out phrasing set: each instruction once on its scene; the table per phrasing family, then the
    instructions that failed and why."""
    from ogrg_robot import evaluate as ev
    from ogrg_robot.rig import load_config

    if request.domain != "clean" or request.vary != "all":
        raise OgrgError("--protocol phrasings runs on the rig's own camera: leave out --domain and --vary")
    report = ev.eval_phrasings(services_factory(request), path=request.scenes or ev.PHRASINGS, cases=request.cases,
                               workers=request.workers, rig_config=load_config(request.rig))
    typer.echo(f"method: {report.method}")
    typer.echo("per phrasing family:")
    typer.echo(report.table())
    for r in report.results:
        if not (r.grounding_correct and r.grasp_success):
            typer.echo(f"  {'grounded' if r.grounding_correct else 'NOT grounded'}, "
                       f"{'grasped' if r.grasp_success else 'not grasped'} [{r.setting}] '{r.instruction}': "
                       f"{r.failure_reason}")
    if request.json_out:
        request.json_out.write_text(report.to_json())
    return 0
