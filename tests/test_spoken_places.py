"""Places, loose superlatives, brands and other ways people talk (#19, round 2): each reading names the object a
person means, or is refused where it is unsure. Also checked here: phrasings-dev3.json, the development set these
rules were tuned on (its figure is a development figure, not a held-out one)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ogrg_robot import evaluate, language
from ogrg_robot.errors import OgrgError
from ogrg_robot.language.query import Extreme, FromRobot, Noun, Ordinal, Superlative
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import scenes

DEV3 = Path(evaluate.__file__).parent / "data" / "phrasings-dev3.json"


def objs(*items) -> list[SceneObject]:
    """SceneObjects from (name, x, y) triples, instance ids 10, 11, ...; x away from the robot, y to its left."""
    return [SceneObject(10 + i, name, (x, y, 0.03)) for i, (name, x, y) in enumerate(items)]


# Three plums: 10 at the back on the left, 11 in the middle, 12 at the front on the right; one tissue box, one cup.
PLUMS = objs(("plum", 0.66, 0.10), ("plum", 0.55, 0.0), ("plum", 0.42, -0.10), ("tissue_box", 0.50, 0.12),
             ("yellow_cup", 0.62, -0.12))


# --- a place said where a reference object would stand --------------------------------------------


@pytest.mark.parametrize("text, side, expected", [
    ("the plum near the front", "bottom", 12),
    ("the plum nearest the back", "top", 10),
    ("the plum that's closest to the front", "bottom", 12),
    ("the plum closest to the left", "left", 10),
    ("the plum furthest from the front", "top", 10),
    ("the plum at the far end", "top", 10),
    ("the plum down at the far end", "top", 10),
    ("the plum at the near end", "bottom", 12),
    ("the plum way over on the left", "left", 10),
    ("the plum way at the back", "top", 10),
    ("the plum that's more to the right", "right", 12),
])
def test_a_place_reads_as_the_outermost_towards_it(text, side, expected):
    assert language.parse(text).where == Extreme(side)
    assert language.resolve(text, PLUMS) == expected


def test_here_and_there_pick_nothing_and_are_listed():
    query = language.parse("the tallest thing here")
    assert query.where == Superlative("height", True) and query.ignored == ("here",)
    assert language.resolve("the tallest thing here", PLUMS) == 14  # the cup
    with pytest.raises(OgrgError, match="3 objects match"):  # "here" says nothing about which plum
        language.resolve("the plum over here", PLUMS)


def test_way_and_more_without_a_side_do_not_invent_one():
    with pytest.raises(OgrgError, match="'more' is not"):
        language.parse("the plum more than that")


# --- loose superlatives and vague nouns ------------------------------------------------------------


@pytest.mark.parametrize("text, expected", [
    ("whichever one's the tallest, grab that", 14),
    ("whichever is tallest", 14),
    ("whatever's biggest", 13),
    ("the largest of the lot", 13),
    ("the biggest thing there", 13),
])
def test_a_superlative_said_loosely_ranks_every_object(text, expected):
    assert language.resolve(text, PLUMS) == expected


def test_a_loose_superlative_that_ties_is_refused():
    with pytest.raises(OgrgError, match="3 objects tie"):  # the three plums are the catalog's same size
        language.resolve("the shortest of them all", PLUMS)


def test_a_partitive_noun_names_what_follows_it():
    scene = objs(("pear", 0.6, 0.0), ("banana", 0.5, 0.1), ("tissue_box", 0.45, -0.1))
    assert language.parse("the biggest piece of fruit") == language.parse("the biggest fruit")
    assert language.resolve("the biggest piece of fruit", scene) == 10
    assert language.resolve("a bit of fruit", objs(("pear", 0.6, 0.0), ("tissue_box", 0.45, -0.1))) == 10


# --- brands and everyday names ----------------------------------------------------------------------


@pytest.mark.parametrize("text, category", [
    ("grab the kleenex", "tissue box"), ("the Cheez-It box", "cracker box"), ("pass the Maxwell House can", "coffee can"),
    ("the StarKist tin", "tuna can"), ("can I have the Campbell's soup", "soup can"), ("the sharpie", "marker"),
    ("I'll have the French's mustard", "mustard bottle"), ("the Nerf brick", "foam brick"),
    ("the Domino sugar", "sugar box"), ("the foam block", "foam brick"), ("the wooden brick", "wooden block"),
    ("the chocolate pudding", "pudding box"), ("strawberry jello", "gelatin box"),
])
def test_brands_synonyms_and_flavours_name_the_catalog_object(text, category):
    assert language.parse(text).noun.category == category


def test_a_colour_name_that_is_not_a_flavour_of_the_food_is_still_refused():
    for text in ("the chocolate cup", "the crimson pudding box", "the lime sponge"):
        with pytest.raises(OgrgError, match="is a colour that the instruction language does not know"):
            language.parse(text)


def test_the_block_is_the_wooden_block_only_where_no_other_block_is():
    wooden = objs(("wooden_block", 0.6, 0.0), ("pudding_box", 0.45, 0.1))
    assert language.resolve("the block", wooden) == 10
    assert language.resolve("the mustard bottle below the block",
                            objs(("wooden_block", 0.6, 0.0), ("mustard_bottle", 0.45, 0.0))) == 11
    both = objs(("wooden_block", 0.6, 0.0), ("red_block", 0.45, 0.1))
    assert language.resolve("the block", both) == 11  # "block" is the catalog's own category: the red one


# --- ordinals said other ways, numbers, casual spellings -------------------------------------------


@pytest.mark.parametrize("text, where, expected", [
    ("the plum that's second closest to you", Ordinal("bottom", 2), 11),
    ("the second-closest plum", Ordinal("bottom", 2), 11),
    ("the second furthest plum", Ordinal("top", 2), 11),
    ("the 2nd plum from the left", Ordinal("left", 2), 11),
    ("the plum that's 3rd from the back", Ordinal("top", 3), 12),
])
def test_ordinals_said_other_ways(text, where, expected):
    assert language.parse(text).where == where
    assert language.resolve(text, PLUMS) == expected


def test_a_number_is_refused_never_dropped():
    for text in ("the 7th plum from the left", "the 2 plums", "plum number 3"):
        with pytest.raises(OgrgError, match="not a colour, shape"):
            language.parse(text)


def test_casual_spellings_and_contractions():
    assert language.parse("the tissue box, y'all") == language.parse("the tissue box")
    assert language.parse("the peach, if ya don't mind") == language.parse("the peach")
    assert language.parse("could'ja grab the plum further back").where == Extreme("top")
    assert language.parse("u want the plum closest to ya?").where == FromRobot(nearest=True)
    assert language.parse("the lil green cube").noun == Noun(colour="green", shape="cube")


# --- "the X on the left" where no X stands in the left column ----------------------------------------


def test_a_bare_side_falls_back_to_the_outermost_of_several_when_it_is_clear():
    cups = objs(("red_cup", 0.5, 0.12), ("red_cup", 0.5, 0.0))  # left column and centre column: none on the right
    assert language.resolve("the mug on the right", cups) == 11
    assert language.resolve("the red cup on the left", cups) == 10  # in the left column: the cell reading
    close = objs(("red_cup", 0.5, 0.02), ("red_cup", 0.6, 0.0))  # 2 cm apart across: not clearly the rightmost
    with pytest.raises(OgrgError, match="no cup in the right column"):
        language.resolve("the cup on the right", close)
    with pytest.raises(OgrgError, match="no cup in the right column"):  # one cup, on the left: not "on the right"
        language.resolve("the cup on the right", objs(("red_cup", 0.5, 0.12)))


# --- the development set --------------------------------------------------------------------------


def test_dev3_is_a_set_of_clear_targets_written_as_people_talk():
    data = json.loads(DEV3.read_text())
    assert "tuned on" in data["about"]
    assert all(s["made_by"]["seed"] == [3131, i] for i, s in enumerate(data["scenes"]))
    cases = evaluate.phrasing_cases(DEV3)  # every target resolved, clearly, by ogrg_robot.reference
    assert len(cases) >= 150 and len({c.scene for c in cases}) >= 35
    families = {c.family for c in cases}
    assert {"superlative", "generic", "place", "brand", "ordinal", "contraction", "casual"} <= families
    assert len({(c.scene, c.text) for c in cases}) == len(cases)


def test_dev3_parses_to_its_intended_objects_and_never_silently_to_another():
    cases = evaluate.phrasing_cases(DEV3)
    right, wrong = 0, []
    for case in cases:
        objects = scenes.spec_objects(case.spec)
        try:
            got = language.resolve(case.text, objects)
        except OgrgError:
            continue  # refused: counted as missed
        right += got == objects[case.target].instance_id
        if got != objects[case.target].instance_id:
            wrong.append(case.text)
    assert right / len(cases) >= 0.95, f"{right}/{len(cases)}"
    assert not wrong


# --- the relation said first, then "there is" / "is" and the object (#19, round 3) ---------------------------

# A tennis ball, a banana and a sponge, each with two of the same object on opposite sides of it.
FRONTED = objs(("tennis_ball", 0.55, 0.0), ("soup_can", 0.55, -0.12), ("soup_can", 0.55, 0.12),
               ("banana", 0.40, 0.0), ("soap_bar", 0.40, 0.12), ("soap_bar", 0.40, -0.12),
               ("sponge", 0.70, 0.20), ("red_cup", 0.60, 0.20), ("red_cup", 0.80, 0.20))


@pytest.mark.parametrize("text, plain, expected", [
    ("to the right of the tennis ball there's a soup can, pass me that", "the soup can right of the tennis ball", 11),
    ("left of the tennis ball is a soup can", "the soup can left of the tennis ball", 12),
    ("left of the banana is a bar of soap; that one please", "the soap bar left of the banana", 14),
    ("right of the banana there is the soap, get that one", "the soap bar right of the banana", 15),
    ("below the sponge there is a red cup - grab it", "the red cup below the sponge", 17),
    ("behind the sponge there's a cup, that's the one i want", "the cup behind the sponge", 18),
])
def test_a_relation_said_first_then_there_is_names_the_object_after_is(text, plain, expected):
    query = language.parse(text)
    assert (query.noun, query.where) == (language.parse(plain).noun, language.parse(plain).where)
    assert language.resolve(text, FRONTED) == expected


def test_there_is_after_a_fronted_relation_to_the_robot_or_between_two_objects():
    assert language.parse("closest to me there's a soup can").where == FromRobot(nearest=True)
    assert language.resolve("closest to me there's a soup can", objs(("soup_can", 0.7, 0.0),
                                                                     ("soup_can", 0.4, 0.0))) == 11
    between = objs(("sponge", 0.5, 0.15), ("apple", 0.5, -0.15), ("plum", 0.5, 0.0), ("plum", 0.7, 0.0))
    assert language.resolve("between the sponge and the apple there's a plum", between) == 12


def test_a_clause_about_the_reference_is_not_the_object():
    # "that is red" says which box; the second "is" introduces the cup.
    query = language.parse("to the left of the box that is red is the cup")
    assert query.noun == Noun(category="cup") and query.where.reference == Noun(colour="red", group="box")
    # After a comma the comma reading stands: the object is the red cup.
    assert language.parse("to the left of the box, the cup is red").noun == Noun(category="cup", colour="red")


@pytest.mark.parametrize("text, message", [
    ("below the sponge there's a red cup and a soup can", "more than one object"),
    ("left of the banana is a giraffe", "no object in the catalog matches 'giraffe'"),
    ("below the sponge there's not the cup", "a negation does not say"),
    ("below the sponge there's a red cup, next to the banana", "more than one reference"),
    ("left of the banana is the soap bar on the right", "both a workspace position and a reference object"),
])
def test_a_fronted_relation_that_says_more_than_one_object_is_refused(text, message):
    with pytest.raises(OgrgError, match=message):
        language.parse(text)


# --- a compound direction: "up and to the left of" is the diagonal (#19, round 3) -------------------------

# A marker with a block in each of its eight directions, 10 cm out (diagonals 10 cm each way).
AROUND = objs(("marker", 0.55, 0.0), ("red_block", 0.65, 0.10), ("red_block", 0.65, -0.10),
              ("red_block", 0.45, 0.10), ("red_block", 0.45, -0.10), ("red_block", 0.65, 0.0),
              ("red_block", 0.45, 0.0), ("red_block", 0.55, 0.10), ("red_block", 0.55, -0.10))


@pytest.mark.parametrize("text, direction, expected", [
    ("the block up and to the left of the marker", "upper_left", 11),
    ("grab the block that's up and left of the marker", "upper_left", 11),
    ("the block above and to the right of the marker", "upper_right", 12),
    ("the block down and to the left of the marker", "lower_left", 13),
    ("the block below and to the right of the marker", "lower_right", 14),
    ("the block behind and to the right of the marker", "upper_right", 12),
    ("down and to the right of the marker, the block", "lower_right", 14),
    ("up and to the left of the marker there's a block, pass me that", "upper_left", 11),
])
def test_a_compound_direction_reads_as_the_diagonal_relation(text, direction, expected):
    query = language.parse(text)
    assert query.where.direction == direction and query.noun == Noun(category="block")
    assert language.resolve(text, AROUND) == expected


def test_a_compound_direction_reads_as_the_lexicons_own_diagonal():
    assert language.parse("the cup down and to the right of the blue block") == \
        language.parse("the cup lower right of the blue block")
    assert language.parse("the cup up and left of the marker") == language.parse("the cup upper left of the marker")


@pytest.mark.parametrize("text", [
    "the block up and to the left",  # no reference: not read as a workspace corner
    "the block up and to the upper left of the marker",  # two rows
    "the block below and the cup to the left of the marker",  # two objects
])
def test_a_compound_direction_that_is_not_one_relation_is_refused(text):
    with pytest.raises(OgrgError):
        language.parse(text)
