"""The perception adapters: frames in, Grounding / PixelGrasp out, at the frame's size and conventions."""

import math

import numpy as np
import pytest
import torch
from torch import nn

from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.checkpoint import save_checkpoint
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.inference import OGRGGrounder, likeliest_region, load_grounder
from ogrg_robot.model.inference_config import InferenceConfig
from ogrg_robot.model.mgn import build_mgn
from ogrg_robot.model.mgn_grasp import ANGLE_NUDGES_DEG, MGNGraspPredictor, load_predictor
from ogrg_robot.model.ogrg import build_ogrg
from ogrg_robot.model.preprocess import Letterbox
from ogrg_robot.model.views import FlipViewsGrounder, mirrored_instruction, upside_down_instruction, with_views
from ogrg_robot.perception import Grounding

pytestmark = pytest.mark.usefixtures("one_torch_thread")
H, W = 120, 160
ARGMAX = InferenceConfig(mgn_pick="argmax")


def _frame(hole_at=None):
    rgb = np.full((H, W, 3), 90, np.uint8)
    rgb[30:70, 40:100] = (230, 40, 40)  # a red block
    depth = np.full((H, W), 0.8, np.float32)
    depth[30:70, 40:100] = 0.72
    if hole_at is not None:
        u, v = hole_at
        depth[v - 2 : v + 3, u - 2 : u + 3] = np.nan
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=CameraIntrinsics(150, 150, W / 2, H / 2, W, H),
                     T_base_camera=np.eye(4), timestamp=0.0)


class RedIsTheTarget(nn.Module):
    """A stand-in OGRG: the mask logit says 'red pixels'; RGS maps are constants (30 degrees, P = 0.25)."""

    def __init__(self, task):
        super().__init__()
        self.task = task

    def forward(self, image, depth, ids, attn, texts_per_image=1):
        image = image.repeat(texts_per_image, 1, 1, 1)  # the grounder passes each view once
        red = image[:, :1] - image[:, 1:2]
        out = {"mask": (red > 1.0).float() * 20 - 10}
        if self.task == "rgs":
            ones = torch.ones_like(red)
            out.update(quality=ones * 0.8, sin2=ones * math.sin(math.radians(60)),
                       cos2=ones * math.cos(math.radians(60)), width=ones * 0.25)
        return out


class PeakAt(nn.Module):
    """A stand-in MGN whose affordance peaks at one input pixel and rotation."""

    def __init__(self, u, v, k):
        super().__init__()
        self.u, self.v, self.k = u, v, k

    def affordance(self, image, depth, mask):
        s = image.shape[-1]
        yy, xx = torch.meshgrid(torch.arange(s), torch.arange(s), indexing="ij")
        bump = torch.exp(-((xx - self.u) ** 2 + (yy - self.v) ** 2) / 8.0)
        a = torch.full((1, 6, s, s), 0.1)
        a[0, self.k] = 0.1 + 0.8 * bump
        return a


@pytest.mark.parametrize("task", ["rga", "rgs"])
def test_grounder_maps_the_mask_back_to_the_frame(task):
    config = preset_config("tiny", task, image_size=64)
    grounder = OGRGGrounder(RedIsTheTarget(task), load_tokenizer(config.text), config)
    g = grounder.ground(_frame(), "the red block")
    assert g.mask.shape == (H, W) and g.mask.dtype == bool and g.score.shape == (H, W)
    truth = np.zeros((H, W), bool)
    truth[30:70, 40:100] = True
    assert (g.mask & truth).sum() / (g.mask | truth).sum() > 0.9
    if task == "rgs":
        assert set(g.maps) == {"quality", "angle", "width_px"}
        assert all(m.shape == (H, W) for m in g.maps.values())
        np.testing.assert_allclose(g.maps["angle"], math.radians(30), atol=1e-5)
        scale = Letterbox.fit(H, W, 64).scale  # 25 input pixels are 25 / scale frame pixels
        np.testing.assert_allclose(g.maps["width_px"], 25.0 / scale, rtol=1e-5)
    else:
        assert g.maps == {}


def test_a_mask_split_over_objects_keeps_its_surest_region_or_the_one_with_the_most_probability():
    score = np.zeros((H, W), np.float32)
    score[10:20, 10:20] = 0.9  # small and sure: mass 90
    score[50:70, 50:70] = 0.6  # larger, less sure: mass 240, the likelier object by mass
    score[70, 70] = 0.6  # touches the big region diagonally: part of it
    mask = score >= 0.5
    kept = likeliest_region(mask, score, "mass")
    assert kept.sum() == 401 and kept[60, 60] and kept[70, 70] and not kept[15, 15]
    one = np.zeros((H, W), bool)
    one[5:9, 5:9] = True
    np.testing.assert_array_equal(likeliest_region(one, one.astype(np.float32)), one)
    # By mean probability (the default), the small sure region wins.
    surest = likeliest_region(mask, score)
    assert surest.sum() == 100 and surest[15, 15] and not surest[60, 60]


def test_argmax_pick_takes_the_best_grasp_in_the_mask_with_the_documented_angle():
    config = preset_config("tiny")
    box = Letterbox.fit(H, W, config.mgn.image_size)
    u_in, v_in = box.to_input(70, 50)
    predictor = MGNGraspPredictor(PeakAt(round(u_in), round(v_in), k=4), config, inference=ARGMAX)
    mask = np.zeros((H, W), bool)
    mask[30:70, 40:100] = True
    grasp = predictor.predict(_frame(), Grounding(mask=mask))
    assert abs(grasp.u - 70) <= 1.5 and abs(grasp.v - 50) <= 1.5
    assert grasp.angle == pytest.approx(math.radians(120))
    assert grasp.width == config.mgn.opening_width
    assert grasp.depth == pytest.approx(0.72)
    assert grasp.maps["affordance"].shape == (6, H, W)
    # A peak outside the mask is not taken.
    outside = MGNGraspPredictor(PeakAt(*map(round, box.to_input(130, 100)), k=1), config, inference=ARGMAX)
    grasp = outside.predict(_frame(), Grounding(mask=mask))
    assert mask[int(grasp.v), int(grasp.u)]
    assert predictor.predict(_frame(), Grounding(mask=np.zeros((H, W), bool))) is None


def test_missing_depth_at_the_grasp_falls_back_to_valid_depths_nearby():
    config = preset_config("tiny")
    box = Letterbox.fit(H, W, config.mgn.image_size)
    predictor = MGNGraspPredictor(PeakAt(*map(round, box.to_input(70, 50)), k=0), config, inference=ARGMAX)
    mask = np.zeros((H, W), bool)
    mask[30:70, 40:100] = True
    grasp = predictor.predict(_frame(hole_at=(70, 50)), Grounding(mask=mask))
    assert grasp.depth == pytest.approx(0.72)


def test_checkpoint_loads_into_working_adapters(tmp_path):
    config = preset_config("tiny", "rga", image_size=64)
    torch.manual_seed(0)
    path = save_checkpoint(tmp_path / "tiny-rga", config, ogrg=build_ogrg(config), mgn=build_mgn(config.mgn))
    grounder, predictor = load_grounder(path), load_predictor(path)
    g = grounder.ground(_frame(), "the red block")
    assert g.mask.shape == (H, W)
    mask = np.zeros((H, W), bool)
    mask[30:70, 40:100] = True
    grasp = predictor.predict(_frame(), Grounding(mask=mask))
    assert mask[int(grasp.v), int(grasp.u)]
    # One of the MGN's rotations (30 degrees apart), turned by the checked pick if its hand was blocked.
    turns = [math.remainder(grasp.angle - math.radians(t), math.radians(30)) for t in (0.0, *ANGLE_NUDGES_DEG)]
    assert min(abs(t) for t in turns) == pytest.approx(0.0, abs=1e-9)
    assert 0.0 <= grasp.quality <= 1.0 and grasp.depth == pytest.approx(0.72)


def test_mirrored_instruction_swaps_only_the_words_left_and_right():
    assert mirrored_instruction("the bright cup left of the sponge") == "the bright cup right of the sponge"
    assert mirrored_instruction("pass the leftmost apple") == "pass the rightmost apple"
    assert mirrored_instruction("the X to the upper right of the Y") == "the X to the upper left of the Y"
    assert mirrored_instruction("the bottom center dice") == "the bottom center dice"


class SideFromText(nn.Module):
    """A stand-in OGRG that masks the image half its instruction names ("left" or "right")."""

    def __init__(self, tokenizer):
        super().__init__()
        self.left = tokenizer.convert_tokens_to_ids("left")

    def forward(self, image, depth, ids, attn, texts_per_image=1):
        image = image.repeat(texts_per_image, 1, 1, 1)  # the grounder passes each view once
        s = image.shape[-1]
        out = torch.full((image.shape[0], 1, s, s), -10.0)
        for b in range(image.shape[0]):
            side = slice(0, s // 2) if bool((ids[b] == self.left).any()) else slice(s // 2, s)
            out[b, :, :, side] = 10.0
        return {"mask": out}


def test_mirror_averaging_grounds_the_mirrored_pass_with_the_mirrored_words():
    """Both passes must agree on "the left one": wrong text or a missing flip back would average to 0.5 everywhere."""
    config = preset_config("tiny", "rga", image_size=64)
    tokenizer = load_tokenizer(config.text)
    grounder = with_views(OGRGGrounder(SideFromText(tokenizer), tokenizer, config))
    assert isinstance(grounder, FlipViewsGrounder) and grounder.views == ("", "h", "v", "hv")  # RGA's default
    rgs = preset_config("tiny", "rgs", image_size=64)  # none for RGS, whose grasp maps come from the first view
    assert isinstance(with_views(OGRGGrounder(RedIsTheTarget("rgs"), tokenizer, rgs)), OGRGGrounder)
    g = grounder.ground(_frame(), "the left one")
    np.testing.assert_allclose(g.score[:, : W // 2 - 2], 1.0, atol=1e-3)
    np.testing.assert_allclose(g.score[:, W // 2 + 2 :], 0.0, atol=1e-3)
    assert g.mask[:, : W // 2 - 2].all() and not g.mask[:, W // 2 + 2 :].any()


def test_upside_down_instruction_swaps_only_the_vertical_words():
    assert upside_down_instruction("pick up the apple above the block") == "pick up the apple below the block"
    assert upside_down_instruction("the uppermost cup in the bottom row") == "the lowermost cup in the top row"
    assert upside_down_instruction("the X to the upper left of the Y, under the Z") == \
        "the X to the lower left of the Y, above the Z"
    assert upside_down_instruction("the bottle at the middle right") == "the bottle at the middle right"


class QuadrantFromText(nn.Module):
    """A stand-in OGRG that masks the image quadrant its instruction names ("top"/"bottom", "left"/"right")."""

    def __init__(self, tokenizer):
        super().__init__()
        self.left, self.top = tokenizer.convert_tokens_to_ids(["left", "top"])

    def forward(self, image, depth, ids, attn, texts_per_image=1):
        image = image.repeat(texts_per_image, 1, 1, 1)  # the grounder passes each view once
        s = image.shape[-1]
        out = torch.full((image.shape[0], 1, s, s), -10.0)
        for b in range(image.shape[0]):
            rows = slice(0, s // 2) if bool((ids[b] == self.top).any()) else slice(s // 2, s)
            cols = slice(0, s // 2) if bool((ids[b] == self.left).any()) else slice(s // 2, s)
            out[b, :, rows, cols] = 10.0
        return {"mask": out}


def test_flipped_views_are_grounded_with_the_flipped_words_and_flipped_back():
    """All four views must agree on "the top left one": a wrong swap or flip would leave 0.75 or less there."""
    config = preset_config("tiny", "rga", image_size=64)
    tokenizer = load_tokenizer(config.text)
    plain = OGRGGrounder(QuadrantFromText(tokenizer), tokenizer, config)
    grounder = with_views(plain)
    assert isinstance(grounder, FlipViewsGrounder) and grounder.grounder is plain
    g = grounder.ground(_frame(), "the top left one")
    np.testing.assert_allclose(g.score[: H // 2 - 2, : W // 2 - 2], 1.0, atol=1e-3)
    assert g.score[H // 2 + 2 :].max() < 1e-3 and g.score[:, W // 2 + 2 :].max() < 1e-3
    # One view: the same answer, from the frame alone.
    assert plain.ground(_frame(), "the bottom right one").score[H // 2 + 2 :, W // 2 + 2 :].min() > 0.999


class ColourFromText(nn.Module):
    """A stand-in OGRG that masks the pixels of each colour its instruction names ("red", "green")."""

    def __init__(self, tokenizer):
        super().__init__()
        self.red, self.green = tokenizer.convert_tokens_to_ids(["red", "green"])
        self.texts_seen = 0

    def forward(self, image, depth, ids, attn, texts_per_image=1):
        image = image.repeat(texts_per_image, 1, 1, 1)  # the grounder passes each view once
        self.texts_seen += image.shape[0]
        red = (image[:, :1] - image[:, 1:2]) > 1.0
        green = (image[:, 1:2] - image[:, :1]) > 1.0
        says_red = (ids == self.red).any(dim=1).view(-1, 1, 1, 1)
        says_green = (ids == self.green).any(dim=1).view(-1, 1, 1, 1)
        return {"mask": ((red & says_red) | (green & says_green)).float() * 20 - 10}


def _top_down_frame(red_blocks):
    """A camera 0.8 m above (0.55, 0) looking down, image up = base +x and image right = base -y (the
    instruction language's sense): a green block in the middle and red blocks at ``red_blocks`` (row, col)."""
    rgb = np.full((H, W, 3), 90, np.uint8)
    depth = np.full((H, W), 0.8, np.float32)
    for (v, u), colour in [((H // 2, W // 2), (40, 200, 40))] + [(rc, (220, 40, 40)) for rc in red_blocks]:
        rgb[v - 6 : v + 6, u - 6 : u + 6] = colour
        depth[v - 6 : v + 6, u - 6 : u + 6] = 0.75
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # columns: camera x, y, z in base
    T[:3, 3] = (0.55, 0.0, 0.8)
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=CameraIntrinsics(150, 150, W / 2, H / 2, W, H),
                     T_base_camera=T, timestamp=0.0)


def _only_near(mask, v, u, r=10):
    near = np.zeros_like(mask)
    near[v - r : v + r, u - r : u + r] = True
    return bool(mask[v, u]) and not (mask & ~near).any()


def test_geometric_relations_pick_the_candidate_the_relation_names():
    """Three identical red cups around a green sponge: the relation, not the network, tells them apart."""
    from ogrg_robot import language

    config = preset_config("tiny", "rga", image_size=64)
    tokenizer = load_tokenizer(config.text)
    model = ColourFromText(tokenizer)
    grounder = with_views(OGRGGrounder(model, tokenizer, config))
    assert grounder.grounder.relations == "geometric"  # RGA's default
    cups = {"above": (H // 2 - 30, W // 2), "below": (H // 2 + 30, W // 2 + 8), "left": (H // 2 - 4, W // 2 - 40)}
    frame = _top_down_frame(cups.values())
    for words, direction in (("below", "below"), ("above", "above"), ("to the left of", "left"),
                             ("under", "below")):
        model.texts_seen = 0
        g = grounder.ground(frame, f"pass the red cup {words} the green sponge")
        v, u = cups[direction]
        assert g.mask[v - 5 : v + 5, u - 5 : u + 5].all(), words
        assert _only_near(g.mask, v, u)  # that cup alone: not the sponge, not another cup
        assert model.texts_seen == 2 * 4  # the sponge and "the red cup", four views each, in one run
    # "nearest to": the left cup is 40 px away, the others 30 and 31.
    g = grounder.ground(frame, "the red cup nearest to the green sponge")
    assert _only_near(g.mask, *cups["above"])
    # The same positions resolved by the language's own predicates, as the generator and the oracle do.
    positions = {d: (0.55 + (H / 2 - v) * 0.75 / 150, (W / 2 - u) * 0.75 / 150) for d, (v, u) in cups.items()}
    q = language.parse("the red cup below the green sponge")
    scores = language.where_scores(q.where, list(positions.values()), (0.55, 0.0))
    assert list(positions)[int(np.argmax(scores))] == "below"


def test_without_the_reference_or_for_other_kinds_the_network_grounds_the_whole_instruction():
    config = preset_config("tiny", "rga", image_size=64)
    tokenizer = load_tokenizer(config.text)
    model = ColourFromText(tokenizer)
    grounder = with_views(OGRGGrounder(model, tokenizer, config))
    frame = _top_down_frame([(H // 2 - 30, W // 2)])
    for text in ("the red cup below the blue sponge",  # no blue sponge is seen: nothing to relate to
                 "the red cup at the top of the workspace",  # Abs: the network's
                 "the red cup"):
        model.texts_seen = 0
        g = grounder.ground(frame, text)
        assert g.mask[H // 2 - 30, W // 2] and not g.mask[H // 2, W // 2]
        assert model.texts_seen == 4 * (1 + 2 * text.endswith("sponge"))  # a relation step that failed, then the network
    network = InferenceConfig(relations="network")
    grounder = with_views(OGRGGrounder(model, tokenizer, config, inference=network))
    model.texts_seen = 0  # the paper's: the whole instruction, once
    g = grounder.ground(frame, "the red cup below the green sponge")
    assert model.texts_seen == 4 and g.mask.any()
