"""Unknown words (#19): only a word that would change the target is refused, by name, with the closest known word;
any other word the parser does not know is dropped and listed in the trial summary.

Refused: an object noun in the noun's place, a colour name, a relation or spatial word, a negation (and words
that count or rank). Also checked here: phrasings-dev2.json, the development set the policy was tuned on."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ogrg_robot import evaluate, language
from ogrg_robot.cli.trial import ignored_words
from ogrg_robot.errors import OgrgError
from ogrg_robot.sim import scenes

DEMO = scenes.spec_objects(scenes.demo_scene())  # three mustard bottles and a sponge
BELOW = language.resolve("the mustard bottle below the sponge", DEMO)
DEV2 = Path(evaluate.__file__).parent / "data" / "phrasings-dev2.json"


# --- harmless words: dropped, and said to be dropped ---------------------------------------------


@pytest.mark.parametrize("text, ignored", [
    ("um, could you quickly pass me the shiny mustard bottle below the sponge?", ("um", "quickly", "me", "shiny")),
    ("uh, so the mustard bottle below the sponge, mate", ("uh", "so", "mate")),
    ("Gently grab the plastic mustard bottle that's below the squishy sponge!", ("gently", "plastic", "squishy")),
    ("the mustard bottle standing below the sponge... carefully", ("standing", "carefully")),
    ("snag the mustard bottle below the sponge, cheers", ("snag", "cheers")),
])
def test_words_that_change_nothing_are_dropped_and_listed(text, ignored):
    assert language.resolve(text, DEMO) == BELOW
    query = language.parse(text)
    assert query == language.parse("the mustard bottle below the sponge")
    assert query.ignored == ignored
    assert ignored_words(text) == ignored  # what `ogrg trial` prints


def test_spellings_hyphens_and_pauses_read_as_the_known_words():
    for text, canonical in [("the gelatine box", "the gelatin box"), ("the Jell-O box", "the gelatin box"),
                            ("the bar of soap", "the soap bar"), ("the right-most cup", "the rightmost cup"),
                            ("the cup right at the back", "the topmost cup"),
                            ("the red cup, if you don't mind", "the red cup")]:
        assert language.parse(text).text() == canonical, text


def test_the_trial_summary_lists_the_dropped_unknown_words(tmp_path):
    ogrg = str(Path(sys.executable).parent / "ogrg")
    proc = subprocess.run([ogrg, "trial", "--grounder", "oracle", "--dry-run", "-i",
                           "um, pass the shiny mustard bottle right below the sponge, gently"],
                          check=False, capture_output=True, text=True,
                          env={**os.environ, "OGRG_DATA_DIR": str(tmp_path)}, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ignored words (they do not change the object): um, shiny, right, gently" in proc.stdout
    assert "right object" in proc.stdout


# --- words that would change the target: refused by name, with the closest known word --------------


@pytest.mark.parametrize("text, message", [
    # An object noun: the noun's place holds a word the catalog lacks.
    ("pass the giraffe", r"^no object in the catalog matches 'giraffe'; known categories: apple, .*mustard bottle"),
    ("um, the giraffe please", r"^no object in the catalog matches 'giraffe';"),
    ("the mustard bottle below the giraffe", r"no object in the catalog matches 'giraffe'.*\(in the reference object\)$"),
    ("pass the mustrad bottle", r"^'mustrad' is not .*; did you mean 'mustard bottle'\?$"),
    ("grab the spunge", r"^no object in the catalog matches 'spunge'; did you mean 'sponge'\?"),
    # Just before a head that names no one category, a word picks the category: "water bottle", "cereal box".
    ("the water bottle", r"^'water' is not a colour, shape, category, position or relation"),
    ("the cereal box", r"^'cereal' is not"),
    ("the metal one", r"^no object in the catalog matches 'metal'"),
    # Just after the head, or after a new "the", a word may be the real noun: "the apple juice".
    ("the mustard bottle juice", r"^'juice' is not"),
    ("the sponge, the giraffe", r"^'giraffe' is not"),
    # A colour name (CSS's list): the nearest catalog colour.
    ("the crimson mustard bottle", r"^'crimson' is a colour that the instruction language does not know; "
                                   r"did you mean 'red'\? \(colours: red, green"),
    ("the navy one", r"^'navy' is a colour .*did you mean 'blue'\?"),
    ("the mustard bottle below the lime sponge", r"^'lime' is a colour .*did you mean 'green'\?.*reference object"),
    # A relation or spatial word.
    ("the mustard bottle across from the sponge", r"^'across' is not .*; say above, below, left of, right of"),
    ("the mustard bottle besides the sponge", r"^'besides' is not .*; did you mean 'beside'\?$"),
    ("the mustard bottle nearby the sponge", r"^'nearby' is not .*; did you mean 'near'\?$"),
    ("the mustard bottle beyond the sponge", r"^'beyond' is not"),
    # A negation or an exclusion.
    ("the mustard bottle that's not below the sponge", r"^'not' is not a colour, shape, category, position"),
    ("any mustard bottle except the one below the sponge", r"^'except' is not .*a negation does not say which"),
    ("the mustard bottle but not the one below the sponge", r"^'but not' is not .*a negation"),
    ("a mustard bottle other than the one below the sponge", r"^'other' is not .*a negation"),
    # Counting or ranking.
    ("the heaviest mustard bottle", r"^'heaviest' is not .*'the biggest box'"),
    ("both mustard bottles", r"^'both' is not"),
])
def test_a_word_that_would_change_the_target_is_refused_by_name(text, message):
    with pytest.raises(OgrgError, match=message) as err:
        language.resolve(text, DEMO)
    assert "\n" not in str(err.value)


def test_no_silent_wrong_object_when_a_word_could_name_another_category():
    # One sponge and one mustard bottle: dropping "water", "plastic" or "holder" would pick one of them unasked.
    objects = [o for o in DEMO if o.name == "sponge"] + [DEMO[0]]
    for text in ("the water bottle", "the plastic cube", "the dish one", "the sponge holder", "the sponge, the bucket"):
        with pytest.raises(OgrgError):
            language.resolve(text, objects)
    assert language.resolve("the squeezy yellow bottle", objects) == DEMO[0].instance_id  # "squeezy": before a colour


# --- the development set --------------------------------------------------------------------------


def test_dev2_is_a_set_of_clear_targets_written_as_people_talk():
    data = json.loads(DEV2.read_text())
    assert "tuned on" in data["about"]
    assert all(s["made_by"]["seed"] == [2727, i] for i, s in enumerate(data["scenes"]))
    cases = evaluate.phrasing_cases(DEV2)  # every target resolved, clearly, by ogrg_robot.reference
    assert len(cases) >= 150 and len({c.scene for c in cases}) >= 35
    texts = [c.text for c in cases]
    assert any(t[0].isupper() for t in texts) and any("?" in t for t in texts) and any("!" in t for t in texts)
    assert len({(c.scene, c.text) for c in cases}) == len(cases)


def test_dev2_parses_to_its_intended_objects():
    cases = evaluate.phrasing_cases(DEV2)
    right = 0
    for case in cases:
        objects = scenes.spec_objects(case.spec)
        try:
            right += language.resolve(case.text, objects) == objects[case.target].instance_id
        except OgrgError:
            pass  # refused: counted as missed
    assert right / len(cases) >= 0.95, f"{right}/{len(cases)}"
