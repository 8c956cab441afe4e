"""The oracle grounder: the instruction resolved against scene truth, the mask from the segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.grounders.oracle import OracleGrounder
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import scenes

INTR = CameraIntrinsics(300.0, 300.0, 80.0, 60.0, 160, 120)


class FakeTruth:
    def __init__(self, objects):
        self._objects = objects

    def objects(self):
        return list(self._objects)

    def lifted(self, min_height=0.05):
        return []


def frame_for(objects, hidden=()) -> RGBDFrame:
    """A top-down segmentation image: each object a square at its (x, y), image top = +x, left = +y."""
    seg = np.full((INTR.height, INTR.width), -1, np.int32)
    for o in objects:
        if o.instance_id in hidden:
            continue
        v = int(round(60 - (o.position[0] - 0.55) * 300))
        u = int(round(80 - o.position[1] * 300))
        seg[max(v - 5, 0):v + 5, max(u - 5, 0):u + 5] = o.instance_id
    return RGBDFrame(rgb=np.zeros((*seg.shape, 3), np.uint8), depth=np.full(seg.shape, 0.7, np.float32),
                     intrinsics=INTR, T_base_camera=np.eye(4), timestamp=0.0, segmentation=seg)


def test_grounds_the_demo_instruction_to_the_right_bottle():
    spec = scenes.demo_scene()
    objects = scenes.spec_objects(spec, first_id=3)
    grounder = OracleGrounder(FakeTruth(objects))
    assert grounder.name == "oracle"
    frame = frame_for(objects)
    g = grounder.ground(frame, "pass the mustard bottle below the sponge")
    answer = objects[spec.tags["target_index"]].instance_id
    assert np.array_equal(g.mask, frame.segmentation == answer)
    assert g.mask.sum() == 100 and grounder.last_target == answer


def test_grounds_every_kind():
    rng = np.random.default_rng(4)
    spec = scenes.random_scene(rng, 6, True)
    objects = scenes.spec_objects(spec)
    grounder = OracleGrounder(FakeTruth(objects))
    frame = frame_for(objects)
    for kind in language.KINDS:
        for target in objects:
            ins = language.describe(objects, target.instance_id, kind, rng)
            if ins is not None:
                assert np.array_equal(grounder.ground(frame, ins.text).mask, frame.segmentation == target.instance_id)


def test_refuses_hidden_targets_ambiguity_and_frames_without_segmentation():
    objects = scenes.spec_objects(scenes.demo_scene())
    grounder = OracleGrounder(FakeTruth(objects))
    answer = language.resolve("pass the mustard bottle below the sponge", objects)
    with pytest.raises(OgrgError, match="not visible in the camera frame"):
        grounder.ground(frame_for(objects, hidden={answer}), "pass the mustard bottle below the sponge")
    with pytest.raises(OgrgError, match="3 objects match 'the mustard bottle'"):
        grounder.ground(frame_for(objects), "pass the mustard bottle")
    frame = frame_for(objects)
    frame.segmentation = None
    with pytest.raises(OgrgError, match="segmentation"):
        grounder.ground(frame, "pass the sponge")


def test_sees_the_scene_as_it_is_now():
    """Truth is read at each call: after an object moves, the same words can name another one."""
    objects = [SceneObject(1, "apple", (0.45, 0.10, 0.03)), SceneObject(2, "apple", (0.65, -0.10, 0.03))]
    truth = FakeTruth(objects)
    grounder = OracleGrounder(truth)
    assert grounder.ground(frame_for(objects), "the leftmost apple").mask.any()
    assert grounder.last_target == 1
    truth._objects = [SceneObject(1, "apple", (0.45, -0.15, 0.03)), objects[1]]
    grounder.ground(frame_for(truth._objects), "the leftmost apple")
    assert grounder.last_target == 2
