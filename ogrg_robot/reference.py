"""The reference meaning of positions and relations, for scoring: written apart from the language package.

Evaluation needs answers that the grounder cannot share its mistakes with, so this module defines, from
object centres alone, what each position and relation word means, and says how clear each answer is. No
grounder, model or language module imports it, and it imports none of them (tests/test_reference_relations.py
checks both); it agrees with the generator wherever an answer is clear.

Frame: the robot's base frame, metres. +x points away from the robot (the camera image's top, "far",
"behind"), +y to the robot's left (the image's left). Only an object's centre (x, y) counts.

- Cells: the workspace (``sim.spec.WORKSPACE_X`` x ``WORKSPACE_Y``) is cut into thirds along each axis:
  rows top / middle / bottom (x high to low), columns left / center / right (y high to low); points beyond
  the workspace belong to the outer cell. The margin is the distance to the nearest cut.
- Ranks: counted from a side among the candidates: from the left = by y, highest first; right = lowest y
  first; top = highest x first; bottom = lowest x first. The margin is the gap to the neighbours in that order.
- Directions: the step from the reference's centre to the target's, as drawn on the image (up = +x,
  right = -y), falls in one of 8 sectors of 45 degrees centred on right, upper_right, above, upper_left,
  left, lower_left, below, lower_right. The margin is the angle to the sector's nearer edge.
- Nearest: the candidate at the smallest distance from the reference; the margin is how much nearer it is
  than the runner-up.

An answer is clear when its margin is at least the caller's; ``Unclear`` is raised otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y

Point = tuple[float, float]

DIRECTIONS = ("right", "upper_right", "above", "upper_left", "left", "lower_left", "below", "lower_right")
SIDES = ("left", "right", "top", "bottom")
CELL_ROWS = ("top", "middle", "bottom")
CELL_COLUMNS = ("left", "center", "right")
# Default margins for a clear answer.
POSITION_MARGIN = 0.015  # m from a cell's cut
RANK_GAP = 0.03  # m between neighbours counted from a side
ANGLE_MARGIN = math.radians(7.5)  # from a sector's edge
NEAREST_GAP = 0.03  # m between the nearest and the runner-up


class Unclear(ValueError):
    """The answer is within the margin of another one: no reference answer."""


@dataclass(frozen=True)
class Placed:
    """An object as the reference sees it: its catalog name and centre."""

    name: str
    x: float
    y: float


def _third(value: float, lo: float, hi: float) -> tuple[int, float]:
    """(0 low, 1 middle, 2 high third of [lo, hi] that ``value`` is in; distance to the nearest cut)."""
    a, b = lo + (hi - lo) / 3, lo + 2 * (hi - lo) / 3
    index = 0 if value < a else (1 if value < b else 2)
    return index, min(abs(value - a), abs(value - b))


def cell(p: Point) -> tuple[str, str, float]:
    """(row, column, margin in m) of point ``p``."""
    r, r_margin = _third(p[0], *WORKSPACE_X)
    c, c_margin = _third(p[1], *WORKSPACE_Y)
    return CELL_ROWS[2 - r], CELL_COLUMNS[2 - c], min(r_margin, c_margin)


def _toward(p: Point, side: str) -> float:
    """How far ``p`` lies towards ``side``."""
    return {"left": p[1], "right": -p[1], "top": p[0], "bottom": -p[0]}[side]


def ranked(points: Sequence[Point], side: str, rank: int) -> tuple[int, float]:
    """(index of the ``rank``-th point counted from ``side``, 1 = the outermost; gap to its neighbours in m)."""
    if side not in SIDES:
        raise ValueError(f"unknown side '{side}'; expected one of {SIDES}")
    if not 1 <= rank <= len(points):
        raise ValueError(f"rank {rank} of {len(points)} points")
    along = [_toward(p, side) for p in points]
    order = sorted(range(len(points)), key=lambda i: -along[i])
    i = order[rank - 1]
    gaps = [along[order[rank - 2]] - along[i]] if rank > 1 else []
    gaps += [along[i] - along[order[rank]]] if rank < len(order) else []
    return i, min(gaps, default=math.inf)


def direction(p_ref: Point, p: Point) -> tuple[str, float]:
    """(the sector the step from ``p_ref`` to ``p`` falls in; angle in rad to the sector's nearer edge)."""
    angle = math.degrees(math.atan2(p[0] - p_ref[0], -(p[1] - p_ref[1])))  # image up = +x, right = -y
    k = round(angle / 45.0) % 8
    off = abs((angle - 45.0 * k + 180.0) % 360.0 - 180.0)  # degrees from the sector's centre
    return DIRECTIONS[k], math.radians(22.5 - off)


def nearest(p_ref: Point, points: Sequence[Point]) -> tuple[int, float]:
    """(index of the point nearest ``p_ref``; how much nearer in m it is than the runner-up)."""
    d = [math.dist(p_ref, p) for p in points]
    order = sorted(range(len(points)), key=d.__getitem__)
    return order[0], (d[order[1]] - d[order[0]]) if len(order) > 1 else math.inf


# --- answers: which candidate a position or relation names, or Unclear ---------------------------


def in_cell(points: Sequence[Point], row: str | None, col: str | None, margin: float = POSITION_MARGIN) -> int:
    """The one point in the cell (row None: the whole column; col None: the whole row)."""
    inside = []
    for i, p in enumerate(points):
        r, c, m = cell(p)
        if m < margin:
            raise Unclear(f"point {i} lies {m:.3f} m from a cell's cut")
        if (row is None or r == row) and (col is None or c == col):
            inside.append(i)
    if len(inside) != 1:
        raise Unclear(f"{len(inside)} points in cell ({row}, {col})")
    return inside[0]


def in_direction(p_ref: Point, points: Sequence[Point], sector: str, margin: float = ANGLE_MARGIN) -> int:
    """The one point in ``sector`` from ``p_ref``."""
    inside = []
    for i, p in enumerate(points):
        s, m = direction(p_ref, p)
        if m < margin:
            raise Unclear(f"point {i} lies {math.degrees(m):.1f} degrees from a sector's edge")
        if s == sector:
            inside.append(i)
    if len(inside) != 1:
        raise Unclear(f"{len(inside)} points {sector} of the reference")
    return inside[0]


def clear_rank(points: Sequence[Point], side: str, rank: int, gap: float = RANK_GAP) -> int:
    i, g = ranked(points, side, rank)
    if g < gap:
        raise Unclear(f"number {rank} from the {side} is {g:.3f} m from its neighbour")
    return i


def clear_nearest(p_ref: Point, points: Sequence[Point], gap: float = NEAREST_GAP) -> int:
    i, g = nearest(p_ref, points)
    if g < gap:
        raise Unclear(f"the nearest point is {g:.3f} m nearer than the runner-up")
    return i


def target_index(objects: Sequence[Placed], name: str, side: str | None = None, rank: int | None = None,
                 sector: str | None = None, of: str | None = None) -> int:
    """The index among ``objects`` of the one named ``name``: alone, the ``rank``-th from ``side``, or the one in
    ``sector`` ("below", ...) of the one object named ``of``. Unclear where that is within the default margins."""
    same = [i for i, o in enumerate(objects) if o.name == name]
    if not same:
        raise Unclear(f"no {name} among the objects")
    points = [(objects[i].x, objects[i].y) for i in same]
    if side is not None:
        return same[clear_rank(points, side, rank or 1)]
    if sector is not None:
        refs = [o for o in objects if o.name == of]
        if len(refs) != 1:
            raise Unclear(f"{len(refs)} objects named {of} to relate to")
        return same[in_direction((refs[0].x, refs[0].y), points, sector)]
    if len(same) > 1:
        raise Unclear(f"{len(same)} objects are named {name}: say which, by side and rank or by a sector")
    return same[0]
