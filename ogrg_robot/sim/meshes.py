"""Meshes that look like their names: a bottle with a neck and cap, a curved banana, hollow cups, cans
with rims, a mug with a handle, bevelled boxes, round fruit.

Each catalog object gets a visual mesh (with texture coordinates, so a label or pattern wraps around
it) and a collision shape made of convex parts: pybullet gives a dynamic body one convex hull per
object (``o``) of an OBJ file, so a hollow cup is a base and a ring of wall pieces, a banana a chain of
hulls along its arc. Meshes keep the primitive's bounding size (a banana's arc and a mug's handle stick
out a little), so scene layouts stay valid and the narrow side still fits the Panda's 8 cm opening.

Frames: the mesh rests as the object rests on the table, z up, centred in z on its height; x, y are
the object's centre (the bounding box's; a mug's cup axis; a banana's centre of mass, on its arc). Meshes are pure functions of the catalog
entry, built with numpy and trimesh, and written once as OBJ files into a cache folder.

``primitive_mesh`` is the catalog primitive itself as a mesh, in pybullet's frame for that primitive
(a capsule along its z axis): the visual of a textured object that keeps its primitive collision shape.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.sim.catalog import CatalogObject

VERSION = 1  # of the cache folder's layout (files are named by a hash of their content)
SEGMENTS = 48  # around each lathe ring


def cache_dir() -> Path:
    path = Path(os.environ.get("OGRG_MESH_CACHE", Path(tempfile.gettempdir()) / f"ogrg-meshes-v{VERSION}"))
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclass(frozen=True)
class Surface:
    """A triangle mesh with one texture coordinate per vertex."""

    vertices: np.ndarray  # (N, 3)
    faces: np.ndarray  # (F, 3)
    uv: np.ndarray  # (N, 2)


@dataclass(frozen=True)
class ObjectMesh:
    """One object's files and geometry at scale 1 (pybullet scales both with ``meshScale``)."""

    visual: Path  # OBJ with texture coordinates and normals
    collision: Path  # OBJ whose objects are the convex parts
    parts: tuple[np.ndarray, ...]  # each convex part's hull vertices (object frame)
    extents: tuple[float, float, float]  # the collision parts' bounding box

    @property
    def points(self) -> np.ndarray:
        """Every collision hull vertex: the lowest one is the object's lowest point."""
        return np.concatenate(self.parts)


# -- builders: rings swept into surfaces ---------------------------------------------------------


def _ring(ra: float, rb: float, exponent: float, n: int = SEGMENTS) -> np.ndarray:
    """(n + 1, 2) points of a superellipse (2: an ellipse; large: a rounded rectangle), seam repeated."""
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    c, s = np.cos(t), np.sin(t)
    e = 2.0 / exponent
    return np.column_stack([ra * np.sign(c) * np.abs(c) ** e, rb * np.sign(s) * np.abs(s) ** e])


def _grid(rings: np.ndarray, v: np.ndarray) -> Surface:
    """A surface through ``rings`` (R, n + 1, 3), ring after ring; ``v``: each ring's texture row."""
    R, C, _ = rings.shape
    idx = np.arange(R * C).reshape(R, C)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    u = np.linspace(0.0, 1.0, C)
    uv = np.column_stack([np.tile(u, R), np.repeat(v, C)])
    return Surface(rings.reshape(-1, 3), faces, uv)


def lathe(profile: list[tuple[float, float, float, float]], n: int = SEGMENTS) -> Surface:
    """A surface of revolution about z. ``profile``: (z, semi-axis x, semi-axis y, superellipse exponent)
    per ring, from the bottom pole (semi-axes 0) round to the top one (or, for a cup, down inside to it)."""
    rings = np.stack([np.column_stack([_ring(ra, rb, e, n), np.full(n + 1, z)]) for z, ra, rb, e in profile])
    return _grid(rings, _arc_fraction(rings[:, 0, :]))


def tube(centre: np.ndarray, radius: np.ndarray, normal: np.ndarray, exponent: float = 2.0,
         n: int = SEGMENTS) -> Surface:
    """A tube of varying ``radius`` along the polyline ``centre`` (P, 3); ``normal``: a direction kept
    perpendicular to the tube (the ring's second axis is tangent x normal). Radii 0 at the ends close it."""
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    first = np.asarray(normal, float) - (tangent @ normal)[:, None] * tangent
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    second = np.cross(tangent, first)
    rings = []
    for p, r, e1, e2 in zip(centre, radius, first, second):
        xy = _ring(r, r, exponent, n)
        rings.append(p + xy[:, :1] * e1 + xy[:, 1:] * e2)
    return _grid(np.stack(rings), _arc_fraction(centre))


def _arc_fraction(points: np.ndarray) -> np.ndarray:
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    total = np.concatenate([[0.0], np.cumsum(steps)])
    return total / max(total[-1], 1e-12)


def _merge(*surfaces: Surface) -> Surface:
    offsets = np.cumsum([0] + [len(s.vertices) for s in surfaces[:-1]])
    return Surface(np.concatenate([s.vertices for s in surfaces]),
                   np.concatenate([s.faces + o for s, o in zip(surfaces, offsets)]),
                   np.concatenate([s.uv for s in surfaces]))


def _rounded(z0: float, z1: float, ra: float, rb: float, exponent: float, bevel: float,
             steps: int = 3) -> list[tuple[float, float, float, float]]:
    """Profile rings of a prism from z0 to z1 with quarter-round edges of ``bevel``, pole to pole."""
    out = [(z0, 0.0, 0.0, exponent)]
    for k in range(steps + 1):  # bottom edge, outwards then up
        a = k / steps * math.pi / 2
        d = bevel * (1 - math.sin(a))
        out.append((z0 + bevel * (1 - math.cos(a)), ra - d, rb - d, exponent))
    for k in range(steps + 1):  # top edge
        a = k / steps * math.pi / 2
        d = bevel * (1 - math.cos(a))
        out.append((z1 - bevel * (1 - math.sin(a)), ra - d, rb - d, exponent))
    out.append((z1, 0.0, 0.0, exponent))
    return out


def _round_profile(radius_at, z0: float, z1: float, exponent: float = 2.0, rings: int = 24,
                   squash: tuple[float, float] = (1.0, 1.0)):
    """Rings of a round body from pole z0 to pole z1; ``radius_at(t)`` for t in 0..1 (0 at the poles)."""
    out = []
    for k in range(rings + 1):
        t = k / rings
        r = radius_at(t)
        out.append((z0 + (z1 - z0) * (1 - math.cos(math.pi * t)) / 2, r * squash[0], r * squash[1], exponent))
    return out


def _lying(surface: Surface) -> Surface:
    """Turn a lathe about z onto its side: its axis along x."""
    v = surface.vertices
    return Surface(np.column_stack([v[:, 2], v[:, 1], -v[:, 0]]), surface.faces, surface.uv)


# -- the objects ---------------------------------------------------------------------------------


def _box(size) -> tuple[Surface, list[np.ndarray]]:
    sx, sy, sz = size
    bevel = min(0.004, 0.12 * min(size))
    s = lathe(_rounded(-sz / 2, sz / 2, sx / 2, sy / 2, 12.0, bevel))
    return s, [s.vertices]


def _cylinder(r: float, h: float) -> tuple[Surface, list[np.ndarray]]:
    s = lathe(_rounded(-h / 2, h / 2, r, r, 2.0, min(0.003, 0.1 * h)))
    return s, [s.vertices]


def _sphere(r: float, squash: float = 1.0) -> tuple[Surface, list[np.ndarray]]:
    s = lathe(_round_profile(lambda t: r * math.sin(math.pi * t), -r * squash, r * squash))
    return s, [s.vertices]


def _apple(r: float) -> tuple[Surface, list[np.ndarray]]:
    """Wider than tall, dimpled at both ends, with a stem; as tall as the catalog sphere."""
    stem = 0.007
    z0, z1 = -r, r - stem

    def radius(t: float) -> float:
        return r * math.sin(math.pi * t) ** 0.8

    body = _round_profile(radius, z0, z1, rings=28)
    body[1] = (z0 + 0.004, body[1][1], body[1][2], 2.0)  # the dimples: poles sunk into the body
    body[0] = (z0 + 0.006, 0.0, 0.0, 2.0)
    body[-1] = (z1 - 0.005, 0.0, 0.0, 2.0)
    s = lathe(body)
    st = lathe([(z1 - 0.005, 0.0, 0.0, 2.0), (z1 - 0.005, 0.002, 0.002, 2.0), (r, 0.0015, 0.0015, 2.0),
                (r, 0.0, 0.0, 2.0)], n=8)
    return _merge(s, st), [s.vertices, st.vertices]


def _can(r: float, h: float) -> tuple[Surface, list[np.ndarray]]:
    """A wall just inside two rolled rims, the lid and base pressed in; beads around a tall can's wall."""
    z0, z1, lip, rim = -h / 2, h / 2, 0.0012, min(0.003, 0.08 * h)
    wall = r - lip
    prof = [(z0 + 0.003, 0.0, 0.0, 2.0), (z0 + 0.003, r - 0.005, r - 0.005, 2.0), (z0, r - 0.003, r - 0.003, 2.0),
            (z0 + rim / 2, r, r, 2.0), (z0 + rim, wall, wall, 2.0)]
    if h > 0.06:
        for zb in (z0 + h / 3, z0 + 2 * h / 3):
            prof += [(zb - 0.002, wall, wall, 2.0), (zb, wall + lip * 0.6, wall + lip * 0.6, 2.0),
                     (zb + 0.002, wall, wall, 2.0)]
    prof += [(z1 - rim, wall, wall, 2.0), (z1 - rim / 2, r, r, 2.0), (z1, r - 0.0015, r - 0.0015, 2.0),
             (z1, r - 0.003, r - 0.003, 2.0), (z1 - 0.003, r - 0.0045, r - 0.0045, 2.0), (z1 - 0.003, 0.0, 0.0, 2.0)]
    s = lathe(prof)
    return s, [s.vertices]


def _cup_profile(r: float, h: float, wall: float = 0.003, base: float = 0.006):
    z0, z1, rb = -h / 2, h / 2, 0.82 * r  # tapered: narrower at the foot

    def outer(z: float) -> float:
        return rb + (r - rb) * (z - z0) / h

    return [(z0, 0.0, 0.0, 2.0), (z0, rb - 0.002, rb - 0.002, 2.0), (z0 + 0.002, rb, rb, 2.0),
            (z1 - 0.002, outer(z1 - 0.002), outer(z1 - 0.002), 2.0), (z1, r - 0.0008, r - 0.0008, 2.0),
            (z1, r - wall + 0.0008, r - wall + 0.0008, 2.0), (z1 - 0.002, r - wall, r - wall, 2.0),
            (z0 + base, outer(z0 + base) - wall, outer(z0 + base) - wall, 2.0), (z0 + base, 0.0, 0.0, 2.0)]


def _cup(r: float, h: float, pieces: int = 12) -> tuple[Surface, list[np.ndarray]]:
    """Hollow: a base and ``pieces`` convex wall pieces, so things go in and fingers find a rim."""
    prof = _cup_profile(r, h)
    s = lathe(prof)
    z0, z1, wall, base = -h / 2, h / 2, 0.003, 0.006
    rb = 0.82 * r
    parts = [lathe([(z0, rb, rb, 2.0), (z0 + base, rb + (r - rb) * base / h, rb + (r - rb) * base / h, 2.0)],
                   n=24).vertices]
    for k in range(pieces):
        t = np.linspace(2 * np.pi * k / pieces, 2 * np.pi * (k + 1) / pieces, 3)
        ring = np.column_stack([np.cos(t), np.sin(t)])
        pts = [np.column_stack([ring * (rad - d), np.full(3, z)])
               for z, rad in ((z0, rb), (z1, r)) for d in (0.0, wall)]
        parts.append(np.concatenate(pts))
    return s, parts


def _mug(r: float, h: float) -> tuple[Surface, list[np.ndarray]]:
    """A cup with a loop handle on its +x side."""
    cup, parts = _cup(r, h)
    a = np.linspace(-math.pi / 2, math.pi / 2, 17)
    loop = 0.35 * h
    centre = np.column_stack([r - 0.003 + loop * 0.8 * np.cos(a), np.zeros_like(a), loop * np.sin(a)])
    radius = np.full(len(a), 0.005)
    radius[0] = radius[-1] = 0.0
    handle = tube(centre, radius, np.array([0.0, 1.0, 0.0]), n=12)
    per = len(handle.vertices) // len(a)
    rings = handle.vertices.reshape(len(a), per, 3)
    for k in range(0, len(a) - 1, 4):
        parts.append(rings[k:k + 5].reshape(-1, 3))
    return _merge(cup, handle), parts


def _bottle(size) -> tuple[Surface, list[np.ndarray]]:
    """A squeeze bottle: a rounded flat body, shoulders, a neck and a cap."""
    sx, sy, h = size
    z0, z1 = -h / 2, h / 2
    a, b, neck, cap = sx / 2, sy / 2, 0.011, 0.0135
    body_top = z0 + 0.77 * h
    shoulder = z0 + 0.86 * h
    cap_start = z1 - 0.013
    prof = _rounded(z0, body_top, a, b, 4.0, 0.005)[:-1]
    for k in range(1, 5):  # the shoulder: from the body's section to the round neck
        t = k / 4
        w = math.sin(t * math.pi / 2)
        prof.append((body_top + (shoulder - body_top) * (1 - math.cos(t * math.pi / 2)),
                     a + (neck - a) * w, b + (neck - b) * w, 4.0 + (2.0 - 4.0) * t))
    prof += [(cap_start, neck, neck, 2.0), (cap_start, cap, cap, 2.0), (z1 - 0.002, cap, cap, 2.0),
             (z1, cap - 0.002, cap - 0.002, 2.0), (z1, 0.004, 0.004, 2.0), (z1, 0.0, 0.0, 2.0)]
    s = lathe(prof)
    nb = len(_rounded(z0, body_top, a, b, 4.0, 0.005)) - 1
    verts = s.vertices.reshape(len(prof), -1, 3)
    return s, [verts[:nb + 1].reshape(-1, 3), verts[nb:].reshape(-1, 3)]


def _banana(r: float, length: float, pieces: int = 8) -> tuple[Surface, list[np.ndarray]]:
    """Swept along an arc lying on the table, thick in the middle, thin at the stem and the tip."""
    chord = length + 2 * r - 0.004
    sagitta = 0.022
    bend = (chord**2 / 4 + sagitta**2) / (2 * sagitta)  # the arc's radius
    half = math.asin(chord / 2 / bend)
    t = np.linspace(0.0, 1.0, 33)
    ang = -half + 2 * half * t
    centre = np.column_stack([bend * np.sin(ang), bend * np.cos(ang) - bend * math.cos(half) - sagitta / 2,
                              np.zeros_like(t)])
    radius = r * np.sin(np.pi * t) ** 0.45
    radius[0], radius[-1] = 0.0, 0.0
    radius = np.maximum(radius, np.where((t > 0) & (t < 1), 0.003, 0.0))
    # Its centre where its mass is (the thick middle of the arc): it rests lying flat, as bananas do, and is
    # placed and grasped there.
    centre[:, 1] -= float(radius**2 @ centre[:, 1]) / float((radius**2).sum())
    centre[:, 2] = radius - r  # flat underneath: it lies on its whole length, not rocking on its middle
    s = tube(centre, radius, np.array([0.0, 0.0, 1.0]), exponent=3.0)
    rings = s.vertices.reshape(len(t), -1, 3)
    step = (len(t) - 1) // pieces
    parts = [rings[k:k + step + 1].reshape(-1, 3) for k in range(0, len(t) - 1, step)]
    return s, parts


def _marker(r: float, length: float) -> tuple[Surface, list[np.ndarray]]:
    total = length + 2 * r
    x0, x1 = -total / 2, total / 2
    body = r * 0.93
    prof = [(x0, 0.0, 0.0, 2.0), (x0, r - 0.002, r - 0.002, 2.0), (x0 + 0.002, r, r, 2.0), (x0 + 0.035, r, r, 2.0),
            (x0 + 0.036, body, body, 2.0), (x1 - 0.016, body, body, 2.0), (x1 - 0.006, 0.004, 0.004, 2.0),
            (x1, 0.002, 0.002, 2.0), (x1, 0.0, 0.0, 2.0)]
    s = _lying(lathe(prof))
    return s, [s.vertices]


def _screwdriver(r: float, length: float) -> tuple[Surface, list[np.ndarray]]:
    """A fluted handle (over the middle, where the object is held) and a thin shaft."""
    total = length + 2 * r
    x0, x1 = -total / 2, total / 2
    grip = x0 + 0.09
    handle = [(x0, 0.0, 0.0, 2.0), (x0, r - 0.004, r - 0.004, 2.0), (x0 + 0.004, r, r, 2.0),
              (grip - 0.012, r, r, 2.0), (grip, 0.006, 0.006, 2.0)]
    shaft = [(grip, 0.0035, 0.0035, 2.0), (x1 - 0.006, 0.0035, 0.0035, 2.0), (x1, 0.0012, 0.0012, 2.0),
             (x1, 0.0, 0.0, 2.0)]
    h = _lying(lathe(handle))
    sh = _lying(lathe(shaft, n=16))
    return _merge(h, sh), [h.vertices, sh.vertices]


def _pear(r: float, length: float) -> tuple[Surface, list[np.ndarray]]:
    """A round bulb narrowing to the stalk, lying on its side."""
    total = length + 2 * r

    def radius(t: float) -> float:  # t from the bottom of the bulb (0) to the stalk (1)
        narrow = min(1.0, max(0.0, (t - 0.4) / 0.5))
        return r * math.sin(math.pi * t) ** 0.9 * (1 - 0.45 * narrow * narrow * (3 - 2 * narrow))

    s = _lying(lathe(_round_profile(radius, -total / 2, total / 2, rings=30)))
    return s, [s.vertices]


def _lemon(r: float) -> tuple[Surface, list[np.ndarray]]:
    """A slightly long sphere with a nub at each end, lying on its side."""
    def radius(t: float) -> float:
        return r * math.sin(math.pi * t) ** 0.9

    s = _lying(lathe(_round_profile(radius, -1.12 * r, 1.12 * r, rings=28)))
    return s, [s.vertices]


def _build(obj: CatalogObject) -> tuple[Surface, list[np.ndarray]]:
    """The look-alike mesh of ``obj``: by its category where one is known, else by its primitive."""
    g, size, cat = obj.geometry, obj.size, obj.category
    if cat == "mustard bottle" and g == "box":
        return _bottle(size)
    if cat == "banana" and g == "capsule":
        return _banana(size[0], size[1])
    if cat == "cup" and g == "cylinder":
        return _cup(size[0], size[1])
    if cat == "mug" and g == "cylinder":
        return _mug(size[0], size[1])
    if cat.endswith("can") and g == "cylinder":
        return _can(size[0], size[1])
    if cat == "marker" and g == "capsule":
        return _marker(size[0], size[1])
    if cat == "screwdriver" and g == "capsule":
        return _screwdriver(size[0], size[1])
    if cat == "pear" and g == "capsule":
        return _pear(size[0], size[1])
    if cat == "apple" and g == "sphere":
        return _apple(size[0])
    if cat == "lemon" and g == "sphere":
        return _lemon(size[0])
    if g == "sphere":
        return _sphere(size[0])
    if g == "box":
        return _box(size)
    if g == "cylinder":
        return _cylinder(size[0], size[1])
    return _capsule(size[0], size[1], lying=True)


def _capsule(r: float, length: float, lying: bool) -> tuple[Surface, list[np.ndarray]]:
    def radius(t: float) -> float:  # hemispheres joined by a straight part
        x = t * (length + 2 * r)
        if x < r:
            return math.sqrt(max(0.0, r * r - (r - x) ** 2))
        if x > length + r:
            return math.sqrt(max(0.0, r * r - (x - length - r) ** 2))
        return r

    prof = [(-length / 2 - r + t * (length + 2 * r), radius(t), radius(t), 2.0) for t in np.linspace(0, 1, 31)]
    s = lathe(prof)
    if lying:
        s = _lying(s)
    return s, [s.vertices]


def _primitive(obj: CatalogObject) -> tuple[Surface, list[np.ndarray]]:
    g, size = obj.geometry, obj.size
    if g == "box":
        s = lathe(_rounded(-size[2] / 2, size[2] / 2, size[0] / 2, size[1] / 2, 40.0, 0.0005, steps=1))
        return s, [s.vertices]
    if g == "cylinder":
        s = lathe(_rounded(-size[1] / 2, size[1] / 2, size[0], size[0], 2.0, 0.0005, steps=1))
        return s, [s.vertices]
    if g == "sphere":
        return _sphere(size[0])
    return _capsule(size[0], size[1], lying=False)


# -- files ---------------------------------------------------------------------------------------


def object_mesh(obj: CatalogObject) -> ObjectMesh:
    """The look-alike mesh of ``obj`` (a lab's own mesh file where the catalog entry names one)."""
    if obj.mesh is not None:
        return _from_file(obj)
    return _cached("mesh", obj, _build)


def primitive_mesh(obj: CatalogObject) -> ObjectMesh:
    """``obj``'s primitive as a mesh with texture coordinates, in pybullet's frame for the primitive."""
    return _cached("primitive", obj, _primitive)


@functools.lru_cache(maxsize=None)
def _cached(kind: str, obj: CatalogObject, build) -> ObjectMesh:
    surface, parts = build(obj)
    hulls = tuple(_hull(p) for p in parts)
    visual_text, collision_text = _visual_obj(surface), _collision_obj(hulls)
    # Named by their content: a builder that changes writes new files, never reads stale ones.
    key = hashlib.sha256((visual_text + collision_text).encode()).hexdigest()[:12]
    stem = f"{obj.name}_{kind}_{key}"
    visual = _write(cache_dir() / f"{stem}.obj", visual_text)
    collision = _write(cache_dir() / f"{stem}_collision.obj", collision_text)
    return ObjectMesh(visual, collision, tuple(h.vertices for h in hulls), _extents(hulls))


@functools.lru_cache(maxsize=None)
def _from_file(obj: CatalogObject) -> ObjectMesh:
    """A lab's mesh: its own file as the visual, one convex hull per body it holds as the collision."""
    import trimesh

    assert obj.mesh is not None
    path = Path(obj.mesh)
    loaded = trimesh.load(path, force="scene")
    assert isinstance(loaded, trimesh.Scene)  # force="scene"
    geometries = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh) and len(g.vertices) >= 4]
    if not geometries:
        raise OgrgError(f"{path} holds no triangle mesh for '{obj.name}'; give an OBJ or STL file")
    hulls = tuple(g.convex_hull for g in geometries)
    key = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    collision = _write(cache_dir() / f"{obj.name}_file_{key}_collision.obj", _collision_obj(hulls))
    return ObjectMesh(path, collision, tuple(np.asarray(h.vertices) for h in hulls), _extents(hulls))


def _hull(points: np.ndarray):
    import trimesh

    return trimesh.PointCloud(np.asarray(points, float)).convex_hull


def _extents(hulls) -> tuple[float, float, float]:
    pts = np.concatenate([np.asarray(h.vertices) for h in hulls])
    e = pts.max(axis=0) - pts.min(axis=0)
    return float(e[0]), float(e[1]), float(e[2])


def _visual_obj(s: Surface) -> str:
    import trimesh

    mesh = trimesh.Trimesh(s.vertices, s.faces, process=False)
    normals = mesh.vertex_normals
    lines = ["# ogrg_robot.sim.meshes"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in s.vertices]
    lines += [f"vt {u:.5f} {v:.5f}" for u, v in s.uv]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in normals]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in face) for face in s.faces]
    return "\n".join(lines) + "\n"


def _collision_obj(hulls) -> str:
    import trimesh

    scene = trimesh.Scene({f"part{i:02d}": h for i, h in enumerate(hulls)})
    return trimesh.exchange.obj.export_obj(scene, include_normals=False, include_texture=False, header=None)


def _write(path: Path, text: str) -> Path:
    if not path.is_file():
        # Write then rename, so a concurrent reader (another collection worker) never sees half a file.
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.obj")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path
