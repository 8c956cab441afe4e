"""Generating instructions that name exactly one object of a scene (checked by parsing them back)."""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

from ogrg_robot.language.query import (
    DEFAULT_WORKSPACE,
    KINDS,
    REL_WORDS,
    Cell,
    Extreme,
    Instruction,
    Noun,
    Relation,
    Where,
    Workspace2D,
)
from ogrg_robot.language.spatial import COLS, ROWS, SECTORS, SIDES, resolve, where_scores
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog

# Safety margins for generated instructions (resolve uses none).
CELL_MARGIN = 0.015  # m from a cell boundary
EXTREME_GAP = 0.03  # m between the extreme object and the runner-up
SECTOR_MARGIN = math.radians(7.5)  # from a sector boundary (sectors are 45 degrees wide)
NEAREST_GAP = 0.03  # m between the nearest object's distance and the runner-up's
NAMEABLE_MARGIN = 0.02  # m: generated instructions name (and relate to) objects within the workspace grown by this


# --- generating -------------------------------------------------------------------------------

VERBS = (
    "pass me {}", "pass {}", "grasp {}", "hand me {}", "pick up {}", "give me {}", "grab {}", "bring me {}",
    "get {}", "fetch {}", "please pass me {}", "can you hand me {}", "i want {}", "{}",
)
SHORT_VERBS = ("pick {} up", "hand {} to me", "give {} to me")  # only around a short phrase


def _pick(rng: np.random.Generator, options: Sequence[Any]) -> Any:
    return options[int(rng.integers(len(options)))]


def _clearly_unique(values: list[float], target_index: int, margin: float) -> bool:
    """The target satisfies the predicate by ``margin`` and every other candidate fails it by ``margin``."""
    return values[target_index] > margin and all(v < -margin for j, v in enumerate(values) if j != target_index)


def _nouns_for(target: SceneObject) -> list[Noun]:
    """Ways to name the target for abs/rel: category, then colour + category."""
    obj = catalog.get(target.name)
    return [Noun(category=obj.category), Noun(category=obj.category, colour=obj.colour)]


def _unique_noun(noun: Noun, objects: Sequence[SceneObject], target: SceneObject) -> bool:
    matches = [o for o in objects if noun.matches(o.name)]
    return len(matches) == 1 and matches[0] is target


def _noun_words(noun: Noun, rng: np.random.Generator) -> str:
    words = [w for w in (noun.colour, noun.shape, noun.category) if w is not None]
    if noun.category is None:
        if noun.shape == "elongated" or rng.random() < 0.25:
            words.append(_pick(rng, ("object", "thing")))
    return " ".join(words)


def _redundant_colour(noun: Noun) -> bool:
    return noun.colour is not None and noun.category is not None and noun.colour == noun.category


def _attr_phrase(target: SceneObject, objects: Sequence[SceneObject], kind: str, rng) -> str | None:
    obj = catalog.get(target.name)
    if kind == "attr_base":
        forms = [Noun(colour=obj.colour, shape=obj.shape)]
    else:
        forms = [Noun(category=obj.category, colour=obj.colour, shape=obj.shape),
                 Noun(category=obj.category, colour=obj.colour),
                 Noun(category=obj.category, shape=obj.shape),
                 Noun(category=obj.category)]
        forms = [n for n in forms if not _redundant_colour(n)]
    forms = [n for n in forms if _unique_noun(n, objects, target)]
    if not forms:
        return None
    # The paper's attr-cls template says all three attributes; shorter forms add variety.
    noun = forms[0] if rng.random() < 0.5 else _pick(rng, forms)
    return f"the {_noun_words(noun, rng)}"


CELL_WORDS_ROW = {"top": ("top", "upper"), "middle": ("middle",), "bottom": ("bottom", "lower")}
CELL_WORDS_COL = {"left": ("left",), "center": ("center", "middle"), "right": ("right",)}


def _cell_phrase(cell: Cell, noun_words: str, rng) -> str:
    if cell.col is None:
        assert cell.row is not None, "a cell names a row, a column or both"
        if cell.row != "middle" and rng.random() < 0.5:
            return f"the {noun_words} at the {cell.row} of the workspace"
        return f"the {noun_words} in the {_pick(rng, CELL_WORDS_ROW[cell.row])} row"
    if cell.row is None:
        if cell.col != "center" and rng.random() < 0.5:
            return f"the {noun_words} on the {cell.col} {_pick(rng, ('side of the workspace', 'side', ''))}".rstrip()
        return f"the {noun_words} in the {cell.col} column"
    if (cell.row, cell.col) == ("middle", "center"):
        pos = _pick(rng, ("center", "middle", "middle center"))
        return _pick(rng, (f"the {noun_words} in the {pos} of the workspace", f"the {noun_words} at the {pos}",
                           f"the {pos} {noun_words}"))
    assert cell.row is not None and cell.col is not None
    row = _pick(rng, CELL_WORDS_ROW[cell.row])
    col = _pick(rng, CELL_WORDS_COL[cell.col])
    pos = f"{row} {col}"
    forms = [f"the {pos} {noun_words}", f"the {noun_words} at the {pos} of the workspace",
             f"the {noun_words} in the {pos} of the workspace",
             f"the {noun_words} that is to the {pos} of the workspace", f"the {noun_words} at the {pos}"]
    if cell.row != "middle" and cell.col != "center":
        forms.append(f"the {noun_words} in the {pos} corner")
    return _pick(rng, forms)


EXTREME_FORMS = {"left": ("leftmost",), "right": ("rightmost",), "top": ("topmost", "uppermost"),
                 "bottom": ("bottommost",)}


def _extreme_phrase(side: str, noun_words: str, rng) -> str:
    return f"the {_pick(rng, EXTREME_FORMS[side])} {noun_words}"


def _rel_phrase(direction: str, noun_words: str, ref_words: str, rng) -> str:
    rel = _pick(rng, REL_WORDS[direction])
    link = _pick(rng, ("", "", "that is ", "located "))
    return f"the {noun_words} {link}{rel} the {ref_words}"


def _choose_noun(nouns: list[Noun], rng) -> Noun:
    """Category alone when it works; colour + category when needed (and now and then for variety)."""
    if len(nouns) > 1 and rng.random() < 0.2:
        return nouns[1]
    return nouns[0]


def _abs_phrase(target: SceneObject, objects: Sequence[SceneObject], rng, workspace) -> str | None:
    options: dict[Where, list[Noun]] = {}
    for noun in _nouns_for(target):
        if _redundant_colour(noun):
            continue
        cands = [o for o in objects if noun.matches(o.name)]
        ti = cands.index(target)
        positions = [o.position for o in cands]
        wheres: list[Where] = [Cell(r, c) for r in ROWS for c in COLS]
        wheres += [Cell(r, None) for r in ROWS] + [Cell(None, c) for c in COLS]
        for where in wheres:
            if _clearly_unique(where_scores(where, positions, None, workspace), ti, CELL_MARGIN):
                options.setdefault(where, []).append(noun)
        if len(cands) > 1:
            for side in SIDES:
                where = Extreme(side)
                if _clearly_unique(where_scores(where, positions, None), ti, EXTREME_GAP):
                    options.setdefault(where, []).append(noun)
    if not options:
        return None
    # Cells, extremes and rows/columns in about 5 : 3.5 : 1.5.
    groups: dict[str, list[Cell | Extreme]] = {
        "cell": [w for w in options if isinstance(w, Cell) and w.row and w.col],
        "extreme": [w for w in options if isinstance(w, Extreme)],
        "line": [w for w in options if isinstance(w, Cell) and not (w.row and w.col)],
    }
    weights = {"cell": 0.5, "extreme": 0.35, "line": 0.15}
    names = [g for g in groups if groups[g]]
    p = np.array([weights[g] for g in names])
    group = names[int(rng.choice(len(names), p=p / p.sum()))]
    where = _pick(rng, groups[group])
    words = _noun_words(_choose_noun(options[where], rng), rng)
    if isinstance(where, Extreme):
        return _extreme_phrase(where.side, words, rng)
    return _cell_phrase(where, words, rng)


def _nameable(o: SceneObject, workspace: Workspace2D) -> bool:
    (x0, x1), (y0, y1) = workspace
    m = NAMEABLE_MARGIN
    return x0 - m <= o.position[0] <= x1 + m and y0 - m <= o.position[1] <= y1 + m


def _rel_options(target: SceneObject, objects: Sequence[SceneObject], workspace: Workspace2D):
    """(reference, direction, nouns) triples that name the target clearly."""
    out = []
    for ref in objects:
        if ref is target or not _nameable(ref, workspace):
            continue
        ref_nouns = [n for n in _nouns_for(ref) if not _redundant_colour(n) and _unique_noun(n, objects, ref)]
        if not ref_nouns:
            continue
        for direction in (*SECTORS, "nearest"):
            nouns = []
            for noun in _nouns_for(target):
                if _redundant_colour(noun):
                    continue
                cands = [o for o in objects if noun.matches(o.name) and o is not ref]
                ti = cands.index(target)
                where = Relation(direction, ref_nouns[0])
                margin = NEAREST_GAP if direction == "nearest" else SECTOR_MARGIN
                if direction == "nearest" and len(cands) < 2:
                    continue
                if _clearly_unique(where_scores(where, [o.position for o in cands], ref.position), ti, margin):
                    nouns.append(noun)
            if nouns:
                out.append((ref, ref_nouns, direction, nouns))
    return out


def _rel_phrase_for(target: SceneObject, objects: Sequence[SceneObject], rng,
                    workspace: Workspace2D) -> tuple[str, int] | None:
    options = _rel_options(target, objects, workspace)
    if not options:
        return None
    sectors = [o for o in options if o[2] != "nearest"]
    nearest = [o for o in options if o[2] == "nearest"]
    pool = nearest if (not sectors or (nearest and rng.random() < 0.15)) else sectors
    ref, ref_nouns, direction, nouns = _pick(rng, pool)
    ref_words = _noun_words(_choose_noun(ref_nouns, rng), rng)
    return _rel_phrase(direction, _noun_words(_choose_noun(nouns, rng), rng), ref_words, rng), ref.instance_id


def describe(objects: Sequence[SceneObject], target: int, kind: str, rng: np.random.Generator,
             workspace: Workspace2D = DEFAULT_WORKSPACE, paraphrase: bool = False) -> Instruction | None:
    """An instruction of ``kind`` naming instance ``target``; None when that kind cannot name it uniquely.

    ``paraphrase``: say it as people would (``language.paraphrase``): drawn after the plain text, so the default
    output is unchanged, and checked to read back as the plain text's query."""
    if kind not in KINDS:
        raise ValueError(f"unknown instruction kind '{kind}'; expected one of {KINDS}")
    objects = list(objects)
    matching = [o for o in objects if o.instance_id == target]
    if len(matching) != 1:
        raise ValueError(f"instance {target} is not (once) among the scene objects")
    t = matching[0]
    if not _nameable(t, workspace):
        return None
    reference = None
    if kind in ("attr_cls", "attr_base"):
        phrase = _attr_phrase(t, objects, kind, rng)
    elif kind == "abs":
        phrase = _abs_phrase(t, objects, rng, workspace)
    else:
        found = _rel_phrase_for(t, objects, rng, workspace)
        phrase, reference = found if found is not None else (None, None)
    if phrase is None:
        return None
    verbs = VERBS + SHORT_VERBS if len(phrase.split()) <= 4 else VERBS
    text = _pick(rng, verbs).format(phrase)
    resolved = resolve(text, objects, workspace)  # the generator and the parser must agree
    if resolved != target:
        raise AssertionError(f"generated '{text}' for instance {target} but it resolves to {resolved}")
    if paraphrase:
        text = _paraphrased(text, kind, target, objects, rng, workspace)
    return Instruction(text, kind, target, reference)


def _paraphrased(plain: str, kind: str, target: int, objects: Sequence[SceneObject], rng: np.random.Generator,
                 workspace: Workspace2D) -> str:
    """A paraphrase of ``plain`` that means the same query (and so names the same object)."""
    from ogrg_robot.language.paraphrase import rephrase
    from ogrg_robot.language.parse import parse

    query = parse(plain)
    text = rephrase(query, kind, rng)
    if parse(text) != query or resolve(text, objects, workspace) != target:
        raise AssertionError(f"paraphrase '{text}' of '{plain}' does not read as {query}")
    return text


def generate(objects: Sequence[SceneObject], rng: np.random.Generator, kind: str | None = None,
             targets: Iterable[int] | None = None,
             workspace: Workspace2D = DEFAULT_WORKSPACE, paraphrase: bool = False) -> Instruction | None:
    """An instruction naming a random object (of ``targets`` if given), of ``kind`` or a random kind.

    Tries every target (and, with ``kind`` None, every kind) in random order; None when no
    unique description exists. ``paraphrase``: as ``describe``'s.
    """
    objects = list(objects)
    ids = [o.instance_id for o in objects] if targets is None else [int(t) for t in targets]
    kinds = [kind] if kind is not None else [KINDS[i] for i in rng.permutation(len(KINDS))]
    for target in [ids[i] for i in rng.permutation(len(ids))]:
        for k in kinds:
            ins = describe(objects, target, k, rng, workspace, paraphrase)
            if ins is not None:
                return ins
    return None

