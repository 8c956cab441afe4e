"""The grounder's geometric step for what only people say (#19), and the generator's instructions left as they were.

Spoken queries (closest to me, the second from the left, the tallest, between A and B) and nouns the network never
saw (the fruit, the mug, the green one) are grounded from the noun's regions; every instruction the generator
writes reaches the network with the same text by the same route as before, so the paper protocol cannot move.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.language.query import Relation
from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.inference import OGRGGrounder, TextScores
from ogrg_robot.model.inference_config import INFERENCE_SETTINGS
from ogrg_robot.model.routes import (
    candidate_texts,
    generator_like,
    network_text,
    noun_texts,
    plain_texts,
    positioned,
    route,
    widened_route,
)
from ogrg_robot.model.views import with_views
from ogrg_robot.sim import catalog, scenes

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# --- the generator's instructions: the same text by the same route ------------------------------


def generated_instructions(count: int = 400, seed: int = 19):
    """Instructions of every kind from seeded scenes: random ones (with duplicates, as the grounding sets) and the
    grasp protocol's."""
    for index in range(count):
        rng = np.random.default_rng([seed, index])
        n = int(rng.integers(1, 9))
        if index % 4 == 3:
            spec = scenes.grasp_eval_scene(rng, catalog.CATALOG[int(rng.integers(len(catalog.CATALOG)))].name,
                                           (4, 7)[index % 2])
        else:
            spec = scenes.random_scene(rng, n, [False, True, min(3, n)][index % 3])
        objects = scenes.spec_objects(spec)
        for o in objects:
            for kind in language.KINDS:
                ins = language.describe(objects, o.instance_id, kind, rng)
                if ins is not None:
                    yield ins


def calls_before_spoken_language(text: str) -> list[list[str]]:
    """The network's calls for ``text`` by the grounder as it was before #19, when neither noun is found: a Rel
    instruction's reference and noun in one batch, then (and for every other instruction) the raw text."""
    try:
        query = language.parse(text)
    except OgrgError:  # as the old step: an instruction that does not parse goes to the network
        return [[text]]
    if isinstance(query.where, Relation):
        return [[f"the {query.where.reference.text()}", f"the {query.noun.text()}"], [text]]
    return [[text]]


class Recorder:
    """A scorer that answers nothing (all-zero maps) and keeps each call's texts."""

    def __init__(self, shape=(24, 32)) -> None:
        self.calls: list[list[str]] = []
        self.shape = shape

    def __call__(self, frame, texts):
        self.calls.append(list(texts))
        return TextScores([np.zeros(self.shape, np.float32) for _ in texts], None, {})


def bare_grounder(relations: str | None = None) -> OGRGGrounder:
    from ogrg_robot.model.inference_config import InferenceConfig

    config = preset_config("tiny", "rga", image_size=64)
    return OGRGGrounder(nn.Identity(), None, config, inference=InferenceConfig(relations=relations))


def small_frame() -> RGBDFrame:
    return RGBDFrame(rgb=np.zeros((24, 32, 3), np.uint8), depth=np.full((24, 32), 0.8, np.float32),
                     intrinsics=CameraIntrinsics(40, 40, 16, 12, 32, 24), T_base_camera=np.eye(4), timestamp=0.0)


def test_every_generated_instruction_reaches_the_network_as_before():
    grounder, frame = bare_grounder(), small_frame()
    kinds: dict[str, int] = {}
    for ins in generated_instructions():
        assert generator_like(ins.text), ins.text
        way = route(ins.text)
        relation = isinstance(language.parse(ins.text).where, Relation)
        assert way.kind == ("relation" if relation else "text"), ins.text
        assert way.text == ins.text
        assert network_text(ins.text) == (None if relation else ins.text)
        scorer = Recorder()
        grounder.ground_scored(frame, ins.text, scorer)
        before = calls_before_spoken_language(ins.text)
        assert scorer.calls[: len(before)] == before, ins.text
        after = scorer.calls[len(before):]
        if after and positioned(way):  # nothing lit for "the leftmost cup": the noun's regions are asked for
            assert after.pop(0) == list(candidate_texts(way.query)), ins.text
        if after:  # only after nothing was found for a bare "block": is it a wooden one?
            wider = widened_route(way)
            assert wider is not None and way.query is not None, ins.text
            assert after[0] == list(plain_texts(way.query.noun)), ins.text
        kinds[ins.kind] = kinds.get(ins.kind, 0) + 1
    assert set(kinds) == set(language.KINDS) and min(kinds.values()) > 300, kinds  # sampled widely


def test_the_paper_setting_gives_the_network_every_raw_text():
    grounder, frame = bare_grounder(INFERENCE_SETTINGS["paper"].relations), small_frame()
    texts = [ins.text for _, ins in zip(range(300), generated_instructions(seed=7))]
    texts += ["the mug furthest to the left", "the second tin from the left", "pass me the fruit",
              "i'd like the tuna can that's on the far right", "the plum between the coffee can and the red cup"]
    for text in texts:
        scorer = Recorder()
        grounder.ground_scored(frame, text, scorer)
        assert scorer.calls == [[text]], text
        assert route(text, "network").kind == "text"


@pytest.mark.parametrize(("text", "kind", "said"), [
    ("the cup closest to me", "spoken", "the cup nearest to the robot"),
    ("the second bottle from the left", "spoken", "the second mustard bottle from the left"),
    ("the tallest box", "spoken", "the tallest box"),
    ("the sponge between the apple and the plum", "spoken", "the sponge between the apple and the plum"),
    ("pass me the fruit", "noun", "the fruit"),
    ("the green one", "noun", "the green object"),
    ("the mug", "text", "the cup"),  # a synonym: the network gets the word it learned
    ("the die on the far left please", "noun", "the leftmost dice"),  # a people's position: from the regions
    ("i'd like the red cup", "text", "the red cup"),  # a contraction
    ("the kitchen sponge, please", "text", "the sponge"),  # filler and a comma
    ("the mug below the sponge", "relation", "the cup below the sponge"),
])
def test_what_people_say_takes_its_route_with_the_canonical_wording(text, kind, said):
    way = route(text)
    assert (way.kind, way.text) == (kind, said)  # the text: the network's on the text route, and the fallback


def test_a_noun_the_network_never_saw_is_asked_as_its_categories():
    assert set(noun_texts(language.parse("the fruit").noun)) == {
        "the banana", "the apple", "the lemon", "the orange", "the plum", "the peach", "the pear"}
    assert set(noun_texts(language.parse("the green one").noun)) == {
        "the sponge", "the green cup", "the tennis ball", "the green block", "the pear"}
    assert noun_texts(language.parse("the red fruit").noun) == ("the apple",)
    assert noun_texts(language.parse("the mug").noun) == ("the cup",)  # a synonym: one category, as it is
    assert len(noun_texts(language.parse("the biggest thing").noun)) == len({o.category for o in catalog.CATALOG})


# --- each new route picks the region its words name: a scripted scorer over a top-down frame ------

W, H, F = 160, 120, 400.0  # a camera 0.8 m above (0.55, 0) looking down: one pixel is 2 mm on the table
CAMERA_Z = 0.8


def top_down_frame() -> RGBDFrame:
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # image up = +x, right = -y
    T[:3, 3] = (0.55, 0.0, CAMERA_Z)
    return RGBDFrame(rgb=np.zeros((H, W, 3), np.uint8), depth=np.full((H, W), CAMERA_Z, np.float32),
                     intrinsics=CameraIntrinsics(F, F, W / 2, H / 2, W, H), T_base_camera=T, timestamp=0.0)


class Scene:
    """Square objects on the table of a top-down frame, and a scorer that lights the ones each text names."""

    def __init__(self) -> None:
        self.frame = top_down_frame()
        self.masks: dict[str, np.ndarray] = {}
        self.lit: dict[str, list[str]] = {}  # text -> the objects it lights
        self.calls: list[list[str]] = []

    def add(self, name: str, x: float, y: float, side: float = 0.05, height: float = 0.05,
            texts: tuple[str, ...] = ()) -> None:
        """An object of ``side`` x ``side`` m at base (x, y), ``height`` tall, lit by each of ``texts``."""
        u = W / 2 - y * F / CAMERA_Z
        v = H / 2 - (x - 0.55) * F / CAMERA_Z
        half = side / 2 * F / (CAMERA_Z - height)
        mask = np.zeros((H, W), bool)
        mask[int(round(v - half)): int(round(v + half)), int(round(u - half)): int(round(u + half))] = True
        self.frame.depth[mask] = CAMERA_Z - height
        self.masks[name] = mask
        for text in texts:
            self.lit.setdefault(text, []).append(name)

    def scores(self, frame, texts):
        self.calls.append(list(texts))
        maps = []
        for text in texts:
            m = np.zeros((H, W), np.float32)
            for name in self.lit.get(text, []):
                m[self.masks[name]] = 0.95
            maps.append(m)
        return TextScores(maps, None, {})

    def ground(self, text: str) -> str:
        """The one object the grounding covers: most of it, and (but a seam with a touching one) nothing else."""
        g = bare_grounder().ground_scored(self.frame, text, self.scores)
        return covered_object(g.mask, self.masks)


def covered_object(mask: np.ndarray, masks: dict[str, np.ndarray]) -> str:
    covered = [name for name, m in masks.items() if (mask & m).sum() > 0.8 * m.sum()]
    assert len(covered) == 1, covered
    assert (mask & ~masks[covered[0]]).sum() < 0.1 * masks[covered[0]].sum()
    return covered[0]


def three_cups() -> Scene:
    s = Scene()
    s.add("near", 0.48, 0.05, texts=("the cup",))
    s.add("middle", 0.56, -0.02, texts=("the cup",))
    s.add("far", 0.62, 0.10, texts=("the cup",))
    return s


@pytest.mark.parametrize(("text", "meant"), [
    ("the cup closest to me", "near"), ("the cup nearest to the robot", "near"),
    ("the cup furthest from you", "far"), ("the far cup", "far"),
])
def test_from_the_robot_picks_by_the_distance_to_its_base(text, meant):
    s = three_cups()
    assert s.ground(text) == meant
    assert s.calls == [["the cup"]]  # the noun's canonical wording, once


@pytest.mark.parametrize(("text", "meant"), [
    ("the second cup from the left", "near"),  # left = +y: far (0.10), near (0.05), middle (-0.02)
    ("the first cup from the right", "middle"), ("the second cup from the front", "middle"),
    ("from the back, the second cup", "middle"),
])
def test_ordinals_count_the_regions_from_the_side(text, meant):
    assert three_cups().ground(text) == meant


def test_an_ordinal_beyond_the_candidates_falls_back_on_the_network():
    s = three_cups()
    s.lit["the fourth cup from the left"] = ["far"]  # what the network would make of the whole text
    assert s.ground("the fourth cup from the left") == "far"
    assert s.calls == [["the cup"], ["the fourth cup from the left"]]


def test_a_position_the_network_lit_nothing_for_picks_among_the_nouns_regions():
    s = three_cups()  # "the cup" lights all three; "the leftmost cup" (a generator's text) lights nothing
    assert route("the leftmost cup").kind == "text"
    assert s.ground("the leftmost cup") == "far"  # left = +y: far (0.10), near (0.05), middle (-0.02)
    assert s.calls == [["the leftmost cup"], ["the cup"]]
    assert s.ground("pass the rightmost cup") == "middle"


@pytest.mark.parametrize("side", [0.05, 0.14])  # one cup; a blob the size of several, cut into parts
def test_one_region_is_no_choice_among_look_alikes_so_it_refuses(side):
    s = Scene()
    s.add("only", 0.56, 0.05, side=side, texts=("the cup",))
    if side > 0.1:
        candidates = bare_grounder()._candidates(s.frame, [("the cup", s.scores(s.frame, ["the cup"]).scores[0])],
                                                 [], True, 0.0)
        assert len(candidates) > 1  # the cutter's parts, in one place
    g = bare_grounder().ground_scored(s.frame, "the leftmost cup", s.scores)
    assert g.empty
    assert s.calls[-2:] == [["the leftmost cup"], ["the cup"]]


def test_superlatives_measure_height_and_size_from_depth():
    s = Scene()
    s.add("tall thin", 0.50, 0.08, side=0.04, height=0.11, texts=("the sugar box", "the pudding box"))
    s.add("wide low", 0.60, 0.00, side=0.09, height=0.06, texts=("the cracker box",))
    s.add("small", 0.52, -0.09, side=0.045, height=0.03, texts=("the gelatin box",))
    assert s.ground("the tallest box") == "tall thin"
    assert s.ground("the biggest box") == "wide low"  # 0.09^2 x 0.06 against 0.04^2 x 0.11
    assert s.ground("the smallest box") == "small"
    assert s.ground("the shortest box") == "small"
    box_texts = noun_texts(language.parse("the box").noun)
    assert s.calls[0] == list(box_texts[:4]) and sum(s.calls[:2], []) == list(box_texts)  # batches of four


def test_between_picks_the_candidate_beside_the_segment():
    s = Scene()
    s.add("apple", 0.50, 0.10, texts=("the apple",))
    s.add("plum", 0.50, -0.10, texts=("the plum",))
    s.add("between", 0.52, 0.00, texts=("the sponge",))
    s.add("aside", 0.62, 0.09, texts=("the sponge",))
    assert s.ground("the sponge between the apple and the plum") == "between"
    assert s.calls == [["the apple", "the plum", "the sponge"]]


def test_a_group_word_pools_its_categories_and_a_position_picks_among_them():
    s = Scene()
    s.add("apple", 0.50, 0.10, side=0.06, height=0.07, texts=("the apple",))
    s.add("lemon", 0.58, -0.05, side=0.05, height=0.05, texts=("the lemon", "the orange"))  # lit twice: one object
    s.add("cup", 0.62, 0.05, texts=("the cup",))
    assert s.ground("the fruit on the far left") == "apple"
    assert s.ground("the rightmost fruit") == "lemon"
    assert s.ground("the fruit closest to me") == "apple"
    assert s.ground("the second fruit from the left") == "lemon"  # the lemon counted once


def test_a_group_word_alone_takes_the_surest_of_its_regions():
    s = Scene()
    s.add("can", 0.55, 0.05, texts=("the soup can",))
    s.add("cup", 0.60, -0.05, texts=("the cup",))
    s.lit["the tuna can"] = []
    assert s.ground("pass the tin") == "can"
    assert s.ground("the can, please") == "can"


def test_specks_are_no_candidates_and_touching_objects_are_told_apart():
    s = Scene()
    s.add("left", 0.55, 0.060, side=0.05, texts=("the wooden block",))
    s.add("touching", 0.55, 0.010, side=0.05, texts=("the wooden block",))  # one region with the one before
    s.add("speck", 0.62, -0.10, side=0.012, texts=("the wooden block",))  # a speck the network half-lit
    s.add("right", 0.50, -0.06, side=0.05, texts=("the wooden block",))
    assert s.ground("the second wooden block from the left") == "touching"
    assert s.ground("the first wooden block from the right") == "right"


def test_the_relation_step_reads_a_group_reference_and_a_synonym():
    s = Scene()
    s.add("can", 0.55, 0.00, texts=("the coffee can",))
    s.add("cup above", 0.63, 0.00, texts=("the cup",))
    s.add("cup below", 0.47, 0.01, texts=("the cup",))
    assert s.ground("the mug behind the tin") == "cup above"
    assert s.ground("the mug in front of the can") == "cup below"


# --- through the test-time views, with a stand-in network that reads the words ---------------------


class ColourFromText(nn.Module):
    """A stand-in OGRG that masks the pixels of each colour its text names ("red", "green")."""

    def __init__(self, tokenizer):
        super().__init__()
        self.red, self.green = tokenizer.convert_tokens_to_ids(["red", "green"])

    def forward(self, image, depth, ids, attn, texts_per_image=1):
        image = image.repeat(texts_per_image, 1, 1, 1)
        red = (image[:, :1] - image[:, 1:2]) > 1.0
        green = (image[:, 1:2] - image[:, :1]) > 1.0
        says_red = (ids == self.red).any(dim=1).view(-1, 1, 1, 1)
        says_green = (ids == self.green).any(dim=1).view(-1, 1, 1, 1)
        return {"mask": ((red & says_red) | (green & says_green)).float() * 20 - 10}


def test_spoken_queries_through_the_flipped_views():
    config = preset_config("tiny", "rga", image_size=64)
    tokenizer = load_tokenizer(config.text)
    grounder = with_views(OGRGGrounder(ColourFromText(tokenizer), tokenizer, config))
    s = Scene()
    for name, x, y in (("near", 0.47, 0.06), ("middle", 0.55, -0.04), ("far", 0.63, 0.02)):
        s.add(name, x, y)
        s.frame.rgb[s.masks[name]] = (220, 40, 40)
    s.add("sponge", 0.55, 0.10)
    s.frame.rgb[s.masks["sponge"]] = (40, 200, 40)
    with torch.inference_mode():
        for text, meant in (("the red cup closest to me", "near"), ("the second red cup from the front", "middle"),
                            ("the red mug at the very back", "far"),
                            ("the red cup that's furthest to the right", "middle")):
            assert covered_object(grounder.ground(s.frame, text).mask, s.masks) == meant, text


class Answers(Recorder):
    """A scorer that finds an object (a square of certainty) only for the texts in ``found``."""

    def __init__(self, found: dict[str, tuple[int, int]], shape=(24, 32)) -> None:
        super().__init__(shape)
        self.found = found

    def __call__(self, frame, texts):
        self.calls.append(list(texts))
        maps = []
        for text in texts:
            score = np.zeros(self.shape, np.float32)
            if text in self.found:
                row, col = self.found[text]
                score[row : row + 6, col : col + 6] = 1.0
            maps.append(score)
        return TextScores(maps, None, {})


def test_the_block_is_the_wooden_block_only_where_the_network_finds_no_plain_block():
    grounder, frame = bare_grounder(), small_frame()
    wooden = Answers({"the wooden block": (8, 10)})
    found = grounder.ground_scored(frame, "grab the block", wooden)
    assert found.mask[10, 12] and found.mask.sum() == 36
    assert wooden.calls == [["grab the block"], ["the red block", "the blue block", "the green block"],
                            ["the wooden block"]]
    both = Answers({"grab the block": (2, 2), "the wooden block": (8, 10)})  # a plain block is seen: it is the one
    found = grounder.ground_scored(frame, "grab the block", both)
    assert found.mask[4, 4] and not found.mask[10, 12] and both.calls == [["grab the block"]]
    # the network misses "the block" but sees a green one: no wooden block is taken for it (nothing is found)
    assert grounder.ground_scored(frame, "grab the block", Answers({"the green block": (2, 2),
                                                                     "the wooden block": (8, 10)})).empty
    assert grounder.ground_scored(frame, "the red block", Answers({"the wooden block": (8, 10)})).empty
