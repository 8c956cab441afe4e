"""Builds the loop's services (grounder, grasp predictor, kinematics) by name: one builder for every command.

``ogrg trial``, ``ogrg eval``, ``ogrg replay`` and the benchmarks all call ``build_services``, so one set of
flags (a ``Choice`` and an ``InferenceConfig``) picks and configures the models the same way everywhere. The
command layer adds the bookkeeping (ledger, recorder, confirmation) it owns.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, InferenceConfig
from ogrg_robot.rig import Rig

if TYPE_CHECKING:
    from ogrg_robot.loop import Services, TrialLedger
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.perception import GraspPredictor, Grounder
    from ogrg_robot.record import TrialRecorder

WEIGHTS_DIR = Path(__file__).parent / "weights"
SHIPPED_GROUNDER = WEIGHTS_DIR / "ogrg-tiny-rga.safetensors"
SHIPPED_MGN = WEIGHTS_DIR / "mgn-tiny.safetensors"
SHIPPED_RGS = WEIGHTS_DIR / "ogrg-tiny-rgs.safetensors"

GROUNDERS = ("auto", "model", "oracle")
GRASPS = ("auto", "mgn", "geometric", "rgs")
TASKS = ("rga", "rgs")


def shipped_model_available() -> bool:
    return SHIPPED_GROUNDER.is_file() and SHIPPED_MGN.is_file()


def shipped_grounder(task: str) -> Path:
    return SHIPPED_RGS if task == "rgs" else SHIPPED_GROUNDER


def file_hash(path: Path | None) -> str:
    if path is None or not Path(path).is_file():
        return ""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:12]


# On the simulated rig "auto" means the shipped model too (it grounds and grasps the README's demo
# bottle; tests/test_shipped_model.py), so the first command a user runs exercises the network.
# False makes "auto" the oracle there, the upper bound. Real rigs have no oracle.
SIM_PREFERS_MODEL = True


class Choice(NamedTuple):
    grounder: str  # "model" or "oracle"
    grasp: str  # "mgn", "geometric" or "rgs"
    task: str  # the model the grounder loads: "rgs" whenever the grasp comes from RGS maps


def resolve_choice(grounder: str, grasp: str, task: str, simulated: bool = True) -> Choice:
    """Turn "auto" into a concrete choice: on real rigs the shipped model; in simulation see SIM_PREFERS_MODEL."""
    if grounder not in GROUNDERS:
        raise OgrgError(f"unknown grounder '{grounder}'; choose one of {', '.join(GROUNDERS)}")
    if grasp not in GRASPS:
        raise OgrgError(f"unknown grasp predictor '{grasp}'; choose one of {', '.join(GRASPS)}")
    if task not in TASKS:
        raise OgrgError(f"unknown task '{task}'; choose one of {', '.join(TASKS)}")
    if task == "rgs" or grasp == "rgs":
        if grounder == "oracle":
            raise OgrgError("the rgs grasp comes from an RGS model's quality/angle/width maps, which the oracle "
                            "does not have: use --grounder model (or auto)")
        return Choice("model", "rgs", "rgs")
    if grounder == "auto":
        prefer_model = not simulated or (SIM_PREFERS_MODEL and shipped_model_available())
        grounder = "model" if prefer_model else "oracle"
    if grasp == "auto":
        grasp = "mgn" if grounder == "model" else "geometric"
    return Choice(grounder, grasp, task)


def make_grounder(name: str, rig: Rig | None, checkpoint: Path | None = None, task: str = "rga",
                  inference: InferenceConfig = DEFAULT_INFERENCE) -> Grounder:
    """The oracle (``rig``'s ground truth), or the network from ``checkpoint`` (default: the shipped one for
    ``task``) configured by ``inference`` and wrapped in the test-time views it names."""
    if name == "oracle":
        if rig is None or rig.truth is None:
            raise OgrgError("the oracle grounder needs simulated ground truth: use --rig sim or --grounder model")
        from ogrg_robot.grounders.oracle import OracleGrounder

        return OracleGrounder(rig.truth)
    path = Path(checkpoint) if checkpoint else shipped_grounder(task)
    if not path.is_file():
        raise OgrgError(f"no grounding checkpoint at {path}: train one with `ogrg train --task {task}` "
                        "or pass --grounder oracle on the simulated rig")
    from ogrg_robot.model.inference import load_grounder
    from ogrg_robot.model.views import with_views

    check_instruction: Callable[[str], object] | None = None
    if task == "rga" or checkpoint is None:
        # RGA models (and the shipped RGS one) learn from `ogrg collect` scenes: the simulated
        # catalog's words are all they know, so anything else is refused by name, as the oracle does.
        from ogrg_robot import language

        check_instruction = language.parse
    return with_views(load_grounder(path, inference=inference, check_instruction=check_instruction,
                                    backend=inference.backend))


def make_predictor(name: str, checkpoint: Path | None = None, inference: InferenceConfig = DEFAULT_INFERENCE,
                   table_z: float = 0.0) -> GraspPredictor | None:
    """The grasp predictor ``name`` (None for "rgs": the grounder's maps give the grasp); ``table_z``: the rig's
    table height, which the hand-collision checks ignore."""
    if name == "rgs":
        return None
    if name == "geometric":
        from ogrg_robot.grasp.geometric import GeometricGraspPredictor

        return GeometricGraspPredictor(table_z=table_z)
    path = Path(checkpoint) if checkpoint else SHIPPED_MGN
    if not path.is_file():
        raise OgrgError(f"no MGN checkpoint at {path}: train one with `ogrg train --task mgn` "
                        "or pass --grasp geometric")
    from ogrg_robot.model.mgn_grasp import load_predictor

    return load_predictor(path, inference=inference, table_z=table_z, backend=inference.backend)


def build_services(rig: Rig | None, choice: Choice, *, checkpoint: Path | None = None,
                   mgn_checkpoint: Path | None = None, inference: InferenceConfig = DEFAULT_INFERENCE,
                   kinematics: ArmKinematics | None = None, ledger: TrialLedger | None = None,
                   recorder_factory: Callable[[str, dict], TrialRecorder] | None = None,
                   confirm: Callable[[str], bool] | None = None, operator: str = "") -> Services:
    """The loop's services for ``rig`` (None: no rig, e.g. replaying recordings; no oracle then).

    ``choice`` names the grounder and the grasp predictor, ``checkpoint`` / ``mgn_checkpoint`` replace the
    shipped models and ``inference`` configures both. ``kinematics``: default a new ArmKinematics. The rest is
    the command's bookkeeping, handed to the loop as it is.
    """
    from ogrg_robot.canonical import CanonicalView
    from ogrg_robot.loop import Services
    from ogrg_robot.motion.kinematics import ArmKinematics

    grounder = make_grounder(choice.grounder, rig, checkpoint, choice.task, inference=inference)
    table_z = rig.config.workspace.table_z if rig is not None else 0.0
    predictor = make_predictor(choice.grasp, mgn_checkpoint, inference=inference, table_z=table_z)
    model_file = (checkpoint or shipped_grounder(choice.task)) if choice.grounder == "model" else None
    return Services(grounder=grounder, predictor=predictor, kinematics=kinematics or ArmKinematics(), ledger=ledger,
                    recorder_factory=recorder_factory, confirm=confirm, operator=operator,
                    checkpoint_hash=file_hash(model_file),
                    view=CanonicalView.look_down(table_z) if inference.input_view == "canonical" else None)
