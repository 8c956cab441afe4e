"""How people name things beyond the generator's templates: contractions, words that change nothing, other nouns.

The parser reads these on top of its own lexicon. Each table only adds words the generator never
writes, so every generated instruction parses as it did before they existed.
"""

from __future__ import annotations

import re

from ogrg_robot.sim import catalog

CATEGORIES = sorted({o.category for o in catalog.CATALOG})

# "that's" -> "that is", "i'd" -> "i would"; "n't" stays a word ("not") so that "not the red one" is refused.
CONTRACTIONS = (("y'all", "you all"), ("n't", " not"), ("'s", " is"), ("'d", " would"), ("'ll", " will"), ("'m", " am"),
                ("'re", " are"), ("'ve", " have"))
_APOSTROPHES = re.compile(r"[\u2018\u2019`]")


def expand_contractions(text: str) -> str:
    text = _APOSTROPHES.sub("'", text.lower())
    text = re.sub(r"\by'all\b", "you all", text)
    for short, long in CONTRACTIONS[1:]:
        text = re.sub(rf"(?<=[a-z]){re.escape(short)}\b", long, text)
    # "2nd", "3rd": the ordinal's word; any other number stays a token (it counts, so it is refused).
    return re.sub(r"\b(\d+)(?:st|nd|rd|th)\b", lambda m: _ORDINAL_NAMES.get(int(m[1]), m[1]), text)


# A casual spelling of a word the lexicon knows: "ya" / "u" for "you".
CASUAL_SPELLINGS = {"ya": "you", "yah": "you", "u": "you", "yer": "your", "lil": "little", "wanna": "want"}


# Words that do not change which object is meant; the parser drops them and says which it dropped.
IGNORED = ("directly", "just", "exactly", "precisely", "straight", "immediately", "kindly", "kitchen",
           "please", "pls", "plz", "thanks", "me", "very",
           # "the tallest thing here", "that ball over there": in the scene; it picks no object among several.
           "here", "your",
           "thx", "thanx", "ty")
IGNORED_PHRASES = (("thank", "you"),)
# Politeness and asides around the request that name no object: "real quick", "if you can", "that's all",
# "pass it along", "the one i'm after" (after "am" / "are", "after" wants, it does not place).
POLITE_PHRASES: tuple[tuple[str, ...], ...] = (
    ("real", "quick"), ("if", "you", "can"), ("if", "you", "could"), ("if", "possible"), ("that", "is", "all"),
    ("pass", "that", "along"), ("pass", "it", "along"), ("am", "after"), ("are", "after"))
# A clause of politeness that runs to the end or to a comma: "when you get a moment", "whenever you can". Read
# only where it says nothing the lexicon knows as a noun, a colour or a place.
POLITE_CLAUSE_STARTS = (("when", "you"), ("whenever", "you"), ("once", "you"))
# "right" is ignored only as in "right below" (before a relation word); elsewhere it is a side.
EMPHASIS = "right"
# Grammar around the request that the generator's filler lacks.
MORE_FILLER = ("will", "am", "are", "have", "you", "it", "some", "us", "we", "away", "okay", "ok", "hey", "gimme",
               "retrieve", "collect", "reach", "find", "mind", "love", "passing", "grabbing", "handing", "getting",
               "bringing", "fetching", "picking", "giving", "taking",
               # "the third cup counting from the left": how the rank is counted, said before "from"
               "counting", "counted", "starting")
MORE_FILLER_PHRASES = (("can", "i"), ("could", "i"), ("may", "i"), ("be", "so", "kind", "as", "to"), ("you", "all"))
# A word that stands for the object said by what follows: "whichever is tallest", "the largest of the lot",
# "the biggest piece of fruit" (a partitive noun before "of": the noun after it names the object).
PRONOUN_NOUNS = ("whichever", "whatever", "lot", "bunch", "everything", "them", "piece", "bit")
PRONOUN_PHRASES = (("them", "all"),)  # "the shortest of them all": "all" counts nothing here
# "way over on the left", "more to the right": the outermost towards the side said next (like "far left").
OUTERMOST_WORDS = ("way", "more")
# "down at the far end", "down there": "down" before a place or a preposition says nothing of its own.
DOWN_BEFORE = ("at", "on", "in", "by", "near", "there", "here", "over")
# A compound direction: "up and to the left of the marker", "below and right of the block" is the diagonal
# relation ("upper left of"). "up" / "down" here; "above", "below", "behind", ... by their relation's direction.
COMPOUND_ROWS = {"up": "top", "down": "bottom", "above": "top", "below": "bottom"}
COMPOUND_LINKS = ("to", "the")  # may stand between "and" and the side: "up and to the left of"
# The relation said first, then "there is" / "is" and the object: "below the sponge there's a red cup, grab it".
THERE = "there"
IS = "is"
THEN = "then"  # "right then, the plum": an interjection
HERE_THERE = ("here", "there")  # "the apple right there": "right" stresses where, it is no side
# A place said as the workspace's end: "at the far end" is the back, "the near end" the front.
END_PHRASES = {(end, part): side for part in ("end", "side", "corner")
               for end, side in (("far", "back"), ("back", "back"), ("near", "front"), ("front", "front"))
               if (end, part) != ("near", "side")}  # "on the near side": nearest the robot, as round 2 read it
# "towards the back", "at the right edge": words that only lead to, or end, a side said next to them.
TOWARD_WORDS = ("toward", "towards")
EDGE_WORDS = ("edge", "end", "side")
# "further off", "farther off": far away.
OFF = "off"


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
    # Brands people call the objects by (the YCB objects the catalog models).
    "kleenex": "tissue box", "cheezit": "cracker box", "campbell": "soup can", "campbells": "soup can",
    "starkist": "tuna can", "folgers": "coffee can", "domino": "sugar box", "french": "mustard bottle",
    "frenchs": "mustard bottle", "sharpie": "marker", "nerf": "foam brick", "lego": "block", "dove": "soap bar",
    "scrubber": "sponge", "scourer": "sponge", "teacup": "cup", "wood": "wooden block",
}
BRAND_PHRASES: dict[tuple[str, ...], str] = {
    ("maxwell", "house"): "coffee can",
    # What a thing is for, said before another head: a coffee mug is a cup (not the coffee can), a scrub pad the
    # sponge, a pudding mix the pudding box.
    ("coffee", "mug"): "cup", ("coffee", "cup"): "cup", ("tea", "cup"): "cup", ("tea", "mug"): "cup",
    ("scrub", "pad"): "sponge", ("scouring", "pad"): "sponge",
    ("pudding", "mix"): "pudding box", ("jello", "mix"): "gelatin box", ("gelatin", "mix"): "gelatin box",
}
# Another word for a category's last word: "foam block" is the foam brick, "tuna tin" the tuna can.
HEAD_SYNONYMS = {"brick": ("block",), "block": ("brick",), "can": ("tin",)}


def head_synonym_phrases() -> dict[tuple[str, ...], str]:
    """("foam", "block") -> "foam brick": a two-word category said with another word for its last word; and a
    one-word name of it ("nerf" for the foam brick) before its last word or another word for that ("nerf block")."""
    out: dict[tuple[str, ...], str] = {}
    for c in CATEGORIES:
        first, *rest = c.split()
        if len(rest) == 1:
            for other in HEAD_SYNONYMS.get(rest[0], ()):
                if f"{first} {other}" not in CATEGORIES:
                    out[(first, other)] = c
    for name, c in SYNONYMS.items():
        *_, head = c.split()
        if " " in c and name not in (c.split()[0], head):
            for other in (head, *HEAD_SYNONYMS.get(head, ())):
                out.setdefault((name, other), c)
    return out

# A flavour said before a packaged food ("the chocolate pudding", "strawberry jello"): some are also colour names,
# but there they name the contents, and the catalog has one of each food.
FLAVOURS = ("chocolate", "vanilla", "strawberry", "cherry", "raspberry", "tomato", "chicken", "lime")
FLAVOURED = ("pudding box", "gelatin box", "soup can", "cracker box")

# A word for several categories: the last word they share ("box", "can"), and what people call fruit.
_FRUIT = ("apple", "banana", "lemon", "orange", "peach", "pear", "plum")
_TOOLS = ("screwdriver",)
GROUPS: dict[str, frozenset[str]] = {
    "box": frozenset(c for c in CATEGORIES if c.endswith(" box")),
    "can": frozenset(c for c in CATEGORIES if c.endswith(" can")),
    "tin": frozenset(c for c in CATEGORIES if c.endswith(" can")),
    "ball": frozenset(c for c in CATEGORIES if c.endswith("ball")),
    "fruit": frozenset(c for c in CATEGORIES if c in _FRUIT),
    "tool": frozenset(c for c in CATEGORIES if c in _TOOLS),
}
# A superlative compares everything its head names: "the biggest block" of red blocks and a wooden block is the
# wooden one (a category whose last word is the head, as "wooden block" is a block).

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
_ORDINAL_NAMES = {rank: w for w, rank in ORDINALS.items()}
# (measure, most): "biggest" the most volume, "shortest" the least height.
SUPERLATIVES = {"biggest": ("size", True), "largest": ("size", True), "smallest": ("size", False),
                "tiniest": ("size", False), "tallest": ("height", True), "shortest": ("height", False),
                "longest": ("length", True)}
# A plain size word ("the small red block") describes rather than ranks where the noun's catalog objects are all
# of one size and another position picks the object ("on the far left, the small red block").
PLAIN_SIZE_WORDS = ("big", "large", "small", "little", "tiny", "tall", "short")
# Counts said of the references or the candidates: "between the two oranges", "in the middle of the three",
# "of the two cracker boxes, ...". Anywhere else a count still names several objects, and is refused.
COUNTS = {"two": 2, "three": 3}
OTHERS = ("other", "others")  # "the other two": only right after "the", before a count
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


# --- unknown words (#19): which ones could change the target, and so are refused -----------------
# Any other word the parser does not know is read as not changing the target, dropped and listed
# (see parse._classify_unknown for where in the noun phrase a word counts as the object's noun).

# Prepositions and spatial adverbs: a closed class of English, listed whole (the known ones included, so that
# the class does not shrink when a word joins the lexicon). One of these says where the object is. Left out:
# "out" and "about", which people say in "pick out the cup" and "about there".
SPATIAL_WORDS = frozenset((
    "aboard", "above", "across", "adjacent", "after", "against", "ahead", "along", "alongside", "amid",
    "amidst", "among", "amongst", "around", "aside", "astride", "atop", "away", "back", "backward", "backwards",
    "before", "behind", "below", "beneath", "beside", "between", "betwixt", "beyond", "bottom", "by", "central",
    "centrally", "close", "corner", "diagonal", "diagonally", "down", "downward", "downwards", "east", "edge",
    "end", "far", "forward", "forwards", "front", "further", "here", "inner", "inside", "into", "inward", "left",
    "leftward", "middle", "midway", "near", "nearby", "neighbouring", "neighboring", "next", "north", "off",
    "onto", "opposite", "outer", "outside", "outward", "over", "overhead", "past", "rear", "right",
    "rightward", "round", "sideways", "south", "thither", "through", "top", "toward", "towards", "under",
    "underneath", "up", "upon", "upward", "upwards", "west", "within", "hither", "yonder", "halfway", "lateral",
))
# A negation or an exclusion picks "anything but" an object: never dropped.
NEGATIONS = frozenset(("not", "no", "never", "none", "neither", "nor", "except", "excluding", "excepting", "besides",
                       "other", "another", "else", "without", "instead", "rather", "unlike", "apart", "but", "non"))
# Words that count or rank: "both cups", "the last one", "the heaviest box".
COUNT_WORDS = frozenset(("all", "both", "each", "every", "either", "several", "few", "many", "pair", "couple",
                         "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "last", "final",
                         "penultimate", "sixth", "seventh", "eighth", "ninth", "tenth", "most", "least", "more",
                         "less", "best", "worst"))
SUPERLATIVE_SUFFIX = "est"  # "heaviest", "longest": an unknown superlative still ranks the candidates

# British and American spellings of one word ("gelatine" / "gelatin", "centre" / "center"), as suffixes: an
# unknown word whose other spelling is a known word reads as that word.
SPELLINGS = (("ine", "in"), ("re", "er"), ("er", "re"), ("our", "or"), ("or", "our"), ("ise", "ize"),
             ("yse", "yze"), ("ey", "ay"))
# Politeness that holds a negation but negates no object.
POLITE_NEGATIONS: tuple[tuple[str, ...], ...] = (("if", "you", "do", "not", "mind"),)


def spelling(word: str, known: set[str]) -> str | None:
    """The known word that ``word`` is another spelling of ("gelatine" -> "gelatin"), or None."""
    for a, b in SPELLINGS:
        if word.endswith(a) and len(word) > len(a) + 2 and (other := word[: -len(a)] + b) in known:
            return other
    return None


def of_phrases() -> dict[tuple[str, ...], str]:
    """"bar of soap" -> "soap bar": a two-word category said as its last word "of" its first."""
    return {(c.split()[1], "of", c.split()[0]): c for c in CATEGORIES if len(c.split()) == 2}


def colour_names() -> dict[str, tuple[float, float, float]]:
    """Every CSS colour name ("navy", "crimson", "pink") -> its RGB, from matplotlib (a dependency)."""
    from matplotlib import colors

    return {name: colors.to_rgb(value) for name, value in colors.CSS4_COLORS.items()}


def nearest_colour(rgb: tuple[float, float, float], palette: dict[str, tuple[float, float, float]]) -> str:
    """The palette colour a person would call ``rgb``: by hue for a colourful one, by lightness for a grey."""
    from matplotlib import colors

    def hsv(c: tuple[float, float, float]) -> tuple[float, float, float]:
        h, s, v = colors.rgb_to_hsv(c)
        return float(h), float(s), float(v)

    h, s, v = hsv(rgb)
    grey = s < 0.2 or v < 0.2

    def distance(name: str) -> float:
        ph, ps, pv = hsv(palette[name])
        if (ps < 0.2 or pv < 0.2) != grey:
            return float("inf")
        if grey:
            return abs(v - pv)
        dh = min(abs(h - ph), 1 - abs(h - ph))
        return 4 * dh + abs(v - pv)

    return min(palette, key=distance)


def one_edit(word: str, known: str) -> bool:
    """``word`` is ``known`` with one letter dropped, added, changed or two swapped, after the first letter
    (a typo: "mustrad", "benath", "spnge"); a real word rarely differs from another by so little this way."""
    if word == known or word[:1] != known[:1] or min(len(word), len(known)) < 4 or abs(len(word) - len(known)) > 1:
        return False
    i = 0
    while i < min(len(word), len(known)) and word[i] == known[i]:
        i += 1
    if len(word) == len(known):  # one letter changed, or two neighbours swapped
        swapped = word[i:i + 2] == known[i:i + 2][::-1] and word[i + 2:] == known[i + 2:]
        return word[i + 1:] == known[i + 1:] or swapped
    return word[i + 1:] == known[i:] if len(word) > len(known) else word[i:] == known[i + 1:]
