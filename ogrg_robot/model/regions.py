"""The regions of a noun's mask as candidate objects, measured from depth, and scored by what the query says.

The grounder's geometric step (``inference.OGRGGrounder._ground_geometric``) asks the network for a noun, cuts
its thresholded mask into connected regions and hands them here: ``objects_in`` turns a region into the objects
it covers (two touching boxes of the same kind light up as one region: it is cut in two when its area is that of
two), ``fit_scores`` scores each candidate by the language's own predicates (``language.spatial``), and
``region_measure`` gives a superlative its height and size from the region's depth points in the base frame
(the network says what an object is, not how big it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.cluster.vq import kmeans2

from ogrg_robot.grasp.geometric import TABLE_TOLERANCE, ObjectPoints, mask_position, pixels_to_base
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.language import spatial
from ogrg_robot.language.query import (
    Between,
    Cell,
    Extreme,
    FromRobot,
    Middle,
    Ordinal,
    Query,
    Relation,
    Superlative,
)
from ogrg_robot.sim import catalog

TOP_QUANTILE = 0.95  # of a region's heights: its top, above the few points that bleed past its edge
FOOTPRINT_CELL = 0.004  # m: a region's footprint is the area of the cells of this side its points fall in
# A region whose footprint is under this share of the catalog's smallest object's (seen from above) is a speck of
# a neighbour the network half-lit, not a candidate.
SPECK_SHARE = 0.5
# One object's region covers about this share of its category's footprint (0.8 to 1.3 on the phrasing set's
# scenes; two touching sugar boxes or cups 2.2 and 2.3): a region holds round(footprint / (this x one)) objects.
ONE_OBJECT_SHARE = 1.1


@dataclass(frozen=True)
class Region:
    """A candidate object: a region of one text's thresholded mask (or a part of one)."""

    mask: np.ndarray  # (H, W) bool
    score: np.ndarray  # its text's probability map
    position: tuple[float, float]  # base-frame (x, y): mask_position
    surety: float  # the mean probability over it


def top_view(name: str) -> float:
    """The catalog object's area (m^2) seen from above, as it stands on the table."""
    obj = catalog.get(name)
    r = obj.size[0]
    if obj.geometry == "box":
        return obj.size[0] * obj.size[1]
    if obj.geometry in ("cylinder", "sphere"):
        return math.pi * r * r
    return 2 * r * obj.size[1] + math.pi * r * r  # a capsule lies on its side


@cache
def category_view(category: str | None) -> float:
    """The largest top view among the catalog's objects of ``category`` (of all objects for None)."""
    return max(top_view(o.name) for o in catalog.CATALOG if category is None or o.category == category)


def smallest_view() -> float:
    return min(top_view(o.name) for o in catalog.CATALOG)


def footprint(points: np.ndarray, table_z: float) -> float:
    """The area (m^2) of the table that base-frame ``points`` above it cover, seen from above (an object's
    visible sides fall inside its top view)."""
    above = points[points[:, 2] > table_z + TABLE_TOLERANCE][:, :2]
    return len(np.unique(np.floor(above / FOOTPRINT_CELL).astype(np.int64), axis=0)) * FOOTPRINT_CELL ** 2


def objects_in(frame: RGBDFrame, mask: np.ndarray, score: np.ndarray, category: str | None,
               table_z: float) -> list[Region]:
    """The candidate objects a region covers: none for a speck, one, or (a region of one category as large as
    several of its objects) that many parts, cut by k-means on its pixels."""
    area = footprint(ObjectPoints(frame, mask).points, table_z)
    if area < SPECK_SHARE * smallest_view():
        return []
    count = max(1, round(area / (ONE_OBJECT_SHARE * category_view(category)))) if category is not None else 1
    vs, us = np.nonzero(mask)
    parts = [mask]
    if count > 1 and len(vs) >= 2 * count:
        _, label = kmeans2(np.column_stack([us, vs]).astype(np.float64), count, seed=0, minit="++")
        parts = []
        for k in range(count):
            part = np.zeros_like(mask)
            part[vs[label == k], us[label == k]] = True
            parts.append(part)
    out = []
    for part in parts:
        p = mask_position(frame, part)
        if p is not None:
            out.append(Region(part, score, (float(p[0]), float(p[1])), float(score[part].mean())))
    return out


def table_height(frame: RGBDFrame) -> float:
    """The table's base-frame z: the median height of the frame's points (the table fills most of the view)."""
    vs, us = np.nonzero(np.isfinite(frame.depth) & (frame.depth > 0))
    points = pixels_to_base(frame, us.astype(np.float64), vs.astype(np.float64), frame.depth[vs, us])
    return float(np.median(points[:, 2]))


def region_measure(frame: RGBDFrame, mask: np.ndarray, measure: str, table_z: float) -> float:
    """A region's height (m, its top above the table) or size (its footprint's area x its height, m^3), from its
    depth points in the base frame."""
    points = ObjectPoints(frame, mask).points
    if not len(points):
        return 0.0
    if measure == "length":
        return region_length(points, table_z)
    height = max(float(np.quantile(points[:, 2], TOP_QUANTILE)) - table_z, 0.0)
    return height if measure == "height" else footprint(points, table_z) * height


def region_length(points: np.ndarray, table_z: float) -> float:
    """A region's longest extent seen from above (m): the spread of its points above the table along their main
    axis, between the quantiles that leave out the few points bleeding past its edge."""
    above = points[points[:, 2] > table_z + TABLE_TOLERANCE][:, :2]
    if len(above) < 2:
        return 0.0
    centred = above - above.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    along = centred @ axis
    return float(np.quantile(along, TOP_QUANTILE) - np.quantile(along, 1 - TOP_QUANTILE))


def fit_scores(query: Query, found: list[Region], p_refs: list[tuple[float, float]], frame: RGBDFrame,
               table_z: float) -> list[float] | None:
    """Each candidate's score for the query's position or relation (> 0: fits it), by the language's own
    predicates; the surety of each when the query says none. None: no candidate can fit ("the third cup" of two)."""
    where, positions = query.where, [c.position for c in found]
    if where is None:
        return [c.surety for c in found]
    if isinstance(where, (Cell, Extreme)):
        return spatial.where_scores(where, positions, None)
    if isinstance(where, Relation):
        return spatial.where_scores(where, positions, p_refs[0])
    if isinstance(where, FromRobot):
        return (spatial.nearest_scores if where.nearest else spatial.farthest_scores)(spatial.ROBOT_BASE, positions)
    if isinstance(where, Between):
        return spatial.between_scores(p_refs[0], p_refs[1], positions)
    if isinstance(where, Middle):  # of three candidates, the one between the other two
        return spatial.middle_scores(positions) if len(found) == 3 else None
    if isinstance(where, Ordinal):
        fits = spatial.ordinal_scores(positions, where.side, where.rank)
        return None if max(fits) == -math.inf else fits
    assert isinstance(where, Superlative)
    sign = 1.0 if where.most else -1.0
    v = [sign * region_measure(frame, c.mask, where.measure, table_z) for c in found]
    return [vi - max((o for j, o in enumerate(v) if j != i), default=-math.inf) for i, vi in enumerate(v)]


def placed(where: Between) -> bool:
    """A "between" whose references are placed ("the orange on the right") or a pair ("the two oranges"): each
    reference is picked among its noun's regions, not as its likeliest region."""
    return where.pair or where.first_at is not None or where.second_at is not None


def pick_references(where: Between, found: list[list[Region]], frame: RGBDFrame,
                    table_z: float) -> list[Region] | None:
    """The two references of a placed "between" among each one's candidate regions (``found``, one list per
    reference): a pair's two regions (None unless its noun lights exactly two), or each the region its place
    names. None where a reference finds nothing."""
    if where.pair:
        return found[0] if len(found[0]) == 2 else None
    picked: list[Region] = []
    for noun, place, regions in ((where.first, where.first_at, found[0]), (where.second, where.second_at, found[1])):
        others = [r for r in regions if not any(same_object(r, p) for p in picked)]  # "the one on the right": another
        best = _placed_region(Query(noun, place), others, frame, table_z)
        if best is None:
            return None
        picked.append(best)
    return picked


def same_object(a: Region, b: Region) -> bool:
    """Two regions cover one object (most of the smaller lies in the other)."""
    return 2 * int((a.mask & b.mask).sum()) >= min(int(a.mask.sum()), int(b.mask.sum()))


def _placed_region(query: Query, found: list[Region], frame: RGBDFrame, table_z: float) -> Region | None:
    """The region ``query`` (a noun and its place, or none: the surest) names among ``found``."""
    if not found:
        return None
    fits = fit_scores(query, found, [], frame, table_z)
    return None if fits is None else found[int(np.argmax(fits))]
