"""The ground-truth grounder for the simulated rig: the instruction resolved against the scene's truth.

It reads the scene's object attributes and positions (``SceneTruth``) and the frame's instance
segmentation, both of which only a simulated rig has, so it is the upper bound a learned
grounder is measured against, not a method.
"""

from __future__ import annotations

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.language import resolve
from ogrg_robot.perception import Grounding, SceneTruth
from ogrg_robot.sim import catalog


class TargetHidden(OgrgError):
    """The named object is in the scene but not in the camera's frame (a tilted camera's shadow, the image's edge)."""


class OracleGrounder:
    name = "oracle"

    def __init__(self, truth: SceneTruth) -> None:
        self.truth = truth
        self.last_target: int | None = None  # instance id of the last object grounded

    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        if frame.segmentation is None:
            raise OgrgError("the oracle grounder needs the simulated camera's segmentation; "
                            "this frame has none (use --rig sim, or a learned grounder)")
        objects = self.truth.objects()
        target = resolve(instruction, objects)
        mask = frame.segmentation == target
        if not mask.any():
            obj = next(o for o in objects if o.instance_id == target)
            raise TargetHidden(f"the {catalog.get(obj.name).category} that '{instruction}' names (instance {target}) "
                            "is not visible in the camera frame; check the camera pose or the scene")
        self.last_target = target
        return Grounding(mask=mask, score=mask.astype("float32"))
