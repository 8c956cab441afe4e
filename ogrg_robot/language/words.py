"""How people name things beyond the generator's templates: contractions, words that change nothing, other nouns.

The parser reads these on top of its own lexicon. Each table only adds words the generator never
writes, so every generated instruction parses as it did before they existed.
"""

from __future__ import annotations

import re

from ogrg_robot.sim import catalog

CATEGORIES = sorted({o.category for o in catalog.CATALOG})

# "that's" -> "that is", "i'd" -> "i would"; "n't" stays a word ("not") so that "not the red one" is refused.
CONTRACTIONS = (("n't", " not"), ("'s", " is"), ("'d", " would"), ("'ll", " will"), ("'m", " am"),
                ("'re", " are"), ("'ve", " have"))
_APOSTROPHES = re.compile(r"[\u2018\u2019`]")


def expand_contractions(text: str) -> str:
    text = _APOSTROPHES.sub("'", text.lower())
    for short, long in CONTRACTIONS:
        text = re.sub(rf"(?<=[a-z]){re.escape(short)}\b", long, text)
    return text


# Words that do not change which object is meant; the parser drops them and says which it dropped.
IGNORED = ("directly", "just", "exactly", "precisely", "straight", "immediately", "kindly", "kitchen",
           "please", "pls", "plz", "thanks", "me", "very")
IGNORED_PHRASES = (("thank", "you"),)
# "right" is ignored only as in "right below" (before a relation word); elsewhere it is a side.
EMPHASIS = "right"
# Grammar around the request that the generator's filler lacks.
MORE_FILLER = ("will", "am", "are", "have", "you", "it", "some", "us", "away", "okay", "ok", "hey", "gimme", "retrieve",
               "collect", "reach", "find", "mind", "love", "passing", "grabbing", "handing", "getting", "bringing",
               "fetching", "picking", "giving", "taking")
MORE_FILLER_PHRASES = (("can", "i"), ("could", "i"), ("may", "i"), ("be", "so", "kind", "as", "to"))


def _partial_nouns() -> dict[str, str]:
    """The first word of a two-word category, when no other category starts with it: "mustard", "tissue"."""
    firsts: dict[str, list[str]] = {}
    for c in CATEGORIES:
        words = c.split()
        if len(words) > 1:
            firsts.setdefault(words[0], []).append(c)
    return {w: cs[0] for w, cs in firsts.items() if len(cs) == 1}


# Another word for one category.
SYNONYMS = _partial_nouns() | {
    "bottle": "mustard bottle", "mug": "cup", "die": "dice", "tissues": "tissue box", "crackers": "cracker box",
    "jello": "gelatin box", "brick": "foam brick", "soap": "soap bar", "pen": "marker",
}

# A word for several categories: the last word they share ("box", "can"), and what people call fruit.
_FRUIT = ("apple", "banana", "lemon", "orange", "peach", "pear", "plum")
GROUPS: dict[str, frozenset[str]] = {
    "box": frozenset(c for c in CATEGORIES if c.endswith(" box")),
    "can": frozenset(c for c in CATEGORIES if c.endswith(" can")),
    "tin": frozenset(c for c in CATEGORIES if c.endswith(" can")),
    "ball": frozenset(c for c in CATEGORIES if c.endswith("ball")),
    "fruit": frozenset(c for c in CATEGORIES if c in _FRUIT),
}

# Robot-centred words: who "me" is when the instruction relates to the speaker at the robot.
ROBOT_WORDS = ("robot", "arm", "gripper")
SPEAKER_WORDS = ("me", "you", "us")  # "closest to me": the person stands at the robot
FRONT_BACK = {"front": "bottom", "back": "top"}  # the workspace side towards / away from the robot
FAR_WORDS = ("far", "farthest", "furthest", "farther", "further")
NEAR_WORDS = ("closer", "nearer")  # of two: "the closer cup", "the cup nearer the sponge"
BY_WORDS = ("by",)  # "the cup by the sponge": next to it
# "on the far left", "the cup furthest right", "all the way on the left": the extreme towards that side.
OUTERMOST_PHRASES = (("all", "the", "way"),)

ORDINALS = {"first": 1, "second": 2, "third": 3, "fourth": 4, "fifth": 5}
# (measure, most): "biggest" the most volume, "shortest" the least height.
SUPERLATIVES = {"biggest": ("size", True), "largest": ("size", True), "smallest": ("size", False),
                "tiniest": ("size", False), "tallest": ("height", True), "shortest": ("height", False)}
# Of a few, "the big box" and "the bigger box" mean the biggest: plain and comparative words read as superlatives.
SIZE_WORDS = {"big": "biggest", "bigger": "biggest", "large": "largest", "larger": "largest", "small": "smallest",
              "smaller": "smallest", "little": "smallest", "tiny": "tiniest", "tall": "tallest", "taller": "tallest",
              "short": "shortest", "shorter": "shortest"}


def singular(word: str, known: set[str]) -> str | None:
    """The known singular of a plural ``word`` ("boxes" -> "box", "cups" -> "cup"), or None."""
    for cut in ("es", "s"):
        if word.endswith(cut) and word[: -len(cut)] in known:
            return word[: -len(cut)]
    return None
