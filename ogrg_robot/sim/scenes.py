"""Scene sampling: which catalog objects go where, deterministic for a random generator's state.

Placement keeps every object's footprint inside WORKSPACE_X x WORKSPACE_Y and apart from the
others, with room for the gripper's fingers. A footprint is the object's outline on the table
in its resting pose and yaw (a rectangle for a box, a disc for a cylinder or sphere, a stadium
for a capsule lying down). Two footprints are at least ``MIN_GAP`` apart, and every object
keeps a free finger strip: the band the open fingers come down in (the Panda hand's, from
pybullet_data's panda.urdf: outer faces 7 cm from the centre, 3 cm wide, plus 5 mm), across
its narrow axis, or, for a round or square object that the gripper may take from any side, at
one at least of 12 directions 15 degrees apart. The geometric grasp looks for that direction.

Objects that are dropped (``drop_height`` > 0) land near their planned pose, on some face and
turned: their footprints get DROP_SLACK of extra room; where that does not fit (three long
boxes and more), the spacing at rest is used. Nothing more can be promised of a drop: a
dropped scene may end up touching, as the paper's drops do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y, PlacedObject, SceneSpec

MIN_GAP = 0.01  # m between footprints
FINGER_REACH = 0.075  # m from the grasp centre: the open Panda fingers' outer faces (0.07) + 5 mm
FINGER_HALF_WIDTH = 0.02  # m: half a finger's width (0.015) + 5 mm, along the object's long axis
ROUND_DIRECTIONS = 12  # closing directions tried for round or square objects
DROP_HEIGHT = 0.03  # m: the grasp protocol's "dropped at random"
DROP_SLACK = 0.01  # m added around dropped objects, which land near, not at, their planned pose
PLACEMENT_TRIES = 100  # random positions tried per object
SCENE_TRIES = 100  # fresh starts before giving up on a scene
DROPPED_SCENE_TRIES = 3  # ... with the extra room for a drop, before falling back to the spacing at rest
DISTRACTOR_DRAWS = 10  # grasp-protocol scenes: distractor sets tried before giving up

DEMO_INSTRUCTION = "pass the mustard bottle below the sponge"

Point = tuple[float, float]


# --- footprints: a convex core (point, segment or rectangle) grown by a radius ---------------


@dataclass(frozen=True)
class Shape:
    core: tuple[Point, ...]  # 1 point, 2 (segment) or 4 (rectangle) vertices, base frame x, y
    radius: float = 0.0
    centre: Point = (0.0, 0.0)  # the object's centre, for the quick bounding-circle test

    @property
    def bound(self) -> float:
        """Radius of a circle about ``centre`` holding the whole shape."""
        cx, cy = self.centre
        return max(math.hypot(x - cx, y - cy) for x, y in self.core) + self.radius

    def moved(self, x: float, y: float, yaw: float) -> "Shape":
        c, s = math.cos(yaw), math.sin(yaw)
        core = tuple((x + c * px - s * py, y + s * px + c * py) for px, py in self.core)
        return Shape(core, self.radius, (x, y))

    def extent(self) -> tuple[float, float, float, float]:
        xs, ys = [p[0] for p in self.core], [p[1] for p in self.core]
        r = self.radius
        return min(xs) - r, max(xs) + r, min(ys) - r, max(ys) + r


def _rect(half_x: float, half_y: float) -> tuple[Point, ...]:
    return ((-half_x, -half_y), (half_x, -half_y), (half_x, half_y), (-half_x, half_y))


def _edges(core: tuple[Point, ...]) -> list[tuple[Point, Point]]:
    if len(core) == 1:
        return [(core[0], core[0])]
    if len(core) == 2:
        return [(core[0], core[1])]
    return [(core[i], core[(i + 1) % len(core)]) for i in range(len(core))]


def _point_segment(p: Point, a: Point, b: Point) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def _cores_overlap(A: tuple[Point, ...], B: tuple[Point, ...]) -> bool:
    """Separating-axis test for convex cores (edge normals and directions of both)."""
    axes = []
    for a, b in _edges(A) + _edges(B):
        dx, dy = b[0] - a[0], b[1] - a[1]
        if dx or dy:
            axes += [(dx, dy), (-dy, dx)]
    if not axes:
        return A[0] == B[0]
    for ux, uy in axes:
        pa = [x * ux + y * uy for x, y in A]
        pb = [x * ux + y * uy for x, y in B]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True


def shape_distance(a: Shape, b: Shape) -> float:
    """Distance (m) between two shapes' outlines; < 0 where they overlap (-inf where their cores do)."""
    if _cores_overlap(a.core, b.core):
        return -math.inf
    d = min(
        min(_point_segment(p, *e) for p in a.core for e in _edges(b.core)),
        min(_point_segment(p, *e) for p in b.core for e in _edges(a.core)),
    )
    return d - a.radius - b.radius


def footprint(name: str, dropped: bool = False) -> Shape:
    """The object's outline on the table, about its centre, at yaw 0 (grown by DROP_SLACK if dropped)."""
    obj = catalog.get(name)
    g, size = obj.geometry, obj.size
    slack = DROP_SLACK if dropped else 0.0
    if g == "box":
        return Shape(_rect(size[0] / 2, size[1] / 2), slack)
    if g == "capsule":  # lying on its side, its axis along the object's x
        r, length = size
        return Shape(((-length / 2, 0.0), (length / 2, 0.0)), r + slack)
    return Shape(((0.0, 0.0),), size[0] + slack)  # cylinder, sphere


def closing_directions(name: str) -> list[float]:
    """Yaws (rad, object frame) the fingers may close along: across the narrow side, or any way if round."""
    obj = catalog.get(name)
    g, size = obj.geometry, obj.size
    if g == "capsule":  # across its axis (its axis is x)
        return [math.pi / 2]
    if g == "box" and abs(size[0] - size[1]) > 0.01:  # across the narrow side
        return [0.0 if size[0] < size[1] else math.pi / 2]
    return [k * math.pi / ROUND_DIRECTIONS for k in range(ROUND_DIRECTIONS)]


def _sample_core(core: tuple[Point, ...], step: float = 0.005) -> np.ndarray:
    """Points along the core's outline, ``step`` apart at most."""
    if len(core) == 1:
        return np.array(core, dtype=float)
    pts = []
    for a, b in _edges(core):
        n = max(2, int(math.ceil(math.dist(a, b) / step)) + 1)
        pts.append(np.linspace(a, b, n))
    return np.concatenate(pts)


def footprint_radius(name: str) -> float:
    """Radius (m) of the circle around the object's resting footprint."""
    f = footprint(name)
    return max(math.hypot(x, y) for x, y in f.core) + f.radius


def _rng(rng: np.random.Generator | int) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


@dataclass
class _Placed:
    foot: Shape
    directions: np.ndarray  # (K, 2) unit closing directions in the base frame
    free: np.ndarray  # (K,) bool: no other footprint in the finger strip along that direction
    local_outline: np.ndarray  # (P, 2) points along the footprint's core at yaw 0 (grow by foot.radius)
    yaw: float
    _outline: np.ndarray | None = None

    @property
    def outline(self) -> np.ndarray:
        """(P, 2) points along the footprint's core, in the base frame."""
        if self._outline is None:
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            self._outline = self.local_outline @ np.array([[c, s], [-s, c]]) + np.asarray(self.foot.centre)
        return self._outline

    @property
    def reach(self) -> float:
        return max(self.foot.bound, math.hypot(FINGER_REACH, FINGER_HALF_WIDTH))

    def blocked_by(self, other: "_Placed") -> np.ndarray:
        """(K,) which of this object's finger strips ``other``'s footprint enters."""
        rel = other.outline - np.asarray(self.foot.centre)
        along = np.abs(rel @ self.directions.T)  # (P, K): along the closing direction
        across = np.abs(rel @ np.column_stack([-self.directions[:, 1], self.directions[:, 0]]).T)
        r = other.foot.radius  # grow the strip by the other's radius (a little generous at the corners)
        return np.any((along <= FINGER_REACH + r) & (across <= FINGER_HALF_WIDTH + r), axis=0)


def _try_add(new: _Placed, placed: list[_Placed]) -> bool:
    """Add ``new`` if its footprint keeps its distance and every object keeps a free finger strip."""
    updates: list[tuple[_Placed, np.ndarray]] = []
    free = new.free
    for other in placed:
        d = math.hypot(new.foot.centre[0] - other.foot.centre[0], new.foot.centre[1] - other.foot.centre[1])
        if d >= new.reach + other.reach + MIN_GAP:
            continue  # far apart: no need for the exact tests
        if shape_distance(new.foot, other.foot) < MIN_GAP:
            return False
        free = free & ~new.blocked_by(other)
        other_free = other.free & ~other.blocked_by(new)
        if not free.any() or not other_free.any():
            return False
        updates.append((other, other_free))
    new.free = free
    for other, other_free in updates:
        other.free = other_free
    placed.append(new)
    return True


def _place(rng: np.random.Generator, names: Sequence[str], dropped: bool = False,
           scene_tries: int = SCENE_TRIES) -> list[PlacedObject] | None:
    """Positions and yaws for ``names`` (in that order), apart, inside the workspace; None if none found."""
    order = sorted(range(len(names)), key=lambda i: -footprint_radius(names[i]))  # big ones first
    for _ in range(scene_tries):
        placed: dict[int, tuple[float, float, float]] = {}
        shapes: list[_Placed] = []
        for i in order:
            foot0, closing0 = footprint(names[i], dropped), np.array(closing_directions(names[i]))
            outline0 = _sample_core(foot0.core)
            for _ in range(PLACEMENT_TRIES):
                yaw = float(rng.uniform(-math.pi, math.pi))
                # Draw the centre where the turned footprint lies inside the workspace.
                x_lo, x_hi, y_lo, y_hi = foot0.moved(0.0, 0.0, yaw).extent()
                x_range = (WORKSPACE_X[0] - x_lo, WORKSPACE_X[1] - x_hi)
                y_range = (WORKSPACE_Y[0] - y_lo, WORKSPACE_Y[1] - y_hi)
                if x_range[0] > x_range[1] or y_range[0] > y_range[1]:
                    continue
                x, y = float(rng.uniform(*x_range)), float(rng.uniform(*y_range))
                foot = foot0.moved(x, y, yaw)
                directions = np.column_stack([np.cos(closing0 + yaw), np.sin(closing0 + yaw)])
                new = _Placed(foot, directions, np.ones(len(closing0), bool), outline0, yaw)
                if _try_add(new, shapes):
                    placed[i] = (x, y, yaw)
                    break
            else:
                break  # start the scene again
        if len(placed) == len(names):
            return [PlacedObject(n, *placed[i]) for i, n in enumerate(names)]
    return None


def _cannot_place(names: Sequence[str]) -> OgrgError:
    return OgrgError(f"could not place {len(names)} objects ({', '.join(names)}) apart in the workspace; "
                     "use fewer or smaller objects")


def _pool(names: Sequence[str] | None) -> list[str]:
    if names is None:
        return [o.name for o in catalog.CATALOG]
    pool = list(dict.fromkeys(names))
    for n in pool:
        catalog.get(n)  # an unknown name fails here, with the catalog listed
    return pool


def _choose_names(rng: np.random.Generator, n_objects: int, duplicates: bool | int, pool: list[str]) -> list[str]:
    if isinstance(duplicates, bool):
        groups = []
        if duplicates and n_objects >= 2:  # one object cannot repeat: a 1-object scene has none
            groups.append(int(rng.integers(2, min(3, n_objects) + 1)))
            if n_objects - groups[0] >= 3 and rng.random() < 0.3:
                groups.append(2)  # now and then a second repeated object
    else:
        k = int(duplicates)
        if k > n_objects:
            raise ValueError(f"duplicates={k} is more than n_objects={n_objects}")
        groups = [k] if k >= 2 else []
    distinct = len(groups) + n_objects - sum(groups)
    if distinct > len(pool):
        raise ValueError(f"{distinct} different objects asked for but the pool holds {len(pool)}")
    chosen = [pool[i] for i in rng.choice(len(pool), size=distinct, replace=False)]
    names = []
    for name, count in zip(chosen, groups + [1] * (distinct - len(groups))):
        names += [name] * count
    return [names[i] for i in rng.permutation(len(names))]


def random_scene(rng: np.random.Generator | int, n_objects: int, duplicates: bool | int = False,
                 names: Sequence[str] | None = None, background: int = 0) -> SceneSpec:
    """A scene of ``n_objects`` catalog objects at random, non-overlapping places.

    ``duplicates``: False = all different; True = one object repeated 2-3 times (and now and
    then a second one twice) when ``n_objects`` >= 2; an int k >= 2 = one object exactly k times, the rest different.
    ``names`` limits the draw to those catalog names. Deterministic for the generator's state.
    """
    rng = _rng(rng)
    if n_objects < 1:
        raise ValueError("a scene needs at least one object")
    chosen = _choose_names(rng, n_objects, duplicates, _pool(names))
    objects = _place(rng, chosen)
    if objects is None:
        raise _cannot_place(chosen)
    return SceneSpec(tuple(objects), background=int(background), seed=int(rng.integers(2**31)),
                     tags={"generator": "random_scene"})


def grasp_eval_scene(rng: np.random.Generator | int, name: str, n_objects: int, background: int = 0) -> SceneSpec:
    """The paper's grasp protocol: three identical instances of ``name`` and distinct distractors, dropped.

    ``n_objects`` is 4 or 7 (the paper's settings). The target is one of the three instances,
    named afterwards by a spatial instruction from the settled positions.
    """
    rng = _rng(rng)
    if n_objects not in (4, 7):
        raise ValueError(f"the grasp protocol uses 4 or 7 objects, not {n_objects}")
    catalog.get(name)
    others = [o.name for o in catalog.CATALOG if o.name != name]
    for _ in range(DISTRACTOR_DRAWS):  # three big boxes and big distractors may not fit: draw others
        distractors = [others[i] for i in rng.choice(len(others), size=n_objects - 3, replace=False)]
        names = [name] * 3 + distractors
        names = [names[i] for i in rng.permutation(len(names))]
        # Room for the drop where it fits; else (three long boxes and more) the spacing of objects at rest.
        spacing = "dropped"
        objects = _place(rng, names, dropped=True, scene_tries=DROPPED_SCENE_TRIES)
        if objects is None:
            spacing = "rest"
            objects = _place(rng, names)
        if objects is not None:
            break
    else:
        raise _cannot_place(names)
    return SceneSpec(tuple(objects), background=int(background), seed=int(rng.integers(2**31)),
                     drop_height=DROP_HEIGHT,
                     tags={"generator": "grasp_eval", "target_name": name, "spacing": spacing})


def demo_scene() -> SceneSpec:
    """Three mustard bottles and a sponge: "pass the mustard bottle below the sponge" names one.

    The sponge stands in the upper middle of the workspace; one bottle directly below it
    (towards the robot), one to its lower right, one to its upper left. The first object is
    the right answer.
    """
    objects = (
        PlacedObject("mustard_bottle", 0.43, 0.0, 0.0),  # below the sponge: the answer
        PlacedObject("sponge", 0.58, 0.0, 0.0),
        PlacedObject("mustard_bottle", 0.44, -0.12, 0.3),  # lower right of the sponge
        PlacedObject("mustard_bottle", 0.68, 0.10, -0.4),  # upper left of the sponge
    )
    return SceneSpec(objects, background=0, seed=0,
                     tags={"generator": "demo", "instruction": DEMO_INSTRUCTION, "target_index": 0})


def spec_objects(spec: SceneSpec, first_id: int = 1, table_z: float = 0.0) -> list[SceneObject]:
    """SceneObjects at the spec's planned positions (no simulator), resting on a table whose top is at ``table_z``:
    instance ids first_id, first_id+1, ..."""
    return [
        SceneObject(first_id + i, p.name, (p.x, p.y, table_z + catalog.get(p.name).height / 2))
        for i, p in enumerate(spec.objects)
    ]
