"""The object catalog: every object has a category, a colour and a shape.

Attributes are chosen so that each one is needed to tell some objects apart: several
yellow things (mustard bottle, banana, lemon, yellow cup, sugar box), several cylinders
(four cups, three cans), several cups (told apart by colour only).

Geometry is a pybullet primitive sized to fit the Panda's 8 cm opening across at least
one horizontal axis; ``ogrg_robot.sim.meshes`` builds a mesh per object that looks like its
name (a bottle with a cap, a curved banana, a hollow cup) on the same footprint.

A lab adds its own objects from a TOML file (``load_catalog``, then ``register``)::

    [[object]]
    name = "blue_mug"          # unique, snake_case
    category = "mug"           # what people call it
    colour = "blue"            # a key of COLOURS
    shape = "cylinder"         # a shape word: cylinder, cuboid, cube, sphere, elongated
    geometry = "cylinder"      # box, cylinder, sphere or capsule: the footprint and the primitive
    size = [0.03, 0.08]        # as CatalogObject.size
    mass = 0.1                 # kg
    mesh = "meshes/mug.obj"    # optional, relative to the file: its own visual mesh (metres, z up)
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from ogrg_robot.errors import OgrgError

Geometry = Literal["box", "cylinder", "sphere", "capsule"]

COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.80, 0.10, 0.10),
    "green": (0.15, 0.65, 0.20),
    "blue": (0.15, 0.30, 0.85),
    "yellow": (0.95, 0.85, 0.10),
    "white": (0.92, 0.92, 0.92),
    "black": (0.08, 0.08, 0.08),
    "orange": (0.98, 0.50, 0.05),
    "purple": (0.50, 0.15, 0.60),
    "brown": (0.50, 0.30, 0.12),
    "gray": (0.55, 0.55, 0.58),
}


@dataclass(frozen=True)
class CatalogObject:
    name: str  # unique key, snake_case
    category: str  # what people call it: "mustard bottle", "cup"
    colour: str  # a key of COLOURS
    shape: str  # the word used in language: cylinder, cuboid, cube, sphere, elongated
    geometry: Geometry
    # box: (size_x, size_y, size_z) full extents; cylinder: (radius, height);
    # sphere: (radius,); capsule: (radius, length of the straight part), lying on its side.
    size: tuple[float, ...]
    mass: float  # kg
    mesh: str | None = None  # a lab's own visual mesh file (load_catalog); None: built by sim.meshes

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return (*COLOURS[self.colour], 1.0)

    @property
    def height(self) -> float:
        """Height above the table when resting in its default pose."""
        if self.geometry == "box":
            return self.size[2]
        if self.geometry == "cylinder":
            return self.size[1]
        return 2 * self.size[0]  # sphere, and capsule lying down


def _o(name, category, colour, shape, geometry, size, mass=0.1) -> CatalogObject:
    return CatalogObject(name, category, colour, shape, geometry, tuple(size), mass)


CATALOG: tuple[CatalogObject, ...] = (
    _o("mustard_bottle", "mustard bottle", "yellow", "cuboid", "box", (0.065, 0.045, 0.11), 0.15),
    _o("sponge", "sponge", "green", "cuboid", "box", (0.09, 0.06, 0.03), 0.05),
    _o("banana", "banana", "yellow", "elongated", "capsule", (0.018, 0.12), 0.1),
    _o("apple", "apple", "red", "sphere", "sphere", (0.034,), 0.12),
    _o("tissue_box", "tissue box", "blue", "cuboid", "box", (0.12, 0.065, 0.06), 0.1),
    _o("dice", "dice", "white", "cube", "box", (0.035, 0.035, 0.035), 0.05),
    _o("red_cup", "cup", "red", "cylinder", "cylinder", (0.03, 0.08), 0.08),
    _o("green_cup", "cup", "green", "cylinder", "cylinder", (0.03, 0.08), 0.08),
    _o("blue_cup", "cup", "blue", "cylinder", "cylinder", (0.03, 0.08), 0.08),
    _o("yellow_cup", "cup", "yellow", "cylinder", "cylinder", (0.03, 0.08), 0.08),
    _o("lemon", "lemon", "yellow", "sphere", "sphere", (0.027,), 0.08),
    _o("orange", "orange", "orange", "sphere", "sphere", (0.034,), 0.12),
    _o("tennis_ball", "tennis ball", "green", "sphere", "sphere", (0.032,), 0.06),
    _o("baseball", "baseball", "white", "sphere", "sphere", (0.035,), 0.14),
    _o("plum", "plum", "purple", "sphere", "sphere", (0.025,), 0.06),
    _o("soup_can", "soup can", "red", "cylinder", "cylinder", (0.032, 0.1), 0.2),
    _o("coffee_can", "coffee can", "blue", "cylinder", "cylinder", (0.033, 0.12), 0.2),
    _o("tuna_can", "tuna can", "gray", "cylinder", "cylinder", (0.034, 0.035), 0.12),
    _o("sugar_box", "sugar box", "yellow", "cuboid", "box", (0.09, 0.04, 0.07), 0.15),
    _o("cracker_box", "cracker box", "red", "cuboid", "box", (0.14, 0.055, 0.08), 0.15),
    _o("gelatin_box", "gelatin box", "purple", "cuboid", "box", (0.085, 0.03, 0.07), 0.1),
    _o("pudding_box", "pudding box", "brown", "cuboid", "box", (0.09, 0.035, 0.11), 0.1),
    _o("marker", "marker", "black", "elongated", "capsule", (0.011, 0.11), 0.03),
    _o("screwdriver", "screwdriver", "orange", "elongated", "capsule", (0.013, 0.13), 0.05),
    _o("wooden_block", "wooden block", "brown", "cube", "box", (0.05, 0.05, 0.05), 0.1),
    _o("red_block", "block", "red", "cube", "box", (0.04, 0.04, 0.04), 0.06),
    _o("blue_block", "block", "blue", "cube", "box", (0.04, 0.04, 0.04), 0.06),
    _o("green_block", "block", "green", "cube", "box", (0.04, 0.04, 0.04), 0.06),
    _o("foam_brick", "foam brick", "red", "cuboid", "box", (0.075, 0.05, 0.05), 0.03),
    _o("soap_bar", "soap bar", "white", "cuboid", "box", (0.09, 0.055, 0.03), 0.1),
    _o("peach", "peach", "orange", "sphere", "sphere", (0.03,), 0.1),
    _o("pear", "pear", "green", "elongated", "capsule", (0.03, 0.04), 0.12),
)

BY_NAME: dict[str, CatalogObject] = {o.name: o for o in CATALOG}
assert len(BY_NAME) == len(CATALOG), "catalog names must be unique"


def get(name: str) -> CatalogObject:
    try:
        return BY_NAME[name]
    except KeyError:
        known = ", ".join(sorted(BY_NAME))
        raise OgrgError(f"unknown object '{name}'; the catalog has: {known}") from None


# -- colour names ---------------------------------------------------------------------------------


def _lab(rgb: tuple[float, float, float]) -> tuple[float, float, float]:
    """CIE L*a*b* (D65) of a linear-ish RGB colour in 0..1, treated as sRGB."""
    def linear(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (linear(min(1.0, max(0.0, c))) for c in rgb)
    xyz = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047, 0.2126 * r + 0.7152 * g + 0.0722 * b, \
        (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883

    def f(t: float) -> float:
        return t ** (1 / 3) if t > 216 / 24389 else (24389 / 27 * t + 16) / 116

    fx, fy, fz = (f(t) for t in xyz)
    return 116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)


def colour_distances(rgb: tuple[float, float, float]) -> dict[str, float]:
    """CIE76 distance (delta E) from ``rgb`` to each named colour: the nearest is the colour's name."""
    lab = _lab(rgb)
    return {name: math.dist(lab, _lab(c)) for name, c in COLOURS.items()}


def nearest_colour(rgb: tuple[float, float, float]) -> str:
    d = colour_distances(rgb)
    return min(d, key=d.__getitem__)


# -- a lab's own objects --------------------------------------------------------------------------

SHAPE_WORDS = ("cylinder", "cuboid", "cube", "sphere", "elongated")  # the words language uses
SIZE_FIELDS = {"box": 3, "cylinder": 2, "sphere": 1, "capsule": 2}
GRIPPER_OPENING = 0.08  # m: an object must fit the Panda's opening across its narrow side


def narrow_width(obj: CatalogObject) -> float:
    """The object's narrowest horizontal width at rest: what the fingers close across."""
    if obj.geometry == "box":
        return min(obj.size[0], obj.size[1])
    return 2 * obj.size[0]


def load_catalog(path: str | Path) -> tuple[CatalogObject, ...]:
    """The objects of a TOML catalog file (see the module docstring), checked; one-line OgrgErrors."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise OgrgError(f"cannot read the catalog file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise OgrgError(f"{path} is not valid TOML ({exc}); see ogrg_robot/sim/catalog.py for the format") from None
    entries = data.get("object")
    if not isinstance(entries, list) or not entries:
        raise OgrgError(f"{path} lists no objects: write each as an [[object]] table")
    out: list[CatalogObject] = []
    for i, entry in enumerate(entries):
        out.append(_parse_entry(entry, f"{path} object {i + 1}", path.parent))
    names = [o.name for o in out]
    for name in names:
        if names.count(name) > 1 or name in BY_NAME:
            raise OgrgError(f"{path}: the name '{name}' is taken (by the catalog or twice in the file); rename it")
    return tuple(out)


def _parse_entry(entry: Any, where: str, folder: Path) -> CatalogObject:
    if not isinstance(entry, dict):
        raise OgrgError(f"{where} is not a table: write it as [[object]] with name, category, ...")
    keys = ("name", "category", "colour", "shape", "geometry", "size", "mass")
    missing = [k for k in keys if k not in entry]
    unknown = sorted(set(entry) - {*keys, "mesh"})
    if missing or unknown:
        what = f"lacks {', '.join(missing)}" if missing else f"has unknown keys {', '.join(unknown)}"
        raise OgrgError(f"{where} {what}; an object has {', '.join(keys)} and optionally mesh")
    name = entry["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise OgrgError(f"{where}: name {name!r} must be snake_case (a-z, 0-9, _)")
    where = f"{where} ('{name}')"
    for key in ("category", "colour", "shape", "geometry"):
        if not isinstance(entry[key], str) or not entry[key].strip():
            raise OgrgError(f"{where}: {key} must be a word, got {entry[key]!r}")
    if entry["colour"] not in COLOURS:
        raise OgrgError(f"{where}: colour '{entry['colour']}' is not one of {', '.join(COLOURS)}")
    if entry["shape"] not in SHAPE_WORDS:
        raise OgrgError(f"{where}: shape '{entry['shape']}' is not one of {', '.join(SHAPE_WORDS)}")
    geometry = entry["geometry"]
    if geometry not in get_args(Geometry):
        raise OgrgError(f"{where}: geometry '{geometry}' is not one of {', '.join(get_args(Geometry))}")
    size = entry["size"]
    n = SIZE_FIELDS[geometry]
    if (not isinstance(size, list) or len(size) != n or
            not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < 0.5 for v in size)):
        raise OgrgError(f"{where}: size for a {geometry} is {n} lengths in metres, each in (0, 0.5), got {size!r}")
    mass = entry["mass"]
    if not isinstance(mass, (int, float)) or isinstance(mass, bool) or not 0 < mass <= 5:
        raise OgrgError(f"{where}: mass is in kg, in (0, 5], got {mass!r}")
    mesh = entry.get("mesh")
    if mesh is not None:
        if not isinstance(mesh, str):
            raise OgrgError(f"{where}: mesh is a file path, got {mesh!r}")
        mesh_path = (folder / mesh).resolve()
        if not mesh_path.is_file():
            raise OgrgError(f"{where}: mesh file {mesh_path} does not exist")
        mesh = str(mesh_path)
    obj = CatalogObject(name, entry["category"].strip(), entry["colour"], entry["shape"], geometry,
                        tuple(float(v) for v in size), float(mass), mesh)
    if narrow_width(obj) > GRIPPER_OPENING - 0.005:
        raise OgrgError(f"{where}: {narrow_width(obj) * 100:.1f} cm across its narrow side does not fit the "
                        f"gripper's {GRIPPER_OPENING * 100:.0f} cm opening with 5 mm to spare; make it smaller")
    if mesh is not None:
        _check_mesh(obj, where)
    return obj


def _check_mesh(obj: CatalogObject, where: str) -> None:
    """A lab's mesh must be about the size its primitive says (the layouts and the grasp count on it)."""
    import trimesh

    assert obj.mesh is not None
    try:
        loaded = trimesh.load(obj.mesh, force="scene")
    except (ValueError, KeyError, OSError) as exc:
        raise OgrgError(f"{where}: trimesh cannot read the mesh {obj.mesh} ({exc}); give an OBJ or STL file") from None
    if loaded.bounds is None:
        raise OgrgError(f"{where}: the mesh {obj.mesh} holds no geometry")
    extents = loaded.bounds[1] - loaded.bounds[0]
    if obj.geometry == "box":
        want: tuple[float, ...] = obj.size
    elif obj.geometry == "cylinder":
        want = (2 * obj.size[0], 2 * obj.size[0], obj.size[1])
    elif obj.geometry == "sphere":
        want = (2 * obj.size[0],) * 3
    else:
        want = (obj.size[1] + 2 * obj.size[0], 2 * obj.size[0], 2 * obj.size[0])
    for axis, have, expect in zip("xyz", extents, want):
        if not 0.75 * expect <= have <= 1.25 * expect:
            raise OgrgError(f"{where}: the mesh is {have * 100:.1f} cm along {axis}, its {obj.geometry} "
                            f"{expect * 100:.1f} cm; scale the mesh to metres or fix size")


def register(objects: tuple[CatalogObject, ...]) -> None:
    """Add a lab's objects (``load_catalog``) to this process's catalog: ``get`` and scene sampling see them."""
    global CATALOG
    for obj in objects:
        if obj.name in BY_NAME:
            raise OgrgError(f"the catalog already has an object named '{obj.name}'")
    BY_NAME.update({o.name: o for o in objects})
    CATALOG = (*CATALOG, *objects)
