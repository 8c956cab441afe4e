"""The clarification's numbered picture (#19): the frame saved with each candidate's number on it."""

from __future__ import annotations

import re

import cv2
import numpy as np
from test_clarify import on_a_terminal

from ogrg_robot.cli.trial import numbered_picture
from ogrg_robot.language import clarify
from ogrg_robot.rig import open_rig, sim_config
from ogrg_robot.sim import scenes


def test_the_picture_numbers_each_candidate_where_it_lies(tmp_path):
    rig = open_rig(sim_config(), scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
        objects = rig.truth.objects()
        found = clarify.matching("pass the mustard bottle", objects)
    finally:
        rig.close()
    assert len(found) == 3
    path = numbered_picture(frame, found, tmp_path / "pic.png")
    image = cv2.imread(str(path))[:, :, ::-1]
    assert image.shape == frame.rgb.shape
    changed = np.any(image != frame.rgb, axis=2)
    for o in found:
        ys, xs = np.nonzero(frame.segmentation == o.instance_id)
        v, u = int(ys.mean()), int(xs.mean())
        assert changed[v - 3: v + 4, u - 3: u + 4].any(), f"no number on {o}"
    others = [o for o in objects if o not in found]  # the sponge is no candidate: left as it was
    for o in others:
        ys, xs = np.nonzero(frame.segmentation == o.instance_id)
        assert not changed[int(ys.mean()), int(xs.mean())]
    # Three marks, each a white disc with a dark number: 3 separate blobs of changed pixels.
    count, _ = cv2.connectedComponents(changed.astype(np.uint8))
    assert count - 1 == 3


def test_the_prompt_says_where_the_picture_is(tmp_path):
    out, code = on_a_terminal(["trial", "--grounder", "oracle", "-i", "pass the mustard bottle"], tmp_path, b"1\n")
    assert code == 0, out
    (line,) = [x for x in out.splitlines() if x.startswith("picture with the numbers: ")]
    path = line.removeprefix("picture with the numbers: ").strip()
    assert path.startswith(str(tmp_path)) and re.search(r"clarify-\d{8}-\d{6}\.png$", path)
    assert cv2.imread(path) is not None
    assert out.index("3: the mustard bottle") < out.index("picture with the numbers") < out.index("which one?")
