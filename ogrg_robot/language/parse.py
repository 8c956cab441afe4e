"""The lexicon and the parser: instruction text to a Query; unknown words are refused by name."""

from __future__ import annotations

import re
from dataclasses import dataclass

from ogrg_robot.errors import OgrgError
from ogrg_robot.language.query import EXAMPLE, Cell, Extreme, Noun, Query, Relation
from ogrg_robot.sim import catalog

# --- vocabulary -------------------------------------------------------------------------------

CATEGORIES = sorted({o.category for o in catalog.CATALOG})
COLOUR_WORDS = {c: c for c in catalog.COLOURS} | {"grey": "gray"}
SHAPES = sorted({o.shape for o in catalog.CATALOG})
SHAPE_WORDS = {s: s for s in SHAPES} | {"cylindrical": "cylinder", "spherical": "sphere", "cubic": "cube",
                                         "long": "elongated"}
NOUN_WORDS = ("object", "one", "thing", "item")
ROW_WORDS = {"top": "top", "upper": "top", "bottom": "bottom", "lower": "bottom"}
COL_WORDS = {"left": "left", "right": "right"}
CENTRE_WORDS = ("center", "centre", "middle")
EXTREME_WORDS = {"leftmost": "left", "rightmost": "right", "topmost": "top", "uppermost": "top",
                 "bottommost": "bottom", "lowermost": "bottom"}
REL_SINGLE = {"above": "above", "below": "below", "under": "below", "beneath": "below",
              "underneath": "below", "nearest": "nearest", "closest": "nearest", "near": "nearest",
              "beside": "nearest"}
WORKSPACE_WORDS = ("workspace", "table", "tabletop", "scene")
FILLER = {
    "pass", "me", "the", "a", "an", "please", "grasp", "grab", "pick", "up", "hand", "give", "get", "bring",
    "fetch", "take", "hold", "lift", "select", "i", "want", "need", "would", "like", "that", "which", "is",
    "located", "placed", "lying", "sitting", "at", "in", "on", "to", "side", "corner", "part", "area",
    "region", "now", "over", "there", "thanks", "for", "this", "from",
}
FILLER_PHRASES = (("can", "you"), ("could", "you"), ("would", "you"), ("thank", "you"))

# Generated wordings of each relation (the first is the canonical one).


def _lexicon() -> dict[tuple[str, ...], tuple[str, str]]:
    lex: dict[tuple[str, ...], tuple[str, str]] = {}
    for w in FILLER:
        lex[(w,)] = ("filler", w)
    for phrase in FILLER_PHRASES:
        lex[phrase] = ("filler", " ".join(phrase))
    for w in WORKSPACE_WORDS:
        lex[(w,)] = ("workspace", w)
    for w in NOUN_WORDS:
        lex[(w,)] = ("noun", w)
    for w, v in ROW_WORDS.items():
        lex[(w,)] = ("row", v)
    for w, v in COL_WORDS.items():
        lex[(w,)] = ("col", v)
    for w in CENTRE_WORDS:
        lex[(w,)] = ("centre", w)
    lex[("row",)] = ("rowword", "row")
    lex[("column",)] = ("colword", "column")
    for w, v in EXTREME_WORDS.items():
        lex[(w,)] = ("extreme", v)
    for w, v in REL_SINGLE.items():
        lex[(w,)] = ("rel", v)
    lex[("next", "to")] = ("rel", "nearest")
    lex[("of",)] = ("of", "of")
    for w, v in SHAPE_WORDS.items():
        lex[(w,)] = ("shape", v)
    for w, v in COLOUR_WORDS.items():
        lex[(w,)] = ("colour", v)
    for c in CATEGORIES:  # last: a word that is both a colour and a category ("orange") is decided later
        lex[tuple(c.split())] = ("category", c)
    return lex


LEXICON = _lexicon()
MAX_PHRASE = max(len(k) for k in LEXICON)
COLOUR_CATEGORIES = {c for c in CATEGORIES if c in COLOUR_WORDS}  # "orange": a colour, or the fruit


@dataclass
class _Span:
    kind: str
    value: str
    words: str


def _tokens(text: str) -> list[str]:
    return re.findall(r"[a-z]+", text.lower())


def _lex(tokens: list[str]) -> list[_Span]:
    spans, i = [], 0
    while i < len(tokens):
        for n in range(min(MAX_PHRASE, len(tokens) - i), 0, -1):
            key = tuple(tokens[i:i + n])
            if key in LEXICON:
                kind, value = LEXICON[key]
                spans.append(_Span(kind, value, " ".join(key)))
                i += n
                break
        else:
            spans.append(_Span("unknown", tokens[i], tokens[i]))
            i += 1
    return spans


def _known_categories() -> str:
    return ", ".join(CATEGORIES)


def _noun(spans: list[_Span], role: str) -> tuple[Noun, list[str]]:
    """The attributes said in ``spans``; also the unknown words, for the caller's message."""
    nounish = [s for s in spans if s.kind in ("category", "shape", "noun")]
    # English puts the head noun last: "orange" before another noun is a colour ("the orange
    # screwdriver", "the orange sphere"); as the head it is the fruit ("the orange").
    for s in nounish[:-1]:
        if s.kind == "category" and s.value in COLOUR_CATEGORIES:
            s.kind, s.value = "colour", COLOUR_WORDS[s.value]
    values: dict[str, set[str]] = {"category": set(), "colour": set(), "shape": set()}
    for s in spans:
        if s.kind in values:
            values[s.kind].add(s.value)
    for kind, found in values.items():
        if len(found) > 1:
            listed = " and ".join(sorted(found))
            raise OgrgError(f"the {role} is given two {kind}s ({listed}); name one object, "
                            f"and relate it to another with e.g. 'below the sponge'")
    unknown = [s.words for s in spans if s.kind == "unknown"]
    noun = Noun(*(next(iter(values[k]), None) for k in ("category", "colour", "shape")))
    return noun, unknown


def _unknown_error(unknown: list[str], noun: Noun) -> OgrgError:
    words = " ".join(unknown)
    if not noun.said:
        return OgrgError(f"no object in the catalog matches '{words}'; known categories: {_known_categories()}")
    return OgrgError(
        f"'{words}' is not a colour, shape, category, position or relation that the instruction language knows; "
        f"colours: {', '.join(catalog.COLOURS)}; shapes: {', '.join(SHAPES)}"
    )


def _position(spans: list[_Span]) -> Cell | Extreme | None:
    kinds = [s.kind for s in spans]
    extremes = [s.value for s in spans if s.kind == "extreme"]
    rows = [s.value for s in spans if s.kind == "row"]
    cols = [s.value for s in spans if s.kind == "col"]
    centres = kinds.count("centre")
    rowword, colword = "rowword" in kinds, "colword" in kinds
    said = [s.words for s in spans if s.kind in ("extreme", "row", "col", "centre", "rowword", "colword")]
    if not said:
        return None
    bad = OgrgError(f"cannot read the position '{' '.join(said)}'; say e.g. 'the top left', 'the middle right', "
                    f"'the center', 'the leftmost' or 'in the bottom row'")
    if extremes:
        if len(extremes) > 1 or len(said) > 1:
            raise bad
        return Extreme(extremes[0])
    if len(rows) > 1 or len(cols) > 1 or centres > 2 or (rowword and colword):
        raise bad
    row: str | None = rows[0] if rows else None
    col: str | None = cols[0] if cols else None
    if rowword:
        if col is not None or (row is None) == (centres == 0) or centres > 1:
            raise bad
        return Cell(row or "middle", None)
    if colword:
        if row is not None or (col is None) == (centres == 0) or centres > 1:
            raise bad
        return Cell(None, col or "center")
    if row is not None and col is not None:
        if centres:
            raise bad
        return Cell(row, col)
    if row is not None:  # "top center" / "top"
        if centres > 1:
            raise bad
        return Cell(row, "center" if centres else None)
    if col is not None:  # "middle left" / "left"
        if centres > 1:
            raise bad
        return Cell("middle" if centres else None, col)
    return Cell("middle", "center")  # "center", "middle", "middle center"


def _split_relation(spans: list[_Span]) -> tuple[list[_Span], str | None, list[_Span]]:
    """(target spans, relation direction or None, reference spans)."""
    # "of the workspace" / "in the table" belong to an absolute position: drop them.
    kept: list[_Span] = []
    i = 0
    while i < len(spans):
        if spans[i].kind == "of":
            j = i + 1
            while j < len(spans) and spans[j].kind == "filler":
                j += 1
            if j < len(spans) and spans[j].kind == "workspace":
                i = j + 1
                continue
        if spans[i].kind != "workspace":
            kept.append(spans[i])
        i += 1
    spans = kept
    found: list[tuple[int, int, str]] = []  # (start, end of the relation words, direction)
    for i, s in enumerate(spans):
        if s.kind == "rel":
            end = i + 1
            while end < len(spans) and spans[end].kind == "filler" and spans[end].value == "to":
                end += 1
            found.append((i, end, s.value))
        elif s.kind == "of":
            start, col, row = i, None, None
            while start > 0 and spans[start - 1].kind in ("row", "col", "centre"):
                start -= 1
                prev = spans[start]
                if prev.kind == "col" and col is None and row is None:
                    col = prev.value
                elif prev.kind == "row" and row is None:
                    row = prev.value
                else:
                    col = "?"
            words = " ".join(x.words for x in spans[start:i + 1])
            if col is None or col == "?" or start == i:
                raise OgrgError(f"cannot read the relation '{words or 'of'}'; say above, below, left of, right of, "
                                f"upper left of, lower right of, ... or nearest to")
            direction = col if row is None else {"top": "upper", "bottom": "lower"}[row] + "_" + col
            found.append((start, i + 1, direction))
    if not found:
        return spans, None, []
    if len(found) > 1:
        raise OgrgError("the instruction relates the object to more than one reference; "
                        "use one, e.g. 'the cup below the sponge'")
    start, end, direction = found[0]
    return spans[:start], direction, spans[end:]


def parse(text: str) -> Query:
    """What ``text`` says, before looking at a scene. Raises OgrgError when it says nothing usable."""
    tokens = _tokens(text)
    spans = _lex(tokens)
    meaningful = [s for s in spans if s.kind not in ("filler",)]
    if not meaningful:
        raise OgrgError(f"the instruction is empty: say which object to pick, e.g. '{EXAMPLE}'")
    target_spans, direction, ref_spans = _split_relation(spans)
    noun, unknown = _noun(target_spans, "object")
    position = _position(target_spans)
    if unknown:
        raise _unknown_error(unknown, noun)
    if direction is None:
        if not noun.said and position is None and not any(s.kind == "noun" for s in target_spans):
            raise OgrgError(f"the instruction names no object: say which object to pick, e.g. '{EXAMPLE}'")
        return Query(noun, position)
    if position is not None:
        raise OgrgError("the instruction gives both a workspace position and a reference object; "
                        "use one, e.g. 'the top left cup' or 'the cup below the sponge'")
    ref, ref_unknown = _noun(ref_spans, "reference object")
    if ref_unknown:
        err = _unknown_error(ref_unknown, ref)
        raise OgrgError(f"{err} (in the reference object)")
    if _position(ref_spans) is not None:
        raise OgrgError("name the reference object by colour, shape or category, without a position, "
                        "e.g. 'below the green sponge'")
    if not ref.said:
        raise OgrgError(f"say which object the target is relative to, e.g. '{EXAMPLE}'")
    return Query(noun, Relation(direction, ref))


