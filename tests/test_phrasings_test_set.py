"""The held-out TEST phrasing set (ogrg_robot/data/phrasings-test.json, #19): written after the spoken-language
step was tuned on the development set (phrasings.json), on other scenes, with other sentences; the same checks as
the development set's, and that the two sets share no scene and no sentence."""

from __future__ import annotations

import json
import re
from collections import Counter

import numpy as np

from ogrg_robot import evaluate, language, reference
from ogrg_robot.language.query import KINDS
from ogrg_robot.sim import catalog, scenes

TEST_PATH = evaluate.PHRASINGS.with_name("phrasings-test.json")
TEST = json.loads(TEST_PATH.read_text())
DEV = json.loads(evaluate.PHRASINGS.read_text())
FAMILIES = {"between", "casual", "contraction", "filler", "generic", "ordinal", "polite", "robot", "superlative",
            "synonym", "word_order"}


def _norm(text: str) -> str:
    return " ".join(re.findall(r"[a-z']+", text.lower()))


def test_the_test_set_is_big_enough_and_every_target_is_one_clear_object():
    cases = evaluate.phrasing_cases(TEST_PATH)
    assert len(cases) >= 200 and len({c.scene for c in cases}) >= 50
    assert {c.family for c in cases} == FAMILIES
    for scene in TEST["scenes"]:
        placed = [reference.Placed(o["name"], o["x"], o["y"]) for o in scene["objects"]]
        for o in scene["objects"]:
            catalog.get(o["name"])  # a catalog object
        for ins in scene["instructions"]:
            t = ins["target"]
            i = reference.target_index(placed, t["name"], t.get("side"), t.get("rank"), t.get("sector"), t.get("of"))
            assert placed[i].name == t["name"]
    texts = [(c.scene, _norm(c.text)) for c in cases]
    assert len(set(texts)) == len(texts), "an instruction repeats on its scene"


def test_the_families_come_in_about_the_development_sets_proportions():
    test = Counter(c.family for c in evaluate.phrasing_cases(TEST_PATH))
    dev = Counter(c.family for c in evaluate.phrasing_cases())
    n_test, n_dev = sum(test.values()), sum(dev.values())
    for family in FAMILIES:
        assert test[family] >= 10, family  # enough of each for a rate that means something
        assert 0.5 <= (test[family] / n_test) / (dev[family] / n_dev) <= 2.0, family


def test_the_test_set_shares_no_scene_and_no_sentence_with_the_development_set():
    dev_ids = {s["id"] for s in DEV["scenes"]}
    dev_seeds = {tuple(s["made_by"]["seed"]) for s in DEV["scenes"]}
    dev_layouts = {tuple((o["name"], o["x"], o["y"]) for o in s["objects"]) for s in DEV["scenes"]}
    dev_texts = {_norm(ins["text"]) for s in DEV["scenes"] for ins in s["instructions"]}
    for scene in TEST["scenes"]:
        assert scene["id"] not in dev_ids
        assert tuple(scene["made_by"]["seed"]) not in dev_seeds
        assert tuple((o["name"], o["x"], o["y"]) for o in scene["objects"]) not in dev_layouts
        for ins in scene["instructions"]:
            assert _norm(ins["text"]) not in dev_texts, (scene["id"], ins["text"])


def test_no_test_instruction_is_one_the_generator_writes_for_its_scene():
    for scene in TEST["scenes"]:
        objects = scenes.spec_objects(evaluate.phrasing_spec(scene))
        generated = set()
        for draw in range(30):
            rng = np.random.default_rng([19, draw])
            for o in objects:
                for kind in KINDS:
                    ins = language.describe(objects, o.instance_id, kind, rng)
                    if ins is not None:
                        generated.add(_norm(ins.text))
        assert len(generated) > 50, scene["id"]
        for ins in scene["instructions"]:
            assert _norm(ins["text"]) not in generated, (scene["id"], ins["text"])
