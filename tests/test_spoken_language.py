"""Instructions as people say them (#19): each names the object a person means, or is refused by the word at fault."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import scenes

DATA = Path(__file__).parent / "data"
# The README's demo scene: instance 1 the bottle below the sponge (2), 3 the bottle to its lower right
# (towards the robot's right), 4 the bottle to its upper left (away from the robot).
DEMO = scenes.spec_objects(scenes.demo_scene())


def objs(*items) -> list[SceneObject]:
    """SceneObjects from (name, x, y) triples, instance ids 10, 11, ..."""
    return [SceneObject(10 + i, name, (x, y, 0.03)) for i, (name, x, y) in enumerate(items)]


def test_the_demo_scene_is_the_one_the_phrasings_assume():
    assert [(o.instance_id, o.name) for o in DEMO] == [(1, "mustard_bottle"), (2, "sponge"), (3, "mustard_bottle"),
                                                       (4, "mustard_bottle")]


@pytest.mark.parametrize("text, expected", [
    # The eleven the issue found refused.
    ("pass the mustard bottle that's below the sponge", 1),
    ("i'd like the mustard bottle under the sponge", 1),
    ("the mustard bottle directly below the sponge", 1),
    ("the mustard bottle just below the sponge", 1),
    ("pass the mustard bottle right below the sponge please", 1),
    ("pass the mustard bottle in front of the sponge", 1),
    ("grab the bottle below the sponge", 1),
    ("get the yellow bottle beneath the sponge", 1),
    ("pass me the mustard under the green sponge", 1),
    ("bring me the kitchen sponge", 2),
    ("pass the mustard bottle nearest the robot", 1),
    # Nine more, naming each object of the scene.
    ("pass the mustard bottle below the sponge", 1),
    ("Could you hand me the mustard bottle under the sponge, please?", 1),
    ("the mustard bottle closest to me", 1),
    ("i'd like the second bottle from the left", 1),
    ("grab the bottle that's exactly to the lower right of the sponge", 3),
    ("pass the mustard bottles on the right side", 3),
    ("the mustard bottle farthest from the robot, thanks", 4),
    ("pick up the bottle to the upper left of the sponge", 4),
    ("give me the far bottle", 4),
])
def test_demo_scene_phrasings_name_the_intended_object(text, expected):
    assert language.resolve(text, DEMO) == expected


def test_the_ambiguous_instruction_is_still_refused():
    for text in ("pass the mustard bottle", "pass the bottles", "the yellow one"):
        with pytest.raises(OgrgError, match=r"^3 objects match"):
            language.resolve(text, DEMO)


def test_words_that_change_nothing_are_dropped_and_listed():
    plain = language.parse("the mustard bottle below the sponge")
    said = language.parse("kindly pass me the mustard bottle that's right below the kitchen sponge, please")
    assert said == plain
    assert said.ignored == ("kindly", "me", "right", "kitchen", "please")
    assert language.parse("the mustard bottle directly below the sponge").ignored == ("directly",)
    # "right" is a side where it names one, and "me" a place where it says who.
    assert language.parse("the cup right of the sponge").where == language.Relation("right", language.Noun("sponge"))
    assert language.parse("the cup on the right").where == language.Cell(None, "right")
    closest = language.parse("the cup closest to me")
    assert closest.ignored == () and closest.text() == "the cup nearest to the robot"


NOUNS = objs(("red_cup", 0.45, 0.12), ("dice", 0.45, 0.0), ("tissue_box", 0.45, -0.12), ("tennis_ball", 0.60, 0.12),
             ("soup_can", 0.60, 0.0), ("banana", 0.60, -0.12), ("red_block", 0.70, 0.10), ("wooden_block", 0.70, -0.05))


@pytest.mark.parametrize("text, expected", [
    ("the mug", 10), ("the die", 11), ("the box", 12), ("the tissues", 12), ("the ball", 13), ("the can", 14),
    ("the soup", 14), ("the fruit", 15), ("the wooden one", 17), ("the green ball", 13), ("the red mug", 10),
    ("the boxes", 12), ("one of the cups", 10), ("the tennis balls", 13),
    # "block" is a catalog category: the (coloured) blocks, not the wooden block.
    ("the block", 16),
])
def test_generic_partial_plural_and_other_nouns(text, expected):
    assert language.resolve(text, NOUNS) == expected


def test_a_generic_noun_over_several_objects_is_ambiguous():
    objects = objs(("tissue_box", 0.45, 0.0), ("sugar_box", 0.60, 0.1), ("apple", 0.6, -0.1))
    with pytest.raises(OgrgError, match=r"^2 objects match 'the box'"):
        language.resolve("pass the box", objects)
    assert language.resolve("the box on the left", objects) == 11


ROBOT = objs(("apple", 0.45, 0.00), ("apple", 0.62, 0.02), ("sponge", 0.55, 0.0), ("apple", 0.55, 0.14))


@pytest.mark.parametrize("text, expected", [
    ("the apple in front of the sponge", 10),  # towards the robot (smaller base x)
    ("the apple behind the sponge", 11),
    ("the apple closest to me", 10),
    ("the apple closest to the robot", 10),
    ("the apple nearest the robot", 10),
    ("the nearest apple", 10),
    ("the apple farthest from the robot", 11),
    ("the far apple", 11),
    ("the apple furthest away", 11),
    ("the closest apple to the sponge", 11),  # an adjective, then the object it is closest to
])
def test_robot_centred_words(text, expected):
    assert language.resolve(text, ROBOT) == expected


def test_robot_centred_words_rule_out_what_they_say():
    with pytest.raises(OgrgError, match=r"^no apple above the sponge"):  # "behind": none is straight behind it
        language.resolve("the apple behind the sponge", objs(("apple", 0.45, 0.0), ("sponge", 0.55, 0.0)))
    with pytest.raises(OgrgError, match="closest to the robot"):
        language.resolve("the apple to the left of me", ROBOT)


@pytest.mark.parametrize("text, expected", [
    ("the second apple from the left", 11),  # by y: 13, 11, 10
    ("the second apple from the front", 13),  # by distance along x from the robot's side: 10, 13, 11
    ("the first apple from the right", 10),
    ("the third apple from the top", 10),
    ("the second leftmost apple", 11),
])
def test_ordinals_count_from_a_side(text, expected):
    assert language.resolve(text, ROBOT) == expected


def test_an_ordinal_needs_a_side_and_enough_objects():
    with pytest.raises(OgrgError, match=r"^cannot read the position 'second'"):
        language.resolve("the second apple", ROBOT)
    with pytest.raises(OgrgError, match=r"^no fourth apple from the left"):
        language.resolve("the fourth apple from the left", ROBOT)


SIZES = objs(("tissue_box", 0.45, 0.12), ("cracker_box", 0.45, 0.0), ("sugar_box", 0.45, -0.12),
             ("tuna_can", 0.60, 0.12), ("coffee_can", 0.60, 0.0), ("soup_can", 0.60, -0.12), ("mustard_bottle", 0.7, 0.1))


@pytest.mark.parametrize("text, expected", [
    ("the biggest box", 11), ("the largest of the boxes", 11), ("the smallest box", 12), ("the tallest one", 14),
    ("the shortest can", 13), ("the tallest box", 11), ("the smallest thing", 13),
])
def test_superlatives_compare_catalog_sizes(text, expected):
    assert language.resolve(text, SIZES) == expected


def test_a_superlative_tie_is_refused():
    with pytest.raises(OgrgError, match=r"^3 objects tie for 'the tallest object'"):
        language.resolve("the tallest one", DEMO)


def test_between_two_objects():
    objects = objs(("sponge", 0.45, 0.12), ("red_cup", 0.45, -0.12), ("apple", 0.46, 0.0), ("apple", 0.65, 0.0))
    assert language.resolve("the apple between the sponge and the red cup", objects) == 12
    assert language.resolve("pass the apple right between the cup and the sponge", objects) == 12
    lone = [o for o in objects if o.instance_id != 12]  # the other apple stands well off the line between them
    with pytest.raises(OgrgError, match=r"^no apple between the sponge and the cup"):
        language.resolve("the apple between the sponge and the cup", lone)
    with pytest.raises(OgrgError, match="between which two objects"):
        language.resolve("the apple between the sponge", objects)


@pytest.mark.parametrize("text, message", [
    ("pass the mustrad bottle", r"^'mustrad' is not .*; did you mean 'mustard bottle'\?$"),
    ("pass the giraffe", r"^no object in the catalog matches 'giraffe'; known categories: apple, .*mustard bottle"),
    ("the purpel cup", r"^'purpel' .*did you mean 'purple'\?$"),
    ("the mustard bottle benath the sponge", r"^'benath' .*did you mean 'beneath'\?$"),
    ("the mustard bottle below the spnge", r"did you mean 'sponge'\?.*\(in the reference object\)$"),
    ("the mustard bottle that's not below the sponge", r"^'not' is not a colour, shape, category, position"),
    ("the mustard bottle and the sponge", r"names more than one object \('and'\)"),
])
def test_a_word_that_would_change_the_target_is_refused_by_name(text, message):
    with pytest.raises(OgrgError, match=message) as err:
        language.resolve(text, DEMO)
    assert "\n" not in str(err.value)


def test_the_parser_reads_generated_instructions_as_it_did_before_spoken_language():
    # Written at a1db1c8 by data/make_generated_readings.py: the generator's instructions over 90 seeded scenes,
    # with how that parser read each one (its canonical wording) and the object it resolved to.
    scenes_read = json.loads((DATA / "generated_readings.json").read_text())
    checked = 0
    for scene in scenes_read:
        objects = [SceneObject(i, name, (x, y, z)) for i, name, x, y, z in scene["objects"]]
        for text, reading, target in scene["readings"]:
            assert language.parse(text).text() == reading, text
            assert language.resolve(text, objects) == target, text
            checked += 1
    assert checked > 1000


def test_trial_summary_lists_the_ignored_words(tmp_path):
    ogrg = str(Path(sys.executable).parent / "ogrg")
    proc = subprocess.run([ogrg, "trial", "--grounder", "oracle", "--dry-run", "-i",
                           "pass the mustard bottle directly below the sponge, please"],
                          check=False, capture_output=True, text=True,
                          env={**os.environ, "OGRG_DATA_DIR": str(tmp_path)},
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ignored words (they do not change the object): directly, please" in proc.stdout
    assert "right object" in proc.stdout
