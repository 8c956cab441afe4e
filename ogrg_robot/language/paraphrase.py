"""Paraphrases of a generated instruction, as people would say it (opt-in: ``describe(..., paraphrase=True)``).

A paraphrase is rendered from what the plain instruction means (its parsed ``Query``): other verbs and politeness,
the position or relation said first, other nouns for the category ("mug", "box of tissues", "the mustard"), and
the spoken relation words ("in front of", "behind", "by"). Each one reads back as the same query, which
``describe`` checks, so a paraphrase names exactly the plain instruction's target.

Only words the parser knows are written (``parse``, ``words``), and ``describe``'s default output never changes:
a paraphrase is drawn after the plain text, from the same generator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ogrg_robot.language.query import REL_WORDS, Cell, Extreme, Noun, Query, Relation
from ogrg_robot.sim import catalog

# Other words for a category (each parses back to it); the category itself stays the likeliest.
CATEGORY_WORDS: dict[str, tuple[str, ...]] = {
    "cup": ("cup", "mug"),
    "dice": ("dice", "die"),
    "tissue box": ("tissue box", "box of tissues", "tissues"),
    "cracker box": ("cracker box", "box of crackers", "crackers"),
    "gelatin box": ("gelatin box", "jello", "jello box"),
    "mustard bottle": ("mustard bottle", "mustard", "bottle"),
    "foam brick": ("foam brick", "brick"),
    "soap bar": ("soap bar", "soap"),
    "marker": ("marker", "pen"),
    "tuna can": ("tuna can", "can of tuna", "tuna tin"),
    "soup can": ("soup can", "soup tin", "soup"),
    "coffee can": ("coffee can", "coffee tin", "coffee"),
    "sugar box": ("sugar box", "sugar"),
    "pudding box": ("pudding box", "pudding"),
}
SHAPE_WORDS = {"cylinder": ("cylinder", "cylindrical"), "sphere": ("sphere", "spherical"),
               "elongated": ("elongated", "long")}
COLOUR_WORDS = {"gray": ("gray", "grey")}
THING_WORDS = ("object", "thing", "item")
CATEGORY_NAMES = {o.category for o in catalog.CATALOG}

# Around a phrase that starts with its noun: verbs and politeness.
REQUESTS = (
    "{}", "could you pass me {}, please", "would you mind passing me {}", "can i have {}, thanks", "i'd like {}",
    "{}, please", "please grab {} for me", "hey, can you get me {}", "be so kind as to hand me {}", "i need {}",
    "gimme {}", "could i get {}", "may i have {} please", "would you fetch {} for me", "i'll take {}",
    "can you pick up {}", "bring {} over, thanks",
)
# After a phrase that says where first ("on the far left, the cup"): a request word would come before the place.
CLOSINGS = ("{}", "{}, please", "{}, thanks", "{} please", "{}, thank you")

# Spoken relation words beyond the generator's (REL_WORDS), each read as the same direction.
SPOKEN_REL = {"above": ("behind",), "below": ("in front of", "underneath"), "nearest": ("beside", "by", "near")}
# Said before a one-word relation only ("right below"); "just" and the others go anywhere.
EMPHASIS = ("directly", "just", "right", "exactly", "immediately")

EXTREME_PLACES = {
    "left": ("on the far left", "furthest to the left", "all the way on the left", "farthest left"),
    "right": ("on the far right", "furthest to the right", "all the way on the right", "farthest right"),
    "top": ("at the back", "furthest back", "all the way at the back", "at the back of the table"),
    "bottom": ("at the front", "furthest to the front", "all the way at the front", "at the front of the table"),
}
EXTREME_ADJECTIVES = {"left": ("leftmost", "left most"), "right": ("rightmost", "right most"),
                      "top": ("back", "topmost", "uppermost"), "bottom": ("front", "bottommost", "lowermost")}


def _pick(rng: np.random.Generator, options: Sequence[str]) -> str:
    return options[int(rng.integers(len(options)))]


def _category(category: str, rng: np.random.Generator) -> str:
    return _pick(rng, CATEGORY_WORDS.get(category, (category,)))


def noun_words(noun: Noun, rng: np.random.Generator, colour: bool = True) -> str:
    """The noun's words, head last ("the orange" is the fruit only as the last word); ``colour`` False leaves it
    out (for a phrase that says it after the noun)."""
    words = []
    if colour and noun.colour is not None:
        words.append(_pick(rng, COLOUR_WORDS.get(noun.colour, (noun.colour,))))
    if noun.shape is not None:
        words.append(_pick(rng, SHAPE_WORDS.get(noun.shape, (noun.shape,))))
    words.append(_category(noun.category, rng) if noun.category is not None else _pick(rng, THING_WORDS))
    return " ".join(words)


def _colour_after(noun: Noun) -> bool:
    """The colour can be said after the noun ("the cup, the red one"): not "orange", read as the fruit there."""
    return noun.colour is not None and noun.colour not in CATEGORY_NAMES and noun.category not in catalog.COLOURS


def _place(where: Cell | Extreme, rng: np.random.Generator) -> str:
    """Where, as a phrase after the noun: "in the top left corner", "on the far left"."""
    if isinstance(where, Extreme):
        return _pick(rng, EXTREME_PLACES[where.side])
    row = {"top": ("top", "upper"), "bottom": ("bottom", "lower"), "middle": ("middle",)}
    if where.col is None:
        assert where.row is not None, "a cell names a row, a column or both"
        forms = [f"in the {_pick(rng, row[where.row])} row", f"in the {where.row} row of the table"]
        if where.row != "middle":
            forms += [f"at the {where.row} of the table", f"in the {where.row} part of the table"]
        return _pick(rng, forms)
    if where.row is None:
        cols: tuple[str, ...] = ("center", "centre", "middle") if where.col == "center" else (where.col,)
        forms = [f"in the {_pick(rng, cols)} column"]
        if where.col != "center":
            forms += [f"on the {where.col}", f"on the {where.col} side", f"on the {where.col} side of the table"]
        return _pick(rng, forms)
    if (where.row, where.col) == ("middle", "center"):
        return _pick(rng, ("in the centre", "in the middle of the table", "in the center of the table"))
    col = ("center", "centre") if where.col == "center" else (where.col,)
    pos = f"{_pick(rng, row[where.row])} {_pick(rng, col)}"
    forms = [f"in the {pos}", f"at the {pos} of the table", f"over in the {pos}", f"in the {pos} part"]
    if where.row != "middle" and where.col != "center":
        forms.append(f"in the {pos} corner")
    return _pick(rng, forms)


def _relation(rel: Relation, rng: np.random.Generator) -> str:
    """A relation's words before the reference ("just to the left of", "right below", "behind")."""
    word = _pick(rng, REL_WORDS[rel.direction] + SPOKEN_REL.get(rel.direction, ()))
    if rng.random() < 0.3 and word not in ("nearest to", "closest to", "near"):  # "just nearest to": no one says it
        one_word = " " not in word or word in ("next to", "in front of")  # "right" only before these
        word = f"{_pick(rng, EMPHASIS if one_word else EMPHASIS[:2])} {word}"
    return word


Template = Callable[[Query, np.random.Generator], str]


def _n(q: Query, rng: np.random.Generator) -> str:
    return noun_words(q.noun, rng)


def _attr(form: str) -> Template:
    def render(q: Query, rng: np.random.Generator) -> str:
        if "{colour}" in form and not _colour_after(q.noun):
            return f"the {_n(q, rng)}"
        colour = q.noun.colour or ""
        return form.format(n=_n(q, rng), bare=noun_words(q.noun, rng, colour=False), colour=colour)
    return render


def _abs(form: str) -> Template:
    def render(q: Query, rng: np.random.Generator) -> str:
        assert isinstance(q.where, (Cell, Extreme))
        adj = ""
        if isinstance(q.where, Extreme):
            adj = _pick(rng, EXTREME_ADJECTIVES[q.where.side])
        elif "{adj}" in form:  # a cell said as an adjective is the generator's own form: say it after instead
            return f"the {_n(q, rng)} {_place(q.where, rng)}"
        return form.format(n=_n(q, rng), p=_place(q.where, rng), adj=adj)
    return render


def _rel(form: str) -> Template:
    def render(q: Query, rng: np.random.Generator) -> str:
        assert isinstance(q.where, Relation)
        if "{n}, the one" in form and q.noun.category in catalog.COLOURS:  # "the orange, the one": read as a colour
            return _rel("the {n} {r} the {ref}")(q, rng)
        return form.format(n=_n(q, rng), r=_relation(q.where, rng), ref=noun_words(q.where.reference, rng))
    return render


# A template gives the phrase; a leading "^" marks one that says where first (CLOSINGS, not REQUESTS).
TEMPLATES: dict[str, tuple[Template, ...]] = {
    "attr_cls": tuple(_attr(f) for f in (
        "the {n}", "that {n}", "this {n}", "the {n} over there", "the {n} on the table", "the {n} sitting there",
        "the {bare}, the {colour} one", "the {bare} that's {colour}", "the {bare} in {colour}", "a {n}",
        "the {n} lying on the table")),
    "attr_base": tuple(_attr(f) for f in (
        "the {n}", "that {n}", "this {n}", "the {n} over there", "the {n} on the table", "a {n}",
        "the {bare} that's {colour}", "the {bare}, the {colour} one", "the {bare} in {colour}",
        "the {n} sitting there", "the {n} lying on the table")),
    "abs": tuple(_abs(f) for f in (
        "the {n} {p}", "^{p}, the {n}", "the {n} that's {p}", "the {n} sitting {p}", "the {n} located {p}",
        "that {n} {p}", "the {n} lying {p}", "the {n} placed {p}", "^{p}, that {n}",
        "the one {p}, the {n}", "the {adj} {n}")),
    "rel": tuple(_rel(f) for f in (
        "the {n} {r} the {ref}", "^{r} the {ref}, the {n}", "the {n} that's {r} the {ref}",
        "the {n} sitting {r} the {ref}", "the {n}, the one {r} the {ref}", "the {n} placed {r} the {ref}",
        "that {n} {r} the {ref}", "the {n} {r} that {ref}", "the {n} lying {r} the {ref}",
        "the {n} located {r} the {ref} on the table", "^{r} the {ref}, that {n}")),
}
FRONTED = "^"  # marks a template that says where first


def render(template: Template, query: Query, rng: np.random.Generator) -> str:
    """One template's phrase for ``query``, inside a request (or, said where first, a closing)."""
    phrase = template(query, rng)
    if phrase.startswith(FRONTED):
        return _pick(rng, CLOSINGS).format(phrase.removeprefix(FRONTED))
    return _pick(rng, REQUESTS).format(phrase)


def rephrase(query: Query, kind: str, rng: np.random.Generator) -> str:
    """A paraphrase of a generated instruction of ``kind`` that means ``query``."""
    return render(_pick_template(TEMPLATES[kind], rng), query, rng)


def _pick_template(templates: Sequence[Template], rng: np.random.Generator) -> Template:
    return templates[int(rng.integers(len(templates)))]
