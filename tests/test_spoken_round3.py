"""Round 3 of the parser (#19): references placed inside "between", pairs and "the middle of the three", loose
ordinals and superlatives, corners, and the asides people add. Each reading names the object a person means, or
is refused where it is unsure; the sentences and scenes here are this file's own."""

from __future__ import annotations

from typing import cast

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.language.query import (
    Between,
    Cell,
    Extreme,
    FromRobot,
    Middle,
    Noun,
    Ordinal,
    Query,
    Superlative,
)
from ogrg_robot.model import regions
from ogrg_robot.model.regions import Region
from ogrg_robot.model.routes import candidate_texts, route
from ogrg_robot.perception import SceneObject


def objs(*items) -> list[SceneObject]:
    """SceneObjects from (name, x, y) triples, instance ids 10, 11, ...; x away from the robot, y to its left."""
    return [SceneObject(10 + i, name, (x, y, 0.03)) for i, (name, x, y) in enumerate(items)]


# --- "between" with a placed reference ----------------------------------------------------------

# An apple in the middle, a sugar box on each side of it; a plum between the apple and each sugar box.
SUGAR = objs(("apple", 0.55, 0.0), ("sugar_box", 0.55, 0.14), ("sugar_box", 0.55, -0.14), ("plum", 0.56, 0.075),
             ("plum", 0.54, -0.075))


@pytest.mark.parametrize("text, expected", [
    ("grab the plum sitting between the apple and the sugar box on the left", 13),
    ("the plum between the sugar box on the right and the apple", 14),
    ("the plum between the apple and the leftmost sugar box", 13),
    ("the plum between the apple and the second sugar box from the left", 14),
])
def test_a_reference_of_between_is_placed_by_its_own_words(text, expected):
    assert language.resolve(text, SUGAR) == expected


def test_an_unplaced_reference_that_names_two_objects_is_still_refused():
    with pytest.raises(OgrgError, match="2 objects match the reference 'the sugar box'"):
        language.resolve("the plum between the apple and the sugar box", SUGAR)


def test_a_reference_placed_by_another_object_is_refused_in_one_line():
    with pytest.raises(OgrgError, match="not by another object") as err:
        language.parse("the plum between the apple and the sugar box below the cup")
    assert "\n" not in str(err.value)


# Three cups: 10 nearest the robot, 11 on the left at the back, 12 on the right at the back; a dice between 10
# and 11, another far from both.
CUPS = objs(("yellow_cup", 0.42, -0.05), ("blue_cup", 0.62, 0.14), ("red_cup", 0.66, -0.10), ("dice", 0.52, 0.045),
            ("dice", 0.55, -0.16))


def test_a_reference_placed_from_the_robot_and_the_one_that_stands_for_the_other_noun():
    text = "the dice between the cup nearest you and the one on the left"
    query = language.parse(text)
    assert query.where == Between(Noun("cup"), Noun("cup"), FromRobot(True), Cell(None, "left"))
    assert language.resolve(text, CUPS) == 13
    assert language.resolve("the dice between the nearest cup and the blue cup", CUPS) == 13


# --- pairs and the middle of three --------------------------------------------------------------

PAIR = objs(("red_cup", 0.45, 0.10), ("blue_cup", 0.65, 0.12), ("lemon", 0.55, 0.11), ("lemon", 0.55, -0.10))


def test_between_the_two_names_both_references_by_one_noun():
    assert language.parse("the lemon between the two cups").where == Between(Noun("cup"), Noun("cup"), pair=True)
    assert language.resolve("the lemon between the two cups", PAIR) == 12


def test_the_two_is_refused_where_the_scene_has_another_number():
    three = [*PAIR, SceneObject(20, "green_cup", (0.45, -0.12, 0.03))]
    with pytest.raises(OgrgError, match="needs two cups; the scene has 3"):
        language.resolve("the lemon between the two cups", three)
    # Placed, the two are the two outermost towards that side.
    assert language.parse("the lemon between the two cups on the left").where == Between(
        Noun("cup"), Noun("cup"), Ordinal("left", 1), Ordinal("left", 2))
    assert language.resolve("the lemon between the two cups on the left", three) == 12


APPLES = objs(("apple", 0.45, 0.10), ("apple", 0.56, 0.01), ("apple", 0.66, -0.10), ("orange", 0.50, -0.12))


@pytest.mark.parametrize("text", ["the apple in the middle of the three", "the apple between the other two",
                                  "pass me the apple that's in the middle of the other two"])
def test_the_middle_of_three_is_the_one_between_the_other_two(text):
    assert language.parse(text).where == Middle()
    assert language.resolve(text, APPLES) == 11


def test_the_middle_of_three_is_refused_where_there_are_four():
    four = [*APPLES, SceneObject(20, "apple", (0.60, 0.15, 0.03))]
    with pytest.raises(OgrgError, match="^no apple in the middle of the three"):
        language.resolve("the apple in the middle of the three", four)


@pytest.mark.parametrize("text", ["pass the two apples", "the apple and the other two", "the other apple"])
def test_a_count_or_other_said_of_the_object_itself_is_still_refused(text):
    with pytest.raises(OgrgError):
        language.parse(text)


# --- ordinals, superlatives and positions said loosely ------------------------------------------


@pytest.mark.parametrize("text, where, ignored", [
    ("of the three apples, grab the one closest to you", FromRobot(True), ("three",)),
    ("of the apples, the leftmost one please", Extreme("left"), ("please",)),
    ("the fourth apple counting from the right", Ordinal("right", 4), ()),
    ("starting from the far side, the second apple", Ordinal("top", 2), ()),
    ("the smaller of the two apples", Superlative("size", False), ("two",)),
])
def test_a_group_said_first_or_a_rank_counted_aloud(text, where, ignored):
    query = language.parse(text)
    assert (query.noun, query.where, query.ignored) == (Noun("apple"), where, ignored)


@pytest.mark.parametrize("text, cell", [
    ("at the front on the right, the cup", Cell("bottom", "right")),
    ("the cup way in the back corner on the right", Cell("top", "right")),
    ("left side, near corner: the cup", Cell("bottom", "left")),
])
def test_a_corner_said_as_a_front_or_back_and_a_side(text, cell):
    assert language.parse(text) == Query(Noun("cup"), cell)


def test_a_plain_size_word_describes_where_it_cannot_pick_and_ranks_where_it_can():
    query = language.parse("on the far right, the little blue block")
    assert (query.where, query.ignored) == (Extreme("right"), ("little",))
    assert language.parse("the little blue block").where == Superlative("size", False)
    with pytest.raises(OgrgError, match="cannot read the position"):  # boxes come in many sizes: "small" picks
        language.parse("the small box on the left")


def test_a_superlative_compares_everything_its_head_names():
    blocks = objs(("red_block", 0.45, 0.1), ("blue_block", 0.55, 0.0), ("wooden_block", 0.65, -0.1))
    assert language.resolve("the largest block", blocks) == 12
    assert "the wooden block" in candidate_texts(language.parse("the largest block"))
    assert language.resolve("the block on the left", blocks) == 10  # without a superlative: plain blocks only


def test_the_longest_object_is_measured_along_its_longest_side():
    scene = objs(("marker", 0.45, 0.1), ("banana", 0.55, -0.1), ("mustard_bottle", 0.65, 0.0))
    assert language.resolve("the longest object", scene) == 11  # the mustard bottle is taller, not longer
    assert route("the longest object").text == "the longest object"  # the network's words, should regions fail


# --- asides and other words --------------------------------------------------------------------


@pytest.mark.parametrize("text, noun, ignored", [
    ("right, the apple", Noun("apple"), ("right",)),
    ("right then, the apple thx", Noun("apple"), ("right", "then", "thx")),
    ("the apple right here", Noun("apple"), ("right", "here")),
    ("the apple, when you have a spare minute", Noun("apple"), ("when", "spare", "minute")),
    ("the tuna tin, if you could", Noun(category="tuna can"), ("if you could",)),
    ("the apple we're after, that's all", Noun("apple"), ("are after", "that is all")),
    ("the coffee mug", Noun("cup"), ()),
    ("the nerf block", Noun("foam brick"), ()),
    ("the scrubber", Noun("sponge"), ()),
    ("the chocolate pudding mix", Noun("pudding box"), ("chocolate",)),
    ("hand me the tool", Noun(group="tool"), ("me",)),
])
def test_asides_and_names_people_use(text, noun, ignored):
    query = language.parse(text)
    assert (query.noun, query.where, query.ignored) == (noun, None, ignored)


@pytest.mark.parametrize("text, where", [
    ("on the right, the apple", Cell(None, "right")),
    ("towards the back, the apple", Extreme("top")),
    ("the apple at the left edge", Cell(None, "left")),
    ("the apple that's further off", FromRobot(False)),
])
def test_a_side_led_or_ended_by_a_word_of_its_own(text, where):
    assert language.parse(text).where == where


@pytest.mark.parametrize("text, word", [
    ("the apple towards the sponge", "towards"),  # towards an object: a relation the language does not know
    ("the edge apple", "edge"),
    ("the apple after the sponge", "after"),
])
def test_those_words_elsewhere_are_still_refused_by_name(text, word):
    with pytest.raises(OgrgError, match=f"^'{word}' is not"):
        language.parse(text)


def test_a_polite_clause_that_names_an_object_is_not_dropped():
    with pytest.raises(OgrgError):
        language.parse("the apple when you see the red cup")


# --- the grounder's spoken step: references picked among their noun's regions --------------------


NO_FRAME = cast(RGBDFrame, None)  # the places below are scored from positions: only a superlative reads the frame


def region(position, pixel, surety=0.9) -> Region:
    mask = np.zeros((8, 8), bool)
    mask[pixel] = True
    return Region(mask, np.zeros((8, 8), np.float32), position, surety)


def test_the_grounder_picks_a_placed_reference_and_another_one_for_the_one():
    near_left, far_left = region((0.42, 0.15), (0, 0)), region((0.62, 0.10), (1, 1))
    where = Between(Noun("cup"), Noun("cup"), FromRobot(True), Cell(None, "left"))
    # The same cups for both references: the second is the other one, though the first lies further left.
    picked = regions.pick_references(where, [[near_left, far_left], [near_left, far_left]], NO_FRAME, 0.0)
    assert picked == [near_left, far_left]


def test_the_grounder_takes_a_pair_only_where_its_noun_lights_two():
    a, b, c = region((0.45, 0.1), (0, 0)), region((0.65, 0.1), (1, 1)), region((0.5, -0.1), (2, 2))
    pair = Between(Noun("cup"), Noun("cup"), pair=True)
    assert regions.pick_references(pair, [[a, b], [a, b]], NO_FRAME, 0.0) == [a, b]
    assert regions.pick_references(pair, [[a, b, c], [a, b, c]], NO_FRAME, 0.0) is None


def test_the_grounder_finds_the_middle_of_three_regions_and_nothing_of_two():
    found = [region((0.45, 0.10), (0, 0)), region((0.56, 0.01), (1, 1)), region((0.66, -0.10), (2, 2))]
    query = Query(Noun("apple"), Middle())
    fits = regions.fit_scores(query, found, [], NO_FRAME, 0.0)
    assert fits is not None and int(np.argmax(fits)) == 1 and sum(f > 0 for f in fits) == 1
    assert regions.fit_scores(query, found[:2], [], NO_FRAME, 0.0) is None
    assert route("the apple in the middle of the three").kind == "spoken"

