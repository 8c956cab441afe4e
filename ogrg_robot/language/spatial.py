"""Spatial meaning: one definition of every predicate, used to resolve instructions (margin 0) and to generate them."""

from __future__ import annotations

import math
from typing import Sequence

from ogrg_robot.errors import OgrgError
from ogrg_robot.language.parse import parse
from ogrg_robot.language.query import DEFAULT_WORKSPACE, Cell, Extreme, Query, Relation, Where, Workspace2D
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
    return [sector_score(p_ref, p, where.direction) for p in positions]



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


def _reference(query: Query, objects: Sequence[SceneObject]) -> SceneObject | None:
    if not isinstance(query.where, Relation):
        return None
    ref = query.where.reference
    matches = [o for o in objects if ref.matches(o.name)]
    if not matches:
        raise OgrgError(f"no {ref.text()} in the scene to relate to ({_scene_summary(objects)})")
    if len(matches) > 1:
        raise OgrgError(f"{len(matches)} objects match the reference 'the {ref.text()}'; "
                        "name it by colour or category so that only one matches")
    return matches[0]


def candidates(query: Query, objects: Sequence[SceneObject]) -> tuple[list[SceneObject], SceneObject | None]:
    """The objects the noun selects (never the reference), and the reference object."""
    ref = _reference(query, objects)
    return [o for o in objects if query.noun.matches(o.name) and o is not ref], ref


def scores(query: Query, objects: Sequence[SceneObject],
           workspace: Workspace2D = DEFAULT_WORKSPACE) -> tuple[list[SceneObject], list[float]]:
    """Candidates and their spatial scores (> 0: satisfies the query; +inf without a position)."""
    cands, ref = candidates(query, objects)
    if query.where is None:
        return cands, [math.inf] * len(cands)
    p_ref = ref.position if ref is not None else None
    return cands, where_scores(query.where, [o.position for o in cands], p_ref, workspace)


def resolve(text: str, objects: Sequence[SceneObject], workspace: Workspace2D = DEFAULT_WORKSPACE) -> int:
    """The instance id of the ONE object ``text`` names among ``objects``; OgrgError otherwise."""
    query = parse(text)
    cands, s = scores(query, objects, workspace)
    noun = f"{query.noun.text()}"
    if not cands:
        other = " other than the reference" if any(query.noun.matches(o.name) for o in objects) else ""
        raise OgrgError(f"no {noun}{other} in the scene ({_scene_summary(objects)})")
    chosen = [o for o, v in zip(cands, s) if v > 0]
    if not chosen:
        raise OgrgError(f"no {query.text().removeprefix('the ')} ({_scene_summary(objects)})")
    if len(chosen) > 1:
        raise OgrgError(f"{len(chosen)} objects match '{query.text()}'; add a colour, position or a reference object")
    return chosen[0].instance_id


