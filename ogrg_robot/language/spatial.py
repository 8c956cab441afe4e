"""Spatial meaning: one definition of every predicate, used to resolve instructions (margin 0) and to generate them."""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from ogrg_robot.errors import OgrgError
from ogrg_robot.language.parse import parse
from ogrg_robot.language.query import (
    DEFAULT_WORKSPACE,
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
    Workspace2D,
)
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog

# --- spatial predicates: one definition, used by resolve (margin 0) and describe ----------------

ROWS = ("top", "middle", "bottom")
COLS = ("left", "center", "right")
SIDES = ("left", "right", "top", "bottom")
# Sector centres, degrees counter-clockwise from image right (image up = base +x, right = base -y).
SECTORS = {
    "right": 0.0, "upper_right": 45.0, "above": 90.0, "upper_left": 135.0,
    "left": 180.0, "lower_left": -135.0, "below": -90.0, "lower_right": -45.0,
}
SECTOR_HALF_WIDTH = math.radians(22.5)


def _thirds(lo: float, hi: float) -> tuple[float, float]:
    span = hi - lo
    return lo + span / 3, lo + 2 * span / 3


def _band_score(value: float, cuts: tuple[float, float], index: int) -> float:
    """Signed distance of ``value`` into band ``index`` (0 low, 1 mid, 2 high) of three: > 0 inside."""
    a, b = cuts
    if index == 0:
        return a - value
    if index == 1:
        return min(value - a, b - value)
    return value - b


def cell_score(p: Sequence[float], cell: Cell, workspace: Workspace2D = DEFAULT_WORKSPACE) -> float:
    """Signed distance (m) of position ``p`` into ``cell``: > 0 inside, < 0 outside."""
    (x0, x1), (y0, y1) = workspace
    score = math.inf
    if cell.row is not None:  # top = high x
        score = min(score, _band_score(p[0], _thirds(x0, x1), 2 - ROWS.index(cell.row)))
    if cell.col is not None:  # left = high y
        score = min(score, _band_score(p[1], _thirds(y0, y1), 2 - COLS.index(cell.col)))
    return score


def _side_coord(p: Sequence[float], side: str) -> float:
    return {"left": p[1], "right": -p[1], "top": p[0], "bottom": -p[0]}[side]


def extreme_scores(positions: Sequence[Sequence[float]], side: str) -> list[float]:
    """Per candidate: how far (m) it is beyond every other candidate towards ``side``."""
    coords = [_side_coord(p, side) for p in positions]
    return [c - max((o for j, o in enumerate(coords) if j != i), default=-math.inf) for i, c in enumerate(coords)]


def direction_angle(p_ref: Sequence[float], p: Sequence[float]) -> float:
    """Image-plane angle (rad, CCW from image right) of the step from ``p_ref`` to ``p``."""
    up = p[0] - p_ref[0]
    right = -(p[1] - p_ref[1])
    return math.atan2(up, right)


def sector_score(p_ref: Sequence[float], p: Sequence[float], direction: str) -> float:
    """Signed angle (rad) of ``p`` into the ``direction`` sector around ``p_ref``: > 0 inside."""
    centre = math.radians(SECTORS[direction])
    diff = (direction_angle(p_ref, p) - centre + math.pi) % (2 * math.pi) - math.pi
    return SECTOR_HALF_WIDTH - abs(diff)


def nearest_scores(p_ref: Sequence[float], positions: Sequence[Sequence[float]]) -> list[float]:
    """Per candidate: how much nearer (m) to ``p_ref`` it is than every other candidate."""
    d = [math.hypot(p[0] - p_ref[0], p[1] - p_ref[1]) for p in positions]
    return [min((o for j, o in enumerate(d) if j != i), default=math.inf) - di for i, di in enumerate(d)]


def where_scores(where: Where, positions: Sequence[Sequence[float]], p_ref: Sequence[float] | None,
                 workspace: Workspace2D = DEFAULT_WORKSPACE) -> list[float]:
    """The spatial predicate's signed score for each candidate position (> 0: satisfies it)."""
    if isinstance(where, Cell):
        return [cell_score(p, where, workspace) for p in positions]
    if isinstance(where, Extreme):
        return extreme_scores(positions, where.side)
    assert p_ref is not None
    if where.direction == "nearest":
        return nearest_scores(p_ref, positions)
    if where.direction == "farthest":
        return farthest_scores(p_ref, positions)
    return [sector_score(p_ref, p, where.direction) for p in positions]


# --- what only people say: resolve reads these, the generator writes none ---------------------

ROBOT_BASE = (0.0, 0.0)  # base frame origin: "closest to me" / "to the robot" (the speaker stands at the robot)


def farthest_scores(p_ref: Sequence[float], positions: Sequence[Sequence[float]]) -> list[float]:
    """Per candidate: how much farther (m) from ``p_ref`` it is than every other candidate."""
    d = [math.hypot(p[0] - p_ref[0], p[1] - p_ref[1]) for p in positions]
    return [di - max((o for j, o in enumerate(d) if j != i), default=-math.inf) for i, di in enumerate(d)]


def ordinal_scores(positions: Sequence[Sequence[float]], side: str, rank: int) -> list[float]:
    """Per candidate: > 0 for the rank-th from ``side`` (its gap (m) to its neighbours in that order), else < 0."""
    coords = [_side_coord(p, side) for p in positions]
    order = sorted(range(len(coords)), key=lambda i: -coords[i])
    out = [-math.inf] * len(coords)
    if rank <= len(order):
        i = order[rank - 1]
        before = coords[order[rank - 2]] - coords[i] if rank >= 2 else math.inf
        after = coords[i] - coords[order[rank]] if rank < len(order) else math.inf
        out[i] = min(before, after)  # 0 when tied with a neighbour: no rank-th then
    return out


def size_of(name: str, measure: str) -> float:
    """The catalog object's volume (m^3), height (m) or length (m: its longest side seen from above, as it stands
    on the table)."""
    obj = catalog.get(name)
    if measure == "height":
        return obj.height
    if measure == "length":
        return length_of(name)
    r = obj.size[0]
    if obj.geometry == "box":
        return obj.size[0] * obj.size[1] * obj.size[2]
    if obj.geometry == "cylinder":
        return math.pi * r * r * obj.size[1]
    if obj.geometry == "sphere":
        return 4 / 3 * math.pi * r ** 3
    return math.pi * r * r * (obj.size[1] + 4 / 3 * r)  # capsule


def length_of(name: str) -> float:
    """The catalog object's longest extent seen from above (m), as it stands on the table (a capsule lies on its
    side)."""
    obj = catalog.get(name)
    r = obj.size[0]
    if obj.geometry == "box":
        return max(obj.size[0], obj.size[1])
    if obj.geometry in ("cylinder", "sphere"):
        return 2 * r
    return obj.size[1] + 2 * r  # capsule


def middle_scores(positions: Sequence[Sequence[float]]) -> list[float]:
    """Of three candidates, per candidate: > 0 for the one that lies between the other two (the margin of
    ``between_scores`` against them); -inf for every one when there are not three."""
    if len(positions) != 3:
        return [-math.inf] * len(positions)
    out = []
    for i, p in enumerate(positions):
        a, b = (q for j, q in enumerate(positions) if j != i)
        out.append(between_scores(a, b, [p])[0])
    return out


def superlative_scores(names: Sequence[str], where: Superlative) -> list[float]:
    """Per candidate: how much more (or less) of the measure it has than every other candidate."""
    sign = 1.0 if where.most else -1.0
    v = [sign * size_of(n, where.measure) for n in names]
    return [vi - max((o for j, o in enumerate(v) if j != i), default=-math.inf) for i, vi in enumerate(v)]


def between_scores(p_a: Sequence[float], p_b: Sequence[float], positions: Sequence[Sequence[float]]) -> list[float]:
    """Per candidate: > 0 when it lies beside the segment a-b (its projection inside it, its distance from it under
    half its length) and its detour a -> it -> b is shorter than every other candidate's; the smallest margin (m)."""
    ab = math.hypot(p_b[0] - p_a[0], p_b[1] - p_a[1])
    inside, detour = [], []
    for p in positions:
        pa, pb = math.hypot(p[0] - p_a[0], p[1] - p_a[1]), math.hypot(p[0] - p_b[0], p[1] - p_b[1])
        t = ((p[0] - p_a[0]) * (p_b[0] - p_a[0]) + (p[1] - p_a[1]) * (p_b[1] - p_a[1])) / max(ab, 1e-9)
        lateral = math.sqrt(max(pa * pa - t * t, 0.0))
        inside.append(min(t, ab - t, ab / 2 - lateral))
        detour.append(pa + pb - ab)
    return [min(inside[i], min((o for j, o in enumerate(detour) if j != i), default=math.inf) - detour[i])
            for i in range(len(positions))]



# --- resolving against a scene ----------------------------------------------------------------


def _scene_summary(objects: Sequence[SceneObject]) -> str:
    """E.g. "the scene holds: mustard bottle x3, red cup, green cup, sponge"."""
    names_by_category: dict[str, set[str]] = {}
    for o in objects:
        names_by_category.setdefault(catalog.get(o.name).category, set()).add(o.name)
    counts: dict[str, int] = {}
    for o in objects:
        obj = catalog.get(o.name)
        label = obj.category if len(names_by_category[obj.category]) == 1 else f"{obj.colour} {obj.category}"
        counts[label] = counts.get(label, 0) + 1
    if not counts:
        return "the scene is empty"
    return "the scene holds: " + ", ".join(f"{k} x{n}" if n > 1 else k for k, n in sorted(counts.items()))


def _references(query: Query, objects: Sequence[SceneObject]) -> list[SceneObject]:
    if isinstance(query.where, Relation):
        return [_reference(query.where.reference, objects)]
    if isinstance(query.where, Between):
        return _between_references(query.where, objects)
    return []


def _between_references(where: Between, objects: Sequence[SceneObject]) -> list[SceneObject]:
    """The two references of "between": each by its noun and place, or (a pair) the only two its noun names."""
    if where.pair:
        matches = _matching(where.first, objects)
        if len(matches) != 2:
            raise OgrgError(f"'{where.text()}' needs two {where.first.text()}s; the scene has {len(matches)} "
                            f"({_scene_summary(objects)})")
        return matches
    return [_placed_reference(where.first, where.first_at, objects),
            _placed_reference(where.second, where.second_at, objects)]


def _placed_reference(ref: Noun, place: RefPlace | None, objects: Sequence[SceneObject]) -> SceneObject:
    """The one object ``ref`` names at ``place`` (as a target there would be read); OgrgError where none or
    several do."""
    if place is None:
        return _reference(ref, objects)
    matches = _matching(ref, objects)
    wording = Query(ref, place).text()
    values = _place_scores(place, matches, objects, DEFAULT_WORKSPACE) if matches else []
    chosen = [o for o, v in zip(matches, values) if v > 0]
    if len(chosen) != 1:
        raise OgrgError(f"{len(chosen)} objects match the reference '{wording}'; name it so that only one matches "
                        f"({_scene_summary(objects)})")
    return chosen[0]


def _widened(noun: Noun) -> list[Noun]:
    """"the block" where the scene has only wooden blocks: the categories whose last word the noun's category is
    ("block" -> "wooden block"). Read only where nothing matches the category itself, so it never picks among
    objects that do, and by a superlative, which compares all that its head names."""
    return [dataclasses.replace(noun, category=c) for c in widened_categories(noun)]


def widened_categories(noun: Noun) -> list[str]:
    """The categories whose last word the noun's category is ("block" -> ["wooden block"])."""
    if noun.category is None:
        return []
    return [c for c in sorted({o.category for o in catalog.CATALOG}) if c.endswith(" " + noun.category)]


def _matching(noun: Noun, objects: Sequence[SceneObject]) -> list[SceneObject]:
    """The objects ``noun`` names, or (where none) those a wider reading of its category names."""
    matches = [o for o in objects if noun.matches(o.name)]
    if not matches:
        matches = [o for o in objects if any(n.matches(o.name) for n in _widened(noun))]
    return matches


def _reference(ref: Noun, objects: Sequence[SceneObject]) -> SceneObject:
    matches = _matching(ref, objects)
    if not matches:
        raise OgrgError(f"no {ref.text()} in the scene to relate to ({_scene_summary(objects)})")
    if len(matches) > 1:
        raise OgrgError(f"{len(matches)} objects match the reference 'the {ref.text()}'; "
                        "name it by colour or category so that only one matches")
    return matches[0]


def candidates(query: Query, objects: Sequence[SceneObject]) -> tuple[list[SceneObject], SceneObject | None]:
    """The objects the noun selects (never a reference), and the (first) reference object."""
    refs = _references(query, objects)
    if len(refs) == 2 and refs[0] is refs[1]:
        raise OgrgError("'between' needs two different objects, e.g. 'the cup between the sponge and the apple'")
    others = [o for o in objects if all(o is not r for r in refs)]
    cands = _matching(query.noun, others)
    if isinstance(query.where, Superlative):  # "the biggest block": the wooden block is compared too
        cands += [o for o in others if o not in cands and any(n.matches(o.name) for n in _widened(query.noun))]
    return cands, (refs[0] if refs else None)


def spoken_scores(where: Spoken, cands: Sequence[SceneObject], objects: Sequence[SceneObject]) -> list[float]:
    """The signed score of each candidate for what only people say (> 0: satisfies it)."""
    positions = [o.position for o in cands]
    if isinstance(where, FromRobot):
        return (nearest_scores if where.nearest else farthest_scores)(ROBOT_BASE, positions)
    if isinstance(where, Ordinal):
        return ordinal_scores(positions, where.side, where.rank)
    if isinstance(where, Superlative):
        return superlative_scores([o.name for o in cands], where)
    if isinstance(where, Middle):
        return middle_scores(positions)
    a, b = _between_references(where, objects)
    return between_scores(a.position, b.position, positions)


def scores(query: Query, objects: Sequence[SceneObject],
           workspace: Workspace2D = DEFAULT_WORKSPACE) -> tuple[list[SceneObject], list[float]]:
    """Candidates and their spatial scores (> 0: satisfies the query; +inf without a position)."""
    cands, ref = candidates(query, objects)
    if query.where is None:
        return cands, [math.inf] * len(cands)
    if isinstance(query.where, Relation):
        assert ref is not None
        return cands, where_scores(query.where, [o.position for o in cands], ref.position, workspace)
    return cands, _place_scores(query.where, cands, objects, workspace)


def _place_scores(where: Cell | Extreme | Spoken, cands: Sequence[SceneObject], objects: Sequence[SceneObject],
                  workspace: Workspace2D) -> list[float]:
    """Each candidate's score for a place that needs no reference object (or, for "between", finds its own)."""
    if isinstance(where, (FromRobot, Ordinal, Superlative, Between, Middle)):
        return spoken_scores(where, cands, objects)
    values = where_scores(where, [o.position for o in cands], None, workspace)
    side = _bare_side(where)
    if side is not None and len(cands) > 1 and max(values) <= 0:
        # "the mug on the right" where no cup stands in the right column: of several, the rightmost, if it is
        # clearly so (one cup on the left is not "the cup on the right": that stays refused).
        values = [v - SIDE_FALLBACK_GAP for v in extreme_scores([o.position for o in cands], side)]
    return values


SIDE_FALLBACK_GAP = 0.03  # m: "the cup on the right" read as the rightmost only when it stands this clear of the next


def _bare_side(where: Where | Spoken) -> str | None:
    """The side of a bare column or row on that side ("on the left", "at the top"); None for anything else."""
    if not isinstance(where, Cell) or (where.row is None) == (where.col is None):
        return None
    side = where.col if where.row is None else where.row
    return side if side in SIDES else None


def resolve(text: str, objects: Sequence[SceneObject], workspace: Workspace2D = DEFAULT_WORKSPACE) -> int:
    """The instance id of the ONE object ``text`` names among ``objects``; OgrgError otherwise."""
    query = parse(text)
    cands, s = scores(query, objects, workspace)
    noun = f"{query.noun.text()}"
    if not cands:
        other = " other than the reference" if any(query.noun.matches(o.name) for o in objects) else ""
        raise OgrgError(f"no {noun}{other} in the scene ({_scene_summary(objects)})")
    chosen = [o for o, v in zip(cands, s) if v > 0]
    if not chosen and isinstance(query.where, (Superlative, Ordinal)) and sum(v == 0 for v in s) > 1:
        raise OgrgError(f"{sum(v == 0 for v in s)} objects tie for '{query.text()}'; "
                        "add a colour, position or a reference object")
    if not chosen:
        raise OgrgError(f"no {query.text().removeprefix('the ')} ({_scene_summary(objects)})")
    if len(chosen) > 1:
        raise OgrgError(f"{len(chosen)} objects match '{query.text()}'; add a colour, position or a reference object")
    return chosen[0].instance_id


