"""Builds the loop's collaborators (grounder, grasp predictor, ledger, recorder) by name.

Shared by `ogrg trial`, `ogrg eval` and `ogrg replay`, so they pick models the same way.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import Rig

WEIGHTS_DIR = Path(__file__).parent / "weights"
SHIPPED_GROUNDER = WEIGHTS_DIR / "ogrg-tiny-rga.safetensors"
SHIPPED_MGN = WEIGHTS_DIR / "mgn-tiny.safetensors"
SHIPPED_RGS = WEIGHTS_DIR / "ogrg-tiny-rgs.safetensors"

GROUNDERS = ("auto", "model", "oracle")
GRASPS = ("auto", "mgn", "geometric", "rgs")


def shipped_model_available() -> bool:
    return SHIPPED_GROUNDER.is_file() and SHIPPED_MGN.is_file()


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
                  one_region: bool = True, views: str | None = None,
                  mask_threshold: float | None = None, region_rule: str | None = None,
                  relations: str | None = None):
    """The oracle, or the network from ``checkpoint`` (default: the shipped one for ``task``).

    ``one_region``: the network keeps only its mask's likeliest connected region (OGRGGrounder);
    ``views``: the flipped views whose masks it averages (inference.VIEWS; default: OGRGGrounder's, all for RGA);
    ``mask_threshold``: replaces the checkpoint's mask probability threshold;
    ``region_rule``: how that region is chosen (inference.REGION_RULES; default: by mean probability);
    ``relations``: how Rel instructions are grounded (inference.RELATIONS; default: geometric for RGA).
    """
    if name == "oracle":
        if rig is None or rig.truth is None:
            raise OgrgError("the oracle grounder needs simulated ground truth: use --rig sim or --grounder model")
        from ogrg_robot.grounders.oracle import OracleGrounder

        return OracleGrounder(rig.truth)
    path = Path(checkpoint) if checkpoint else (SHIPPED_RGS if task == "rgs" else SHIPPED_GROUNDER)
    if not path.is_file():
        raise OgrgError(f"no grounding checkpoint at {path}: train one with `ogrg train --task {task}` "
                        "or pass --grounder oracle on the simulated rig")
    from ogrg_robot.model.inference import load_grounder

    grounder = load_grounder(path)
    grounder.one_region = one_region
    if region_rule is not None:
        from ogrg_robot.model.inference import REGION_RULES

        if region_rule not in REGION_RULES:
            raise OgrgError(f"unknown --region-rule '{region_rule}'; choose one of {', '.join(REGION_RULES)}")
        grounder.region_rule = region_rule
    if relations is not None:
        from ogrg_robot.model.inference import RELATIONS

        if relations not in RELATIONS:
            raise OgrgError(f"unknown --relations '{relations}'; choose one of {', '.join(RELATIONS)}")
        grounder.relations = relations
    if views is not None:
        from ogrg_robot.model.inference import VIEWS

        if views not in VIEWS:
            raise OgrgError(f"unknown --views '{views}'; choose one of {', '.join(VIEWS)}")
        grounder.views = views
    if mask_threshold is not None:
        from ogrg_robot.model.config import with_mask_threshold

        grounder.config = with_mask_threshold(grounder.config, mask_threshold)
    if task == "rga" or checkpoint is None:
        # RGA models (and the shipped RGS one) learn from `ogrg collect` scenes: the simulated
        # catalog's words are all they know, so anything else is refused by name, as the oracle does.
        from ogrg_robot import language

        grounder.check_instruction = language.parse
    return grounder


def make_predictor(name: str, checkpoint: Path | None = None, mgn_pick: str = "checked", table_z: float = 0.0):
    """The grasp predictor ``name``; ``table_z``: the rig's table height, which the hand-collision checks ignore."""
    if name == "rgs":
        return None  # the RGS grounder's Q/Theta/P maps give the grasp
    if name == "geometric":
        from ogrg_robot.grasp.geometric import GeometricGraspPredictor

        return GeometricGraspPredictor(table_z=table_z)
    path = Path(checkpoint) if checkpoint else SHIPPED_MGN
    if not path.is_file():
        raise OgrgError(f"no MGN checkpoint at {path}: train one with `ogrg train --task mgn` or pass --grasp geometric")
    from ogrg_robot.model.inference import load_predictor

    return load_predictor(path, pick=mgn_pick, table_z=table_z)


def eval_services(rig: Rig, choice: Choice, checkpoint: Path | None = None, mgn_checkpoint: Path | None = None,
                  one_region: bool = True, views: str | None = None, mask_threshold: float | None = None,
                  mgn_pick: str = "checked", region_rule: str | None = None, relations: str | None = None):
    """The loop's services for evaluations and benchmarks on ``rig``: the chosen grounder and grasp predictor, IK."""
    from ogrg_robot.loop import Services
    from ogrg_robot.motion.kinematics import ArmKinematics

    return Services(grounder=make_grounder(choice.grounder, rig, checkpoint, choice.task, one_region=one_region,
                                           views=views, mask_threshold=mask_threshold, region_rule=region_rule,
                                           relations=relations),
                    predictor=make_predictor(choice.grasp, mgn_checkpoint, mgn_pick, rig.config.workspace.table_z),
                    kinematics=ArmKinematics())
