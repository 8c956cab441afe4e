"""Which way the OGRG grounder takes for an instruction, and what it asks the network: pure functions of the text.

    "text"      the network grounds one text: the instruction itself when the generator could have written it
                (every instruction the network learned from), else its canonical wording (``Query.text()``:
                "i'd like the mug that's on the far left" -> "the leftmost cup")
    "relation"  a Rel instruction: the network grounds the reference and the target's noun, the relation is
                applied to their positions (as before spoken language existed)
    "spoken"    what only people say (closest to me, the second from the left, the tallest, between A and B):
                the network grounds the noun, its regions are scored by the language's own predicates
    "noun"      a noun the network never saw ("the fruit", "the can", "the green one") with a workspace position
                or none: the network grounds each category the noun stands for, the regions are pooled and the
                position (or the surest region) picks one

Every route but "text" falls back on the text route when it finds nothing to score; the text route, where the
network lights nothing for an instruction with a workspace position ("the leftmost cup", "the cup in the upper
right"), falls back on the noun's regions picked by that position, given two or more. With
``relations == "network"`` (the paper's) every instruction takes the text route with its raw text. The generator's
instructions (``language.generate``) keep exactly the route and the texts they had, the fallback coming only after
those: tests/test_spoken_grounding.py samples it over seeded scenes.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass

from ogrg_robot.errors import OgrgError
from ogrg_robot.language import spatial
from ogrg_robot.language.generate import CELL_WORDS_COL, CELL_WORDS_ROW, EXTREME_FORMS, SHORT_VERBS, VERBS
from ogrg_robot.language.parse import parse
from ogrg_robot.language.query import (
    REL_WORDS,
    Between,
    Cell,
    Extreme,
    FromRobot,
    Middle,
    Noun,
    Ordinal,
    Query,
    Relation,
    Superlative,
)
from ogrg_robot.sim import catalog

ROUTES = ("text", "relation", "spoken", "noun")

CATEGORIES = sorted({o.category for o in catalog.CATALOG}, key=lambda c: -len(c))  # longest first: "soup can"
# The words of the generator's phrases outside its tables (generate._cell_phrase, _rel_phrase, _noun_words).
PHRASE_WORDS = ("the", "at", "of", "workspace", "in", "row", "column", "on", "side", "that", "is", "to", "located",
                "corner", "center", "middle", "object", "thing")


def _generator_words() -> frozenset[str]:
    """Every word the generator writes, but the words of a category said alone ("bottle", "box", "ball")."""
    said: set[str] = set(PHRASE_WORDS) | set(catalog.COLOURS) | {o.shape for o in catalog.CATALOG}
    for template in (*VERBS, *SHORT_VERBS):
        said |= set(template.replace("{}", " ").split())
    for table in (REL_WORDS, CELL_WORDS_ROW, CELL_WORDS_COL, EXTREME_FORMS):
        for forms in table.values():
            said |= {w for form in forms for w in form.split()}
    return frozenset(said)


GENERATOR_WORDS = _generator_words()
_CATEGORY_PHRASES = re.compile(r"\b(" + "|".join(re.escape(c) for c in CATEGORIES) + r")\b")


def generator_like(text: str) -> bool:
    """Whether ``text`` could be the generator's: lower-case words only, each a word it writes, every category
    said in full. A superset of what it writes (the tests check that), so people's words ("mug", "that's",
    "far", "just") send an instruction to its canonical wording."""
    if not re.fullmatch(r"[a-z ]+", text):
        return False  # capitals, apostrophes, commas: the generator writes none
    return set(_CATEGORY_PHRASES.sub(" ", text).split()) <= GENERATOR_WORDS


@dataclass(frozen=True)
class Route:
    """How one instruction is grounded (see the module docstring)."""

    kind: str  # ROUTES
    text: str  # what the network grounds on the text route, and when another route finds nothing
    query: Query | None = None  # the parsed instruction; None on the paper's route or when it does not parse


def _catalog_colours(category: str) -> set[str]:
    return {o.colour for o in catalog.CATALOG if o.category == category}


def noun_texts(noun: Noun) -> tuple[str, ...]:
    """What the network is asked for a noun's objects: its canonical wording ("the red cup", "the sponge", as the
    relation step always asked), or for a word it never saw (a group, a colour alone, nothing: "the fruit",
    "the green one", "the tallest one") each category of the catalog the noun stands for, with the colour where
    that category comes in several ("the green cup", "the pear")."""
    if noun.category is not None or (noun.shape is not None and noun.group is None):
        return (f"the {noun.text()}",)
    texts: list[str] = []
    for obj in catalog.CATALOG:
        if noun.matches(obj.name):
            words = [obj.category]
            if noun.colour is not None and len(_catalog_colours(obj.category)) > 1:
                words.insert(0, noun.colour)
            text = "the " + " ".join(words)
            if text not in texts:
                texts.append(text)
    return tuple(texts) or (f"the {noun.text()}",)


def candidate_texts(query: Query) -> tuple[str, ...]:
    """What the network is asked for the query's candidates: the noun's texts, and for a superlative those of the
    categories its head also names ("the biggest block": "the block" and "the wooden block")."""
    texts = noun_texts(query.noun)
    if isinstance(query.where, Superlative):
        texts += tuple(t for c in spatial.widened_categories(query.noun)
                       for t in noun_texts(dataclasses.replace(query.noun, category=c)) if t not in texts)
    return texts


def widened_route(way: Route) -> Route | None:
    """``way`` with its noun read wider, as the reference reads it where nothing matches the noun itself: "the
    block" with only wooden blocks on the table is the wooden block. None when the noun has no one wider category
    that names a catalog object."""
    if way.query is None:
        return None
    noun = way.query.noun
    wider = [dataclasses.replace(noun, category=c) for c in spatial.widened_categories(noun)]
    wider = [n for n in wider if any(n.matches(obj.name) for obj in catalog.CATALOG)]
    if len(wider) != 1:
        return None
    query = dataclasses.replace(way.query, noun=wider[0])
    return Route(way.kind, query.text(), query)


def plain_texts(noun: Noun) -> tuple[str, ...]:
    """The network's words for each object the noun itself names, by colour ("the block": "the red block", "the
    green block", ...): asked before the noun is read wider, so that a plain block the network saw by its colour
    is never taken for the wooden one."""
    return tuple(dict.fromkeys(f"the {obj.colour} {obj.category}" for obj in catalog.CATALOG if noun.matches(obj.name)))


def _needs_categories(noun: Noun) -> bool:
    """A noun the network never saw as said: it is asked for each of its categories instead."""
    return len(noun_texts(noun)) > 1 or noun.group is not None or (noun.category is None and noun.shape is None)


def route(instruction: str, relations: str = "geometric") -> Route:
    """The route of ``instruction`` for a grounder whose Rel instructions are grounded ``relations``
    (``InferenceConfig.relations``): "network" is the paper's, the whole text to the network."""
    if relations == "network":
        return Route("text", instruction)
    try:
        query = parse(instruction)
    except OgrgError:
        return Route("text", instruction)  # refusing is check_instruction's job; this step only reads what parses
    said = instruction if generator_like(instruction) else query.text()
    if isinstance(query.where, Relation):
        return Route("relation", said, query)
    # The generator writes none of these: should their regions find nothing, the network gets the canonical wording.
    if isinstance(query.where, (FromRobot, Ordinal, Superlative, Between, Middle)):
        return Route("spoken", query.text(), query)
    if _needs_categories(query.noun) or (said != instruction and isinstance(query.where, (Cell, Extreme))):
        return Route("noun", query.text(), query)
    return Route("text", said, query)


def positioned(way: Route) -> bool:
    """A text route whose instruction names a workspace position ("the leftmost cup", "the cup in the upper
    right"): where the network lights nothing for it, the position picks among the noun's regions instead."""
    return way.kind == "text" and way.query is not None and isinstance(way.query.where, (Cell, Extreme))


def network_text(instruction: str, relations: str = "geometric") -> str | None:
    """The one text the network grounds for ``instruction`` (None: it is grounded from its nouns' regions)."""
    r = route(instruction, relations)
    return r.text if r.kind == "text" else None
