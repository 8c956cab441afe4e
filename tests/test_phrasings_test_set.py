"""The held-out TEST phrasing set (ogrg_robot/data/phrasings-test.json, #19): written after the spoken-language
step was tuned on the development set (phrasings.json), on other scenes, with other sentences; its families in
about the development set's proportions, and that the two sets share no scene and no sentence (the checks of
every set are in tests/test_phrasings.py)."""

from __future__ import annotations

import json
import re
from collections import Counter

from ogrg_robot import evaluate

TEST_PATH = evaluate.PHRASINGS.with_name("phrasings-test.json")
TEST = json.loads(TEST_PATH.read_text())
DEV = json.loads(evaluate.PHRASINGS.read_text())
FAMILIES = {"between", "casual", "contraction", "filler", "generic", "ordinal", "polite", "robot", "superlative",
            "synonym", "word_order"}


def _norm(text: str) -> str:
    return " ".join(re.findall(r"[a-z']+", text.lower()))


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
