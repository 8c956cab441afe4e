"""The lexicon and the parser: instruction text to a Query. An unknown word that could change the target (an
object's noun, a colour, a relation, a negation, a count) is refused by name with the closest known word; any other
unknown word is dropped and listed in ``Query.ignored``, as the known words that change nothing are (#19)."""

from __future__ import annotations

import difflib
import functools
import re
from dataclasses import dataclass

from ogrg_robot.errors import OgrgError
from ogrg_robot.language import words
from ogrg_robot.language.query import (
    EXAMPLE,
    Between,
    Cell,
    Extreme,
    FromRobot,
    Middle,
    Noun,
    Ordinal,
    Query,
    RefPlace,
    Relation,
    Spoken,
    Superlative,
    Where,
)
from ogrg_robot.sim import catalog

# --- vocabulary -------------------------------------------------------------------------------

CATEGORIES = sorted({o.category for o in catalog.CATALOG})
COLOUR_WORDS = {c: c for c in catalog.COLOURS} | {"grey": "gray"}
SHAPES = sorted({o.shape for o in catalog.CATALOG})
SHAPE_WORDS = {s: s for s in SHAPES} | {"cylindrical": "cylinder", "spherical": "sphere", "cubic": "cube",
                                         "long": "elongated", "round": "sphere"}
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


def _spoken_lexicon() -> dict[tuple[str, ...], tuple[str, str]]:
    """What people say beyond the generator's words (``words``): words the generator never writes, or (please,
    me, thanks) writes with the same meaning."""
    lex: dict[tuple[str, ...], tuple[str, str]] = {}
    for w in (*words.MORE_FILLER, *words.IGNORED):
        lex[(w,)] = ("filler", w)
    for phrase in (*words.MORE_FILLER_PHRASES, *words.POLITE_NEGATIONS, *words.POLITE_PHRASES):
        lex[phrase] = ("filler", " ".join(phrase))
    for of_phrase, c in words.of_phrases().items():  # "bar of soap"
        lex[of_phrase] = ("category", c)
    for phrase, c in (words.head_synonym_phrases() | words.BRAND_PHRASES).items():  # "foam block", "maxwell house"
        lex[phrase] = ("category", c)
    for w in words.PRONOUN_NOUNS:
        lex[(w,)] = ("noun", w)
    for phrase in words.PRONOUN_PHRASES:
        lex[phrase] = ("noun", " ".join(phrase))
    for phrase, side in words.END_PHRASES.items():
        lex[phrase] = ("side", words.FRONT_BACK[side])
    lex[("in", "front", "of")] = ("rel", "below")  # towards the robot: the image's bottom
    lex[("behind",)] = ("rel", "above")
    for w in words.FAR_WORDS:
        lex[(w,)] = ("rel", "farthest")
        lex[(w, words.OFF)] = ("rel", "farthest")  # "the box that's further off"
    for outermost in words.OUTERMOST_PHRASES:
        lex[outermost] = ("rel", "farthest")  # only before a side ("all the way on the left"); see _lex
    for w in (*words.NEAR_WORDS, *words.BY_WORDS):
        lex[(w,)] = ("rel", "nearest")
    lex[("between",)] = ("between", "between")
    lex[("and",)] = ("and", "and")
    for w in words.ROBOT_WORDS:
        lex[(w,)] = ("robot", w)
    for w, v in words.FRONT_BACK.items():
        lex[(w,)] = ("side", v)
    for w, rank in words.ORDINALS.items():
        lex[(w,)] = ("ordinal", str(rank))
    for w in words.SUPERLATIVES:
        lex[(w,)] = ("superlative", w)
    for w, sup in words.SIZE_WORDS.items():
        lex[(w,)] = ("superlative", sup)
    for w in words.GROUPS:
        lex[(w,)] = ("group", w)
    for w, n in words.COUNTS.items():
        lex[(w,)] = ("count", str(n))
        for other in words.OTHERS:
            lex[(other, w)] = ("others", str(n))  # "the other two"
    lex[(words.OTHERS[1],)] = ("others", "")  # "between the others"
    for w, c in words.SYNONYMS.items():
        lex[(w,)] = ("category", c)
    return lex


def _lexicon() -> dict[tuple[str, ...], tuple[str, str]]:
    lex = _spoken_lexicon()  # first, so that a generated word keeps its meaning even if a table took it
    for w in FILLER:
        lex[(w,)] = ("filler", w)
    for phrase in FILLER_PHRASES:
        lex[phrase] = ("filler", " ".join(phrase))
    lex[(",",)] = ("filler", ",")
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
        lex[(w.removesuffix("most"), "most")] = ("extreme", v)  # "left most", "top most"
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
KNOWN_WORDS = {w for key in LEXICON for w in key}
IGNORED_KEYS = ({(w,) for w in words.IGNORED} | set(words.IGNORED_PHRASES) | set(words.POLITE_NEGATIONS)
                | set(words.POLITE_PHRASES))
NOUN_KINDS = ("category", "colour", "shape", "group", "noun")
COLOUR_CATEGORIES = {c for c in CATEGORIES if c in COLOUR_WORDS}  # "orange": a colour, or the fruit


@dataclass
class _Span:
    kind: str
    value: str
    words: str
    ignored: bool = False  # read, and dropped as not changing the target ("directly", "please")
    why: str = ""  # an unknown word that is refused: what it would change (noun, colour, relation, ...)


_HYPHENED = re.compile(r"\b([a-z]+)-([a-z]+)\b")
_PAUSE = re.compile(r"[.;:!?\u2026\u2014]+(?=.*[a-z])")  # "um... the cup": a pause inside the text, as a comma


def _tokens(text: str) -> list[str]:
    text = words.expand_contractions(text)
    # "Jell-O": one known word written with a hyphen; "left-hand" stays two words.
    text = _HYPHENED.sub(lambda m: m[1] + m[2] if m[1] + m[2] in KNOWN_WORDS else m[0], text)
    # A comma is kept: it can end a fronted relation ("to the left of the box, the cup").
    tokens = [words.CASUAL_SPELLINGS.get(t, t) for t in re.findall(r"[a-z]+|\d+|,", _PAUSE.sub(",", text))]
    # Plurals of known words read as the words ("boxes", "cups"); known words stay as they are, and so does a
    # negation ("besides" is not "beside"). The other spelling of a known word reads as it ("gelatine").
    return [t if t in KNOWN_WORDS or t in words.NEGATIONS
            else words.singular(t, KNOWN_WORDS) or words.spelling(t, KNOWN_WORDS) or t for t in tokens]


def _lex(tokens: list[str]) -> list[_Span]:
    spans, i = [], 0
    while i < len(tokens):
        for n in range(min(MAX_PHRASE, len(tokens) - i), 0, -1):
            key = tuple(tokens[i:i + n])
            if key in LEXICON:
                kind, value = LEXICON[key]
                spans.append(_Span(kind, value, " ".join(key), ignored=key in IGNORED_KEYS))
                i += n
                break
        else:
            spans.append(_Span("unknown", tokens[i], tokens[i]))
            i += 1
    for j, s in enumerate(spans):
        # "right below the sponge" stresses the relation; "the right" and "right of" name a side.
        if (s.words == words.EMPHASIS and j + 1 < len(spans) and _emphasised(spans, j + 1)
                and (j == 0 or spans[j - 1].words != "the")):
            s.kind, s.value, s.ignored = "filler", s.words, True
    for j, s in enumerate(spans):
        # "down at the far end", "down there": no direction of its own before a place.
        if s.kind == "unknown" and s.words == "down" and j + 1 < len(spans) and spans[j + 1].words in words.DOWN_BEFORE:
            s.kind, s.value, s.ignored = "filler", s.words, True
    for j, s in enumerate(spans):
        # "on the far left", "furthest right", "all the way at the back", "way over on the left", "more to the
        # right": the outermost towards that side.
        outermost = s.kind == "unknown" and s.words in words.OUTERMOST_WORDS
        if (s.kind == "rel" and s.value == "farthest") or outermost:
            k = j + 1
            while k < len(spans) and spans[k].kind == "filler" and spans[k].value in ("to", "the", "on", "at", "in",
                                                                                       "over"):
                k += 1
            if k < len(spans) and spans[k].kind in ("col", "side"):
                side = spans[k].value
                s.kind, s.value = "filler", s.words
                spans[k].kind, spans[k].value = "extreme", side
    _sides_led_and_ended(spans)
    _interjected_right(spans)
    _polite_clauses(spans)
    return _compound_directions(spans)


_SIDE_KINDS = ("col", "side", "row", "extreme")
_LEADING = ("the", "to", "at", "on", "in", "over")


def _side_after(spans: list[_Span], k: int) -> bool:
    """A side of the workspace is said at ``k``, after any "the", "to", "at", ..."""
    while k < len(spans) and spans[k].kind == "filler" and spans[k].words in _LEADING:
        k += 1
    return k < len(spans) and spans[k].kind in _SIDE_KINDS


def _sides_led_and_ended(spans: list[_Span]) -> None:
    """"towards the back", "at the right edge", "the left end": words that only lead to a side, or end one, say no
    direction of their own. Anywhere else they stay unknown (and are refused as spatial words)."""
    for j, s in enumerate(spans):
        if s.kind != "unknown":
            continue
        led = s.words in words.TOWARD_WORDS and _side_after(spans, j + 1)
        ended = s.words in words.EDGE_WORDS and j > 0 and spans[j - 1].kind in _SIDE_KINDS
        if led or ended:
            s.kind, s.value = "filler", s.words


def _interjected_right(spans: list[_Span]) -> None:
    """"right, just the baseball", "right then, the plum", "the apple right there": "right" as an interjection
    (first, before a comma or "then") or as stress ("right there"), not a side."""
    for j, s in enumerate(spans):
        if s.words != words.EMPHASIS or s.kind != "col":
            continue
        nxt = spans[j + 1].words if j + 1 < len(spans) else ""
        # First, after nothing but words like "um" or "ok" ("on the right, the cup" names a side).
        first = all(x.kind in ("filler", "unknown") and x.words not in (",", *_LEADING) for x in spans[:j])
        if first and nxt in (",", words.THEN):
            s.kind, s.value, s.ignored = "filler", s.words, True
            if nxt == words.THEN:
                spans[j + 1].kind, spans[j + 1].value, spans[j + 1].ignored = "filler", nxt, True
        elif nxt in words.HERE_THERE and (j == 0 or spans[j - 1].words != "the"):
            s.kind, s.value, s.ignored = "filler", s.words, True


_PLACING = ("category", "colour", "shape", "group", "noun", "rel", "between", "col", "row", "side", "extreme",
            "centre", "ordinal", "superlative", "robot", "count", "others")


def _polite_clauses(spans: list[_Span]) -> None:
    """"please, the red block when you get a moment": a clause from "when you" to the end or a comma, dropped
    (and listed) where it says nothing that names or places an object."""
    j = 0
    while j + 1 < len(spans):
        if (spans[j].words, spans[j + 1].words) not in words.POLITE_CLAUSE_STARTS:
            j += 1
            continue
        end = next((k for k in range(j, len(spans)) if spans[k].words == ","), len(spans))
        if not any(x.kind in _PLACING for x in spans[j:end]):
            for x in spans[j:end]:
                if x.kind == "unknown" or x is spans[j]:
                    x.kind, x.value, x.ignored = "filler", x.words, True
        j = end


def _compound_row(s: _Span) -> str | None:
    """The row a word says before "and" in a compound direction: "up", "down", or a relation ("above", "under",
    "behind") by its direction; None for any other word."""
    if s.kind == "rel":
        return words.COMPOUND_ROWS.get(s.value)
    return words.COMPOUND_ROWS.get(s.words) if s.kind in ("filler", "unknown") else None


def _compound_directions(spans: list[_Span]) -> list[_Span]:
    """"up and to the left of the marker", "below and right of the block": one row span before the side, so that
    the relation reads as the diagonal one ("upper left of"). Only before a side and "of": "the cup up and to the
    left" (no reference) keeps its "and", and is refused as before."""
    out: list[_Span] = []
    i = 0
    while i < len(spans):
        row = _compound_row(spans[i])
        if row is not None and i + 1 < len(spans) and spans[i + 1].kind == "and":
            k = i + 2
            while k < len(spans) and spans[k].kind == "filler" and spans[k].words in words.COMPOUND_LINKS:
                k += 1
            if k + 1 < len(spans) and spans[k].kind == "col" and spans[k + 1].kind == "of":
                out.append(_Span("row", row, " ".join(s.words for s in spans[i:k])))
                i = k
                continue
        out.append(spans[i])
        i += 1
    return out


def _emphasised(spans: list[_Span], k: int) -> bool:
    """A relation starts at ``k`` ("right below"), or "at the" and a side ("right at the back")."""
    if spans[k].kind in ("rel", "between"):
        return True
    if spans[k].words != "at":
        return False
    k += 1
    while k < len(spans) and spans[k].words == "the":
        k += 1
    return k < len(spans) and spans[k].kind == "side"


def _known_categories() -> str:
    return ", ".join(CATEGORIES)


def _noun(spans: list[_Span], role: str) -> tuple[Noun, list[_Span]]:
    """The attributes said in ``spans``; also the unknown words, for the caller's message."""
    nounish = [s for s in spans if s.kind in ("category", "shape", "group", "noun")]
    # English puts the head noun last: "orange" before another noun is a colour ("the orange
    # screwdriver", "the orange sphere"); as the head it is the fruit ("the orange").
    for s in nounish[:-1]:
        if s.kind == "category" and s.value in COLOUR_CATEGORIES:
            s.kind, s.value = "colour", COLOUR_WORDS[s.value]
    values: dict[str, set[str]] = {"category": set(), "colour": set(), "shape": set(), "group": set()}
    for s in spans:
        if s.kind in values:
            values[s.kind].add(s.value)
    if values["category"] and values["group"] and values["category"] <= words.GROUPS[min(values["group"])]:
        values["group"] = set()  # "the soup can" said as "the soup tin": the category says it all
    elif values["category"] and values["group"]:
        values["category"] |= values.pop("group")
    unknown = [s for s in spans if s.kind == "unknown"]
    for kind, found in values.items():
        if len(found) > 1 and not unknown:  # an unknown word is the first thing to fix ("benath the sponge")
            listed = " and ".join(sorted(found))
            raise OgrgError(f"the {role} is given two {kind}s ({listed}); name one object, "
                            f"and relate it to another with e.g. 'below the sponge'")
    noun = Noun(*(next(iter(values.get(k, ())), None) for k in ("category", "colour", "shape", "group")))
    return noun, unknown


def _suggestions() -> dict[str, str]:
    """Each word an instruction may say that changes the target -> what to suggest for a word like it."""
    said = [*CATEGORIES, *COLOUR_WORDS, *SHAPE_WORDS, *words.GROUPS, *ROW_WORDS, *COL_WORDS, *CENTRE_WORDS,
            *EXTREME_WORDS, *REL_SINGLE, "behind", "between", "front", *words.FAR_WORDS, *words.ORDINALS,
            *words.SUPERLATIVES, *words.SIZE_WORDS, *words.NEAR_WORDS]
    return {w: w for w in said} | dict(words.SYNONYMS)


SUGGESTIONS = _suggestions()


# --- unknown words: refused when they could change the target, else dropped and listed ------------

_NOUNISH = ("category", "group", "noun", "shape", "colour")
_BOUNDARIES = ("rel", "between", "and", "of")  # where one noun phrase ends and the next begins
_DETERMINERS = ("the", "a", "an")
_TYPO_TARGETS = {w for key in SUGGESTIONS for w in key.split()}
_RELATION_WORDS = [*REL_SINGLE, "behind", "between", "front", "next", "left", "right", *ROW_WORDS, *CENTRE_WORDS,
                   *EXTREME_WORDS, *words.FAR_WORDS, *words.NEAR_WORDS]


def _generic(s: _Span) -> bool:
    """A head noun that names no one category ("box", "one", "cube", "green", "bottle"): a word said before it
    is what picks the category ("the water bottle", "the cereal box"), so it cannot be dropped."""
    return s.kind in ("group", "noun", "shape", "colour") or (
        s.kind == "category" and s.words != s.value and s.value.split()[-1] == s.words)


def _word_class(word: str) -> str:
    """What an unknown word would change wherever it stands ("" when its place in the phrase decides)."""
    if word in words.NEGATIONS:
        return "negation"
    if word in words.SPATIAL_WORDS:
        return "relation"
    if word in words.COUNT_WORDS or word.isdigit() or (word.endswith(words.SUPERLATIVE_SUFFIX) and len(word) >= 6):
        return "rank"
    if word in _colour_names():
        return "colour"
    if any(words.one_edit(word, known) for known in _TYPO_TARGETS):
        return "typo"
    return ""


def _classify_unknown(spans: list[_Span]) -> None:
    """Mark each unknown word refused (``why``) or dropped (``ignored``). Refused, wherever it stands: a negation,
    a relation or spatial word, a counting or ranking word, a colour name, a slip of a known word. Refused by its
    place: the noun of a noun phrase that has no known one ("the giraffe"), a word just before a head noun that
    names no one category ("the cereal box"), a word just after the head ("the apple juice") or after a new
    "the". Any other unknown word (an interjection, a verb, an adjective or adverb, a vocative) is dropped."""
    start = 0
    for end in [*(i for i, s in enumerate(spans) if s.kind in _BOUNDARIES), len(spans)]:
        _classify_phrase(spans[start:end], followed_by_relation=end < len(spans) and spans[end].kind == "rel")
        start = end + 1


def _classify_phrase(phrase: list[_Span], followed_by_relation: bool) -> None:
    heads = [i for i, s in enumerate(phrase) if s.kind in _NOUNISH]
    unknown = [i for i, s in enumerate(phrase) if s.kind == "unknown"]
    for i in unknown:
        phrase[i].why = _word_class(phrase[i].words)
        if phrase[i].words in words.FLAVOURS and _flavoured_next(phrase, i + 1):
            phrase[i].why = "flavour"  # decided below: dropped
    if not heads:
        # No known noun: the last unknown word said before any afterthought (", carefully") is the noun.
        after_comma = False
        candidates = []
        for i, s in enumerate(phrase):
            after_comma = (after_comma or s.words == ",") and s.words not in _DETERMINERS
            if s.kind == "unknown" and not after_comma:
                candidates.append(i)
        if candidates and not phrase[candidates[-1]].why:
            phrase[candidates[-1]].why = "noun"
    else:
        h = heads[-1]
        for i in unknown:
            s = phrase[i]
            if s.why:
                continue
            if i < h:
                if i + 1 == h and _generic(phrase[h]):
                    s.why = "noun"
            elif i == h + 1:
                participle = s.words.endswith(("ing", "ed")) and i + 1 == len(phrase) and followed_by_relation
                s.why = "" if participle else "noun"  # "the cup standing below the sponge"
            elif _after_determiner(phrase, i):  # "the apple, the giraffe"
                s.why = "noun"
    for i in unknown:
        if phrase[i].why == "flavour":
            phrase[i].why = ""
        phrase[i].ignored = not phrase[i].why


def _flavoured_next(phrase: list[_Span], i: int) -> bool:
    """The word at ``i`` (after other flavours: "chocolate fudge pudding" is not one) names a packaged food."""
    return i < len(phrase) and phrase[i].kind == "category" and phrase[i].value in words.FLAVOURED


def _after_determiner(phrase: list[_Span], i: int) -> bool:
    """Only unknown words lie between a "the" and the word at ``i``: that "the" opens a noun phrase for it."""
    while i > 0 and phrase[i - 1].kind == "unknown":
        i -= 1
    return i > 0 and phrase[i - 1].words in _DETERMINERS


@functools.cache
def _colour_names() -> dict[str, tuple[float, float, float]]:
    return words.colour_names()


def _did_you_mean(unknown: list[_Span]) -> str:
    """"; did you mean 'mustard bottle'?" for the first unknown word close to a known one, else ""."""
    for s in unknown:
        if s.why == "colour":
            palette = {c: catalog.COLOURS[c] for c in catalog.COLOURS}
            return f"; did you mean '{words.nearest_colour(_colour_names()[s.words], palette)}'?"
        pool = _RELATION_WORDS if s.why == "relation" else SUGGESTIONS
        close = difflib.get_close_matches(s.words, pool, n=1, cutoff=0.7)
        if close:
            return f"; did you mean '{SUGGESTIONS.get(close[0], close[0])}'?"
    return ""


_TAILS = {
    "negation": "; a negation does not say which object: name the one to pick, e.g. 'the red cup'",
    "relation": "; say above, below, left of, right of, in front of, behind, next to, between or closest to me",
    "rank": "; say e.g. 'the second cup from the left', 'the biggest box' or 'the cup closest to me'",
}


def _unknown_error(unknown: list[_Span], noun: Noun) -> OgrgError:
    said = " ".join(s.words for s in unknown)
    hint = _did_you_mean(unknown)
    if unknown[0].why == "colour":
        return OgrgError(f"'{unknown[0].words}' is a colour that the instruction language does not know{hint} "
                         f"(colours: {', '.join(catalog.COLOURS)})")
    if not noun.said and unknown[0].why in ("noun", "typo"):
        return OgrgError(f"no object in the catalog matches '{said}'{hint}; known categories: {_known_categories()}")
    tail = hint or _TAILS.get(unknown[0].why) or f"; colours: {', '.join(catalog.COLOURS)}; shapes: {', '.join(SHAPES)}"
    return OgrgError(
        f"'{said}' is not a colour, shape, category, position or relation that the instruction language knows{tail}"
    )


def _ranked(spans: list[_Span]) -> Ordinal | Superlative | Extreme | None:
    """"the second bottle from the left", "the biggest box", "the front cup"; None when none is said."""
    ordinals = [s for s in spans if s.kind == "ordinal"]
    superlatives = [s for s in spans if s.kind == "superlative"]
    if not (ordinals or superlatives or any(s.kind == "side" for s in spans)):
        return None
    sides = [s.value for s in spans if s.kind in ("extreme", "row", "col", "side")]
    said = [s.words for s in spans if s.kind in ("extreme", "row", "col", "side", "centre", "rowword", "colword",
                                                  "ordinal", "superlative")]
    bad = OgrgError(f"cannot read the position '{' '.join(said)}'; say e.g. 'the second bottle from the left', "
                    f"'the biggest box' or 'the front cup'")
    if superlatives:
        if len(said) > 1:
            raise bad
        return Superlative(*words.SUPERLATIVES[superlatives[0].value])
    if len(sides) != 1 or len(said) != len(ordinals) + 1 or len(ordinals) > 1:
        raise bad
    if not ordinals:  # "the front cup", "the cup at the back"
        return Extreme(sides[0])
    return Ordinal(sides[0], int(ordinals[0].value))


def _corner(spans: list[_Span]) -> Cell | None:
    """"at the back on the left", "way in the back corner on the left", "right side, far corner": a front or back
    and a left or right said together (as sides or outermost ones), and nothing else: the corner's cell."""
    placed = [s for s in spans if s.kind in ("extreme", "row", "col", "side", "centre", "rowword", "colword",
                                             "ordinal", "superlative")]
    if len(placed) != 2 or not any(s.kind in ("side", "extreme") for s in placed):
        return None
    rows = [s.value for s in placed if s.kind in ("side", "extreme", "row") and s.value in ("top", "bottom")]
    cols = [s.value for s in placed if s.kind in ("extreme", "col") and s.value in ("left", "right")]
    return Cell(rows[0], cols[0]) if len(rows) == 1 and len(cols) == 1 else None


def _position(spans: list[_Span]) -> Cell | Extreme | Ordinal | Superlative | None:
    corner = _corner(spans)
    if corner is not None:
        return corner
    ranked = _ranked(spans)
    if ranked is not None:
        return ranked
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


def _category_next(spans: list[_Span], i: int) -> bool:
    """The next word after any filler ("the") is a category."""
    while i < len(spans) and spans[i].kind == "filler":
        i += 1
    return i < len(spans) and spans[i].kind == "category"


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
    # "the biggest of the boxes", "the leftmost of the cups": "of" picks from a group, relates nothing;
    # "the box of crackers", "the can of tuna": a word for several categories, then which one.
    spans = [s for i, s in enumerate(spans)
             if not (s.kind == "of" and i > 0 and (spans[i - 1].kind in ("ordinal", "superlative", "extreme", "noun")
                                                   or (spans[i - 1].kind == "group" and _category_next(spans, i + 1))))]
    found: list[tuple[int, int, str]] = []  # (start, end of the relation words, direction)
    skip_to = 0
    for i, s in enumerate(spans):
        if i < skip_to:
            continue
        middle = _middle_end(spans, i)
        if middle is not None:  # "in the middle of the three", "between the other two"
            found.append((i, middle, "middle"))
            skip_to = middle
            continue
        if s.kind == "between":
            found.append((i, len(spans), "between"))
            break  # the references' own words ("the orange on the right", "the bottle nearest you") follow
        if (s.kind == "rel" and s.value in ("nearest", "farthest") and i + 1 < len(spans)
                and spans[i + 1].kind in NOUN_KINDS and not any(x.kind in NOUN_KINDS for x in spans[:i])):
            # An adjective before the noun ("the nearest bottle", "the far cup"): from the robot.
            found.append((i, i + 1, f"robot_{s.value}"))
        elif s.kind == "rel":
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
    if direction == "middle":
        return spans[:start] + spans[end:], direction, spans[start:end]
    if direction.startswith("robot_"):
        rest = spans[end:]
        for j, s in enumerate(rest):  # "the closest cup to the sponge": to that object, not the robot
            if s.value in ("to", "from") and any(x.kind in NOUN_KINDS for x in rest[j + 1:]):
                return spans[:start] + rest[:j], direction.removeprefix("robot_"), rest[j + 1:]
        return spans[:start] + rest, direction, []
    if direction == "between":
        before, after = spans[:start], spans[start + 1:]
        said = _there_is(after) if not any(s.kind in NOUN_KINDS for s in before) else None
        if said is not None:  # "between the sponge and the apple there's a cup"
            return before + after[said + 1:], direction, after[:said]
        return before, direction, after
    before, after = spans[:start], spans[end:]
    said = _there_is(after) if not any(s.kind in NOUN_KINDS for s in before) else None
    if said is not None:  # The relation said first, then the object: "below the sponge there's a red cup".
        return before + after[said + 1:], direction, after[:said]
    commas = [j for j, s in enumerate(after) if s.words == ","]
    if commas and not any(s.kind in NOUN_KINDS for s in before):
        # The relation said first: "to the left of the gelatin box, the cup".
        return before + after[commas[0] + 1:], direction, after[:commas[0]]
    return before, direction, after


_MIDDLE_WORDS = ("the", "of", "them", "lot", "bunch", "rest")


def _middle_end(spans: list[_Span], i: int) -> int | None:
    """Where "in the middle of the three" / "between the other two" / "between the others" that starts at ``i``
    ends (the index after it), or None: a centre word and "of", or "between", then only "the", a count of three
    or "the other two" (of three), up to the end or a comma."""
    if spans[i].kind == "centre" and i + 1 < len(spans) and spans[i + 1].kind == "of":
        k = i + 2
    elif spans[i].kind == "between":
        k = i + 1
    else:
        return None
    end = next((j for j in range(k, len(spans)) if spans[j].words == ","), len(spans))
    said = spans[k:end]
    counted = [x for x in said if x.kind in ("count", "others")]
    if len(counted) != 1 or any(x.kind not in ("count", "others") and x.words not in _MIDDLE_WORDS for x in said):
        return None
    c = counted[0]
    if (c.kind, c.value) not in (("count", "3"), ("others", "2"), ("others", "")):
        return None
    return end


def _names_reference(spans: list[_Span]) -> bool:
    """``spans`` name something to relate to: an object, the robot, or the speaker ("closest to me")."""
    return any(s.kind in (*NOUN_KINDS, "robot") or s.words in words.SPEAKER_WORDS for s in spans)


def _there_is(after: list[_Span]) -> int | None:
    """In a relation said first, the "is" that introduces the object ("below the sponge there's a red cup",
    "left of the banana is a bar of soap"): its index in ``after`` (the words after the relation), or None. It
    follows "there" or the reference's noun ("the box that is red" is a clause about the box, not this "is"),
    comes before any comma ("to the left of the box, the cup that's red" is read at its comma), and has a
    reference before it and more than filler after it; else None, and the words are read as before."""
    for j, s in enumerate(after):
        if s.words == ",":
            return None
        if s.words != words.IS or j == 0:
            continue
        prev = after[j - 1]
        if prev.words == words.THERE or _names_reference([prev]):
            said = any(x.kind != "filler" for x in after[j + 1:])  # the object (or a word refused as its noun)
            return j if _names_reference(after[:j]) and said else None
    return None


def _one_object(spans: list[_Span]) -> None:
    if any(s.kind == "and" for s in spans):
        raise OgrgError("the instruction names more than one object ('and'); name one, e.g. 'the red cup', "
                        "or place it with 'between the sponge and the apple'")


def _reference_noun(spans: list[_Span]) -> Noun:
    """A reference object, by colour, shape or category."""
    ref, unknown = _noun(spans, "reference object")
    if unknown:
        raise OgrgError(f"{_unknown_error(unknown, ref)} (in the reference object)")
    if _position(spans) is not None:
        raise OgrgError("name the reference object by colour, shape or category, without a position, "
                        "e.g. 'below the green sponge'")
    return ref


_BETWEEN_HINT = "e.g. 'the cup between the sponge and the apple on the right'"


def _placed_reference(spans: list[_Span]) -> tuple[Noun, RefPlace | None]:
    """A reference of "between": its noun, and where it stands when said ("the pudding box on the right", "the
    second cup from the left", "the bottle nearest you", "the nearest bottle"); a relation to another object is
    refused (one reference at a time)."""
    rels = [i for i, s in enumerate(spans) if s.kind == "rel"]
    robot = _reference_from_robot(spans, rels[0]) if rels else None
    if rels and (len(rels) > 1 or robot is None):
        raise OgrgError("place an object of 'between' by a side or from the robot ('the cup on the right', "
                        f"'the cup nearest you'), not by another object; {_BETWEEN_HINT}")
    rest = [s for j, s in enumerate(spans) if j not in rels]
    ref, unknown = _noun(rest, "reference object")
    if unknown:
        raise OgrgError(f"{_unknown_error(unknown, ref)} (in the reference object)")
    if any(s.kind in ("count", "others") for s in rest):
        raise OgrgError(f"name each object of 'between' once, {_BETWEEN_HINT}, or say 'between the two cups'")
    place = _position(rest)
    if robot is not None and place is not None:
        raise OgrgError(f"place each object of 'between' one way, {_BETWEEN_HINT}")
    return ref, robot or place


def _reference_from_robot(spans: list[_Span], i: int) -> FromRobot | None:
    """The relation word at ``i`` of a reference, read from the robot ("the bottle nearest you", "the nearest
    bottle", "the bottle furthest away"); None where it relates to another object."""
    before, after = spans[:i], spans[i + 1:]
    direction = spans[i].value
    if not any(s.kind in NOUN_KINDS for s in before):  # "the nearest bottle": an adjective
        if direction in ("nearest", "farthest") and not any(s.kind not in ("filler", *NOUN_KINDS) for s in after):
            return FromRobot(direction == "nearest")
        return None
    return _from_robot(direction, after)


def _between(spans: list[_Span]) -> Between:
    ands = [i for i, s in enumerate(spans) if s.kind == "and"]
    if not ands and [s.value for s in spans if s.kind == "count"] == ["2"]:
        return _between_pair([s for s in spans if s.kind != "count"])
    if len(ands) != 1:
        raise OgrgError(f"say between which two objects, {_BETWEEN_HINT}")
    (first, first_at), (second, second_at) = (_placed_reference(part)
                                              for part in (spans[:ands[0]], spans[ands[0] + 1:]))
    # "between the bottle nearest you and the one on the right": "the one" is another of the same.
    first, second = (first if first.said else second), (second if second.said else first)
    if not (first.said and second.said):
        raise OgrgError(f"name both objects of 'between' by colour or category, {_BETWEEN_HINT}")
    return Between(first, second, first_at, second_at)


def _between_pair(spans: list[_Span]) -> Between:
    """"between the two oranges": the two objects the noun names; "the two soup cans at the back": the two
    outermost towards that side."""
    noun, place = _placed_reference(spans)
    if not noun.said:
        raise OgrgError("name the two objects of 'between', e.g. 'the cup between the two apples'")
    if place is None:
        return Between(noun, noun, pair=True)
    side = place.side if isinstance(place, Extreme) else _bare_cell_side(place)
    if side is None:
        raise OgrgError("place the two objects of 'between' by one side, e.g. 'between the two cans at the back'")
    return Between(noun, noun, Ordinal(side, 1), Ordinal(side, 2))


def _bare_cell_side(place: object) -> str | None:
    """The side of a whole row or column ("on the left", "at the top"); None for anything else."""
    if not isinstance(place, Cell) or (place.row is None) == (place.col is None):
        return None
    side = place.col if place.row is None else place.row
    return side if side in ("left", "right", "top", "bottom") else None


def _from_robot(direction: str, ref_spans: list[_Span]) -> FromRobot | None:
    """"closest to me", "nearest the robot", "the cup farthest away": a relation to the robot; None otherwise."""
    if any(s.kind not in ("filler", "robot") for s in ref_spans):
        return None  # an object (or anything else) is said after the relation word
    speaker = [s for s in ref_spans if s.kind == "robot" or s.words in words.SPEAKER_WORDS]
    if not speaker and direction not in ("nearest", "farthest"):
        return None  # "the cup below": no reference said
    if direction not in ("nearest", "below", "farthest", "above"):
        raise OgrgError("relate the object to another object, or say 'closest to the robot' "
                        "or 'farthest from the robot'")
    for s in speaker:
        s.ignored = False  # "me" says who: it is not dropped
    return FromRobot(nearest=direction in ("nearest", "below"))


_PLACE_KINDS = ("side", "col", "row", "extreme")
_OPPOSITE = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}


def _place_said(direction: str | None, ref_spans: list[_Span]) -> Extreme | None:
    """"the plum near the front", "closest to the left", "furthest from the back": the outermost towards (or away
    from) a side of the workspace, said where a reference object would stand; None otherwise."""
    if direction not in ("nearest", "farthest"):
        return None
    places = [s for s in ref_spans if s.kind in _PLACE_KINDS]
    if len(places) != 1 or any(s.kind not in ("filler", *_PLACE_KINDS) for s in ref_spans):
        return None
    side = places[0].value
    return Extreme(side if direction == "nearest" else _OPPOSITE[side])


def _ordinal_from_robot(direction: str | None, target_spans: list[_Span], ref_spans: list[_Span]) -> Ordinal | None:
    """"the second closest plum", "the plum that's second furthest from you": counted from the robot's side (the
    image's bottom) or the far side; None unless an ordinal is said with a relation to the robot and no side."""
    ordinals = [s for s in target_spans if s.kind == "ordinal"]
    if len(ordinals) != 1 or any(s.kind in (*_PLACE_KINDS, "superlative", "centre") for s in target_spans):
        return None
    if direction is None or direction.removeprefix("robot_") not in ("nearest", "farthest"):
        return None
    if not direction.startswith("robot_") and _from_robot(direction, ref_spans) is None:
        return None
    nearest = direction.removeprefix("robot_") == "nearest"
    return Ordinal("bottom" if nearest else "top", int(ordinals[0].value))


_PARTITIVE_BEFORE = ("ordinal", "superlative", "extreme", "noun")


def _partitive_first(spans: list[_Span]) -> list[_Span]:
    """"of the two cracker boxes, take the second one from the left", "of the markers, the one on the right": the
    group said first, then which of it; read as the group's noun with the rest. A count of the group ("of the two
    cracker boxes", "the bigger of the two cups") says how many there are, not which: dropped and listed."""
    for j, s in enumerate(spans):
        if s.kind == "count" and j >= 2 and spans[j - 1].words == "the" and spans[j - 2].kind == "of" and (
                j == 2 or spans[j - 3].kind in _PARTITIVE_BEFORE):
            s.kind, s.value, s.ignored = "filler", s.words, True
    first = next((j for j, s in enumerate(spans) if s.kind != "filler"), None)
    comma = next((j for j, s in enumerate(spans) if s.words == ","), None)
    if first is None or comma is None or spans[first].kind != "of" or comma < first:
        return spans
    group = spans[first + 1:comma]
    if not any(s.kind in NOUN_KINDS for s in group) or any(s.kind not in ("filler", *NOUN_KINDS) for s in group):
        return spans
    return spans[:first] + group + spans[comma + 1:]  # "the apples, grab the one closest to you"


def _counted_once(target_spans: list[_Span]) -> None:
    """A count left in the object's own words names several objects ("the two cups"): refused."""
    counts = [s.words for s in target_spans if s.kind in ("count", "others")]
    if counts:
        raise OgrgError(f"'{counts[0]}' names several objects; name one, e.g. 'the red cup', or place it "
                        f"with 'between the two cups' or 'in the middle of the three'")


def _one_size(noun: Noun) -> bool:
    """Every catalog object the noun names has the same shape and size (a red block is a red block)."""
    named = {(o.geometry, o.size) for o in catalog.CATALOG if noun.matches(o.name)}
    return noun.said and len(named) == 1


def _described_size(spans: list[_Span], noun: Noun, placed_elsewhere: bool) -> list[_Span]:
    """"on the far left, the small red block": a plain size word ("small", not "smaller" or "smallest") describes
    where it cannot pick (the noun's objects are all of one size) and a position or relation picks instead;
    dropped and listed. Anywhere else it ranks, as before."""
    plain = [s for s in spans if s.kind == "superlative" and s.words in words.PLAIN_SIZE_WORDS]
    placed = [s for s in spans if s.kind in ("extreme", "row", "col", "side", "centre", "rowword", "colword",
                                             "ordinal", "superlative") and s not in plain]
    if not plain or not (placed or placed_elsewhere) or not _one_size(noun):
        return spans
    for s in plain:
        s.kind, s.value, s.ignored = "filler", s.words, True
    return spans


def parse(text: str) -> Query:
    """What ``text`` says, before looking at a scene. Raises OgrgError when it says nothing usable."""
    tokens = _tokens(text)
    said = _lex(tokens)
    meaningful = [s for s in said if s.kind not in ("filler",)]
    if not meaningful:
        raise OgrgError(f"the instruction is empty: say which object to pick, e.g. '{EXAMPLE}'")
    _classify_unknown(said)
    spans = [s for s in said if not (s.kind == "unknown" and s.ignored)]  # read as if not said; listed below
    spans = _partitive_first(spans)
    target_spans, direction, ref_spans = _split_relation(spans)
    _one_object(target_spans if direction == "between" else spans)
    noun, unknown = _noun(target_spans, "object")
    _counted_once(target_spans)
    target_spans = _described_size(target_spans, noun, placed_elsewhere=direction is not None)
    spoken = _place_said(direction, ref_spans) or _ordinal_from_robot(direction, target_spans, ref_spans)
    position = _position(target_spans) if not isinstance(spoken, Ordinal) else None
    if unknown:
        raise _unknown_error(unknown, noun)
    if spoken is not None:  # "near the front", "second closest to you": a place, not a reference object
        if position is not None:
            raise OgrgError("the instruction gives two positions; use one, e.g. 'the cup at the back'")
        return Query(noun, spoken, tuple(s.words for s in said if s.ignored))

    def query(where: Where | Spoken | None) -> Query:
        return Query(noun, where, tuple(s.words for s in said if s.ignored))

    if direction is None:
        if not noun.said and position is None and not any(s.kind == "noun" for s in target_spans):
            raise OgrgError(f"the instruction names no object: say which object to pick, e.g. '{EXAMPLE}'")
        return query(position)
    if position is not None:
        raise OgrgError("the instruction gives both a workspace position and a reference object; "
                        "use one, e.g. 'the top left cup' or 'the cup below the sponge'")
    if direction.startswith("robot_"):
        return query(FromRobot(nearest=direction == "robot_nearest"))
    if direction == "middle":
        return query(Middle())
    if direction == "between":
        return query(_between(ref_spans))
    robot = _from_robot(direction, ref_spans)
    if robot is not None:
        return query(robot)
    ref = _reference_noun(ref_spans)
    if not ref.said:
        raise OgrgError(f"say which object the target is relative to, e.g. '{EXAMPLE}'")
    return query(Relation(direction, ref))
