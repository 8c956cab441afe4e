"""Procedural table-top textures in muted colours: six training families and six held-out ones.

Texture ``i`` is a deterministic function of ``i``. Indices below ``HELDOUT_FAMILY_START`` are drawn by the six
training families (wood, checker, noise, stripes, tiles, speckle): ``TRAIN_BACKGROUNDS`` are for data collection
and training, ``HELDOUT_BACKGROUNDS`` are other seeds of the same families that training never uses. Indices from
``HELDOUT_FAMILY_START`` on are drawn by generators that no training index reaches (marble, woven, terrazzo,
chevron, brushed, smudged): ``HELDOUT_FAMILY_BACKGROUNDS`` are unseen by family, not only by seed (issue #22).
Colours are kept muted (low saturation, mid brightness) so that the catalog's saturated objects stay visible on
every background.

Images are written once as PNG files into a cache folder under the system temp directory
(pybullet loads textures from files) and reused.
"""

from __future__ import annotations

import colorsys
import os
import tempfile
from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError

# The one background split: collection and training draw from TRAIN_BACKGROUNDS; the unseen-background
# evaluation uses only HELDOUT_BACKGROUNDS.
TRAIN_BACKGROUNDS = range(0, 20)
HELDOUT_BACKGROUNDS = range(20, 30)
# Unseen by family: indices from here on are drawn by HELDOUT_FAMILIES, which no index below it reaches (the
# object randomizer's table textures stay within 100..449), so these tables look unlike any training one.
HELDOUT_FAMILY_START = 1000
HELDOUT_FAMILY_BACKGROUNDS = range(HELDOUT_FAMILY_START, HELDOUT_FAMILY_START + 12)
# The background pools by name, as `ogrg collect --backgrounds` takes them.
BACKGROUND_POOLS = {"train": TRAIN_BACKGROUNDS, "heldout": HELDOUT_BACKGROUNDS,
                    "heldout-families": HELDOUT_FAMILY_BACKGROUNDS}
SIZE = 512  # pixels per side; the texture spans the whole table top
# Bump when a generator changes an existing index's image, so stale cached files are not reused (adding the
# held-out families changed none: their indices are new file names).
VERSION = 1

FAMILIES = ("wood", "checker", "noise", "stripes", "tiles", "speckle")
HELDOUT_FAMILIES = ("marble", "woven", "terrazzo", "chevron", "brushed", "smudged")
# The bounds _muted draws every colour from. The held-out families' pixels are kept within them (texture_image),
# so that a held-out table differs from a training one in its pattern, not in being brighter or more colourful.
MUTED_SATURATION_MAX = 0.3
MUTED_VALUE = (0.35, 0.85)


def cache_dir() -> Path:
    path = Path(os.environ.get("OGRG_TEXTURE_CACHE", Path(tempfile.gettempdir()) / f"ogrg-textures-v{VERSION}"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def family(index: int) -> str:
    """The generator of texture ``index``: a training family below HELDOUT_FAMILY_START, a held-out one from it."""
    index = int(index)
    if index >= HELDOUT_FAMILY_START:
        return HELDOUT_FAMILIES[(index - HELDOUT_FAMILY_START) % len(HELDOUT_FAMILIES)]
    return FAMILIES[index % len(FAMILIES)]


def background_pool(name: str) -> range:
    """The background indices of pool ``name`` (BACKGROUND_POOLS); an unknown name is refused."""
    if name not in BACKGROUND_POOLS:
        raise OgrgError(f"unknown background pool '{name}'; choose {', '.join(BACKGROUND_POOLS)}")
    return BACKGROUND_POOLS[name]


def texture_image(index: int, size: int = SIZE) -> np.ndarray:
    """The RGB image (size x size x 3, uint8) of texture ``index``."""
    if index < 0:
        raise ValueError(f"texture index must be >= 0, got {index}")
    rng = np.random.default_rng(10_000 + int(index))
    kind = family(index)
    base = _muted(rng)
    other = _muted(rng, like=base)
    img = _GENERATORS[kind](rng, size, base, other)
    if kind in HELDOUT_FAMILIES:  # only these: the training families' images must stay as they were
        img = _keep_muted(img)
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def texture_path(index: int) -> Path:
    """The cached PNG of texture ``index``, written on first use."""
    path = cache_dir() / f"background_{int(index):03d}.png"
    if not path.is_file():
        import cv2

        img = texture_image(index)
        # Write then rename, so a concurrent reader never sees a half-written file.
        tmp = path.with_name(f".{path.stem}.{os.getpid()}.png")
        if not cv2.imwrite(str(tmp), img[:, :, ::-1]):
            raise OSError(f"could not write texture {tmp}")
        os.replace(tmp, path)
    return path


# -- generators: each returns float RGB in [0, 1] -------------------------------------------


def _muted(rng: np.random.Generator, like: np.ndarray | None = None) -> np.ndarray:
    """A low-saturation, mid-brightness colour; ``like`` gives a related second colour."""
    if like is None:
        h, s, v = rng.uniform(0, 1), rng.uniform(0.05, MUTED_SATURATION_MAX), rng.uniform(0.45, 0.8)
    else:
        h0, s0, v0 = colorsys.rgb_to_hsv(*like)
        h = (h0 + rng.uniform(-0.08, 0.08)) % 1.0
        s = float(np.clip(s0 + rng.uniform(-0.1, 0.1), 0.03, MUTED_SATURATION_MAX))
        v = float(np.clip(v0 + rng.choice([-1, 1]) * rng.uniform(0.12, 0.25), *MUTED_VALUE))
    return np.array(colorsys.hsv_to_rgb(h, s, v))


def _grid(size: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, size, endpoint=False)
    return np.meshgrid(t, t, indexing="xy")


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth noise in [0, 1]: random values on a coarse grid, bicubic-smoothed upsampling."""
    import cv2

    coarse = rng.uniform(0, 1, size=(cells + 1, cells + 1)).astype(np.float32)
    return cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _fractal(rng: np.random.Generator, size: int, octaves: int = 4, cells: int = 4) -> np.ndarray:
    total, amp, norm = np.zeros((size, size), np.float32), 1.0, 0.0
    for k in range(octaves):
        total += amp * _value_noise(rng, size, cells * 2**k)
        norm += amp
        amp *= 0.5
    return total / norm


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a[None, None, :] * (1 - t[..., None]) + b[None, None, :] * t[..., None]


def _wood(rng, size, base, other):
    # Wood is brown whatever the drawn colours: light and dark grain of one hue.
    hue, sat, val = rng.uniform(0.05, 0.11), rng.uniform(0.2, 0.45), rng.uniform(0.5, 0.75)
    base = np.array(colorsys.hsv_to_rgb(hue, sat, val))
    other = np.array(colorsys.hsv_to_rgb(hue, min(0.55, sat + 0.1), val - rng.uniform(0.12, 0.22)))
    x, y = _grid(size)
    angle = rng.uniform(0, np.pi)
    u = x * np.cos(angle) + y * np.sin(angle)
    warp = _fractal(rng, size, octaves=3, cells=3)
    rings = rng.uniform(12, 30)
    t = 0.5 + 0.5 * np.sin(2 * np.pi * (u * rings + 2.5 * warp))
    grain = _value_noise(rng, size, 96) * 0.15
    return _mix(base, other, np.clip(t**2 * 0.8 + grain, 0, 1))


def _checker(rng, size, base, other):
    x, y = _grid(size)
    n = int(rng.integers(6, 20))
    t = ((np.floor(x * n) + np.floor(y * n)) % 2).astype(np.float32)
    shade = 1.0 + 0.06 * (_value_noise(rng, size, 8) - 0.5)
    return _mix(base, other, t) * shade[..., None]


def _noise(rng, size, base, other):
    return _mix(base, other, _fractal(rng, size, octaves=5, cells=int(rng.integers(3, 8))))


def _stripes(rng, size, base, other):
    x, y = _grid(size)
    angle = rng.uniform(0, np.pi)
    n = rng.uniform(8, 30)
    u = x * np.cos(angle) + y * np.sin(angle)
    duty = rng.uniform(0.3, 0.7)
    t = ((u * n) % 1.0 < duty).astype(np.float32)
    shade = 1.0 + 0.05 * (_value_noise(rng, size, 16) - 0.5)
    return _mix(base, other, t) * shade[..., None]


def _tiles(rng, size, base, other):
    x, y = _grid(size)
    n = int(rng.integers(4, 12))
    grout = rng.uniform(0.04, 0.1)
    fx, fy = (x * n) % 1.0, (y * n) % 1.0
    joint = (np.minimum(fx, 1 - fx) < grout / 2) | (np.minimum(fy, 1 - fy) < grout / 2)
    # Each tile a slightly different shade.
    tile_shade = rng.uniform(0.92, 1.08, size=(n, n))[np.floor(y * n).astype(int), np.floor(x * n).astype(int)]
    img = base[None, None, :] * tile_shade[..., None]
    img[joint] = other
    return img


def _speckle(rng, size, base, other):
    dots = (rng.uniform(0, 1, size=(size, size)) < rng.uniform(0.05, 0.2)).astype(np.float32)
    soft = _value_noise(rng, size, 12) * 0.3
    return _mix(base, other, np.clip(dots * 0.8 + soft, 0, 1))


# -- held-out families (HELDOUT_FAMILIES): patterns the training generators never make -----------------------
#
# Sized for what the camera sees: the texture spans the whole 1.3 m table, and the camera's view of the workspace
# takes in about a third of its width, so each pattern repeats several times within that third (at the training
# families' scale a chevron shows one seam, a stripe; a marble one vein, a plain table).


def _hsv(colour: np.ndarray, s: float | None = None, v: float | None = None) -> np.ndarray:
    """``colour`` with its saturation and/or value replaced."""
    h0, s0, v0 = colorsys.rgb_to_hsv(*colour)
    return np.array(colorsys.hsv_to_rgb(h0, s0 if s is None else s, v0 if v is None else v))


def _keep_muted(img: np.ndarray) -> np.ndarray:
    """``img`` with each pixel's value within MUTED_VALUE and its saturation at most MUTED_SATURATION_MAX, hue kept."""
    img = np.clip(img, 0.0, 1.0)
    value = img.max(axis=2, keepdims=True)
    kept_value = np.clip(value, *MUTED_VALUE)
    img = np.where(value > 1e-6, img * kept_value / np.maximum(value, 1e-6), kept_value)  # black: a dark grey
    saturation = (kept_value - img.min(axis=2, keepdims=True)) / kept_value
    fade = np.minimum(1.0, MUTED_SATURATION_MAX / np.maximum(saturation, 1e-6))  # towards the grey of that value
    return kept_value - (kept_value - img) * fade


def _streaks(rng: np.random.Generator, size: int, length: int) -> np.ndarray:
    """Noise in [0, 1] smeared along x over ``length`` pixels: the marks of a brush or of abrasive."""
    import cv2

    raw = rng.uniform(0, 1, size=(size, size)).astype(np.float32)
    smeared = cv2.blur(raw, (length, 1), borderType=cv2.BORDER_REFLECT)
    lo, hi = float(smeared.min()), float(smeared.max())
    return (smeared - lo) / max(hi - lo, 1e-6)


def _marble(rng, size, base, other):
    # Pale stone crossed by thin dark veins that wander and fork (turbulence), over a soft cloudiness.
    h, s, v = colorsys.rgb_to_hsv(*base)
    stone = _hsv(base, s=min(s, 0.12), v=max(v, 0.7))
    vein = _hsv(other, s=min(s + 0.05, 0.2), v=max(0.3, float(max(v, 0.7)) - rng.uniform(0.25, 0.35)))
    x, y = _grid(size)
    angle = rng.uniform(0, np.pi)
    u = x * np.cos(angle) + y * np.sin(angle)
    turbulence = _fractal(rng, size, octaves=5, cells=6)
    veins = np.zeros((size, size), np.float32)
    for weight in (1.0, 0.6):  # a main set of veins and a fainter one across it
        along = u * rng.uniform(5.0, 9.0) + rng.uniform(3.0, 5.0) * turbulence + rng.uniform(0, 1)
        distance = np.abs(np.sin(np.pi * along))
        veins = np.maximum(veins, weight * (1.0 - distance) ** rng.uniform(12, 24))  # near 1 only at a vein
        u = x * np.cos(angle + 1.2) + y * np.sin(angle + 1.2)
        turbulence = _fractal(rng, size, octaves=5, cells=8)
    cloud = _fractal(rng, size, octaves=3, cells=6)
    img = _mix(stone, stone * 0.9, cloud)
    return img * (1 - veins[..., None]) + vein[None, None, :] * veins[..., None]


def _woven(rng, size, base, other):
    # Fabric seen close up: warp and weft threads passing over and under in a twill (stepped diagonal ribs) or a
    # basket weave (threads in pairs), each thread rounded (lit along its middle, dark where it meets the next),
    # uneven along its length and a little different in shade from its neighbours. No plain weave: one over, one
    # under is a fine checker, which the training families already draw.
    weft = _hsv(base, v=colorsys.rgb_to_hsv(*base)[2] * rng.uniform(0.8, 0.9))
    x, y = _grid(size)
    n = int(rng.integers(24, 48))  # threads per side
    i, j = np.floor(x * n).astype(int), np.floor(y * n).astype(int)
    fx, fy = (x * n) % 1.0, (y * n) % 1.0
    if rng.random() < 0.5:
        warp_on_top = (i + j) % 4 < 2  # a 2/2 twill
    else:
        warp_on_top = (i // 2 + j // 2) % 2 == 0  # a basket weave
    across = np.where(warp_on_top, fx, fy)  # across the visible thread
    rounded = 0.78 + 0.22 * np.sin(np.pi * across)
    slub = rng.uniform(0.93, 1.07, size=n)  # each thread its own shade
    thread_shade = np.where(warp_on_top, slub[i], slub[j])
    fibre = 1.0 + 0.05 * (_streaks(rng, size, 24) - 0.5)  # uneven yarn along the warp, the weft across it
    fibre = np.where(warp_on_top, fibre.T, fibre)
    img = np.where(warp_on_top[..., None], base[None, None, :], weft[None, None, :])
    return img * (rounded * thread_shade * fibre)[..., None]


def _terrazzo(rng, size, base, other):
    # Chips of a few stones set in a matrix: Voronoi cells, each kept a little away from its border.
    from scipy.spatial import cKDTree

    n = int(rng.integers(150, 350))
    seeds = rng.uniform(0, 1, size=(n, 2))
    palette = np.array([other] + [_muted(rng, like=base) for _ in range(3)] + [_muted(rng)])
    chip_colour = palette[rng.integers(len(palette), size=n)] * rng.uniform(0.92, 1.08, size=(n, 1))
    x, y = _grid(size)
    pixels = np.stack([x.ravel(), y.ravel()], axis=1)
    distance, nearest = cKDTree(seeds).query(pixels, k=2)
    to_border = (distance[:, 1] - distance[:, 0]).reshape(size, size)  # 0 on the border between two chips
    chip = to_border > rng.uniform(0.004, 0.01)
    matrix = base * (1.0 + 0.06 * (_value_noise(rng, size, 24) - 0.5))[..., None]
    return np.where(chip[..., None], chip_colour[nearest[:, 0]].reshape(size, size, 3), matrix)


def _chevron(rng, size, base, other):
    # Parquet in a chevron: columns of planks running at 45 degrees, alternate columns mirrored, dark seams between
    # planks, each plank its own shade with a fine grain along it.
    x, y = _grid(size)
    columns = int(rng.integers(10, 18))
    plank = rng.uniform(0.015, 0.03)  # along a column, between two seams
    column = np.floor(x * columns).astype(int)
    across = (x * columns) % 1.0  # 0..1 across the column
    s = y + np.where(column % 2 == 0, 1.0, -1.0) * across / columns  # constant along a plank
    k = np.floor(s / plank).astype(int)
    shades = rng.uniform(0.9, 1.1, size=(columns, int(np.ceil(2 / plank)) + 2))
    shade = shades[column, k - k.min()]
    grain = 0.04 * np.sin(2 * np.pi * (s / plank) * rng.uniform(6, 12) + 3.0 * _value_noise(rng, size, 32))
    img = base[None, None, :] * (shade + grain)[..., None]
    seam_width = rng.uniform(0.04, 0.08)
    seam = ((s / plank) % 1.0 < seam_width) | (np.minimum(across, 1 - across) < seam_width / 4)
    img[seam] = other * 0.85
    return img


def _brushed(rng, size, base, other):
    # Brushed metal: a near-grey with fine streaks along one direction and a broad sheen across them.
    metal = _hsv(base, s=min(colorsys.rgb_to_hsv(*base)[1], 0.1), v=rng.uniform(0.62, 0.8))
    streaks = _streaks(rng, size, int(rng.integers(60, 160)))
    x, y = _grid(size)
    sheen = 0.5 + 0.5 * np.cos(2 * np.pi * (y * rng.uniform(0.5, 1.5) + rng.uniform(0, 1)))
    shade = 0.88 + 0.12 * streaks + 0.1 * sheen
    img = metal[None, None, :] * shade[..., None]
    return np.transpose(img, (1, 0, 2)) if rng.random() < 0.5 else img


def _smudged(rng, size, base, other):
    # A painted board: a broad gradient between two colours, brush strokes along it, and many small dabs of two
    # other colours, smeared along the strokes and soft at their edges.
    import cv2

    x, y = _grid(size)
    angle = rng.uniform(0, 2 * np.pi)
    u = (x - 0.5) * np.cos(angle) + (y - 0.5) * np.sin(angle)
    t = np.clip(u / 1.42 + 0.5, 0, 1)
    img = _mix(base, other, t * t * (3 - 2 * t))
    strokes = _streaks(rng, size, int(rng.integers(20, 60)))
    img = img * (0.9 + 0.14 * strokes)[..., None]
    for colour in (_muted(rng, like=base), _muted(rng, like=other)):
        dabs = np.zeros((size, size), np.float32)
        for _ in range(int(rng.integers(150, 300))):
            centre = (int(rng.integers(size)), int(rng.integers(size)))
            half_height = int(rng.integers(2, 7))
            axes = (int(half_height * rng.uniform(1.5, 3.0)), half_height)  # longer along x, as the strokes run
            cv2.ellipse(dabs, centre, axes, 0.0, 0.0, 360.0, float(rng.uniform(0.6, 0.85)), thickness=-1)
        alpha = cv2.GaussianBlur(dabs, (0, 0), 1.2)[..., None]
        img = img * (1 - alpha) + colour[None, None, :] * alpha
    return img


_GENERATORS = {
    "wood": _wood,
    "checker": _checker,
    "noise": _noise,
    "stripes": _stripes,
    "tiles": _tiles,
    "speckle": _speckle,
    "marble": _marble,
    "woven": _woven,
    "terrazzo": _terrazzo,
    "chevron": _chevron,
    "brushed": _brushed,
    "smudged": _smudged,
}


# -- object textures: labels and patterns that keep an object's colour --------------------------------
#
# Grey images that the renderer multiplies by the object's colour: they change brightness only, never
# hue, and stay bright (every pixel >= OBJECT_TEXTURE_MIN, mean >= OBJECT_TEXTURE_MEAN), so a red can with
# a label is still a red can. Meshes map u around the object and v along its profile (ogrg_robot.sim.meshes):
# a band in v is a label round a can or a box's sides.

OBJECT_FAMILIES = ("label", "stripes", "dots", "bands", "grain")
OBJECT_SIZE = 256
OBJECT_TEXTURE_MIN = 0.55
OBJECT_TEXTURE_MEAN = 0.8


def object_family(index: int) -> str:
    return OBJECT_FAMILIES[int(index) % len(OBJECT_FAMILIES)]


def object_texture_image(index: int, size: int = OBJECT_SIZE) -> np.ndarray:
    """The grey image (size x size x 3, uint8) of object texture ``index``."""
    if index < 0:
        raise ValueError(f"object texture index must be >= 0, got {index}")
    rng = np.random.default_rng(20_000 + int(index))
    x, y = _grid(size)
    kind = object_family(index)
    body = rng.uniform(0.82, 0.92)
    img: np.ndarray = np.full((size, size), body, np.float32)
    if kind == "label":  # a bright band with lines of dark marks, like print
        lo = rng.uniform(0.3, 0.45)
        hi = lo + rng.uniform(0.15, 0.3)
        band = (y >= lo) & (y < hi)
        img[band] = 1.0
        rows = int(rng.integers(2, 5))
        for r in range(rows):
            y0 = lo + (hi - lo) * (r + 0.25) / rows
            line = band & (y >= y0) & (y < y0 + (hi - lo) * 0.4 / rows)
            marks = (np.floor(x * rng.uniform(20, 50)) % 3 != 0) & (rng.uniform(0, 1, size) < 0.8)[None, :]
            img[line & marks] = rng.uniform(0.6, 0.7)
        img[band & ((np.abs(y - lo) < 0.006) | (np.abs(y - hi) < 0.006))] = 0.65  # the label's edges
    elif kind == "stripes":
        n = int(rng.integers(4, 12))
        img = np.where((x * n) % 1.0 < rng.uniform(0.3, 0.6), 1.0, body - 0.08).astype(np.float32)
    elif kind == "dots":
        n = int(rng.integers(6, 14))
        fx, fy = (x * n) % 1.0 - 0.5, (y * n) % 1.0 - 0.5
        img[np.hypot(fx, fy) < rng.uniform(0.15, 0.3)] = rng.uniform(0.6, 0.7)
    elif kind == "bands":
        for _ in range(int(rng.integers(1, 4))):
            c, w = rng.uniform(0.1, 0.9), rng.uniform(0.02, 0.08)
            img[np.abs(y - c) < w / 2] = rng.uniform(0.6, 1.0)
    else:  # grain: a soft mottle
        img = body - 0.1 + 0.2 * _fractal(rng, size, octaves=4, cells=int(rng.integers(3, 8)))
    img = np.clip(img, OBJECT_TEXTURE_MIN, 1.0)
    if img.mean() < OBJECT_TEXTURE_MEAN:  # never darker on the whole than the bound: lift it
        img = np.clip(img + (OBJECT_TEXTURE_MEAN - img.mean()), OBJECT_TEXTURE_MIN, 1.0)
    return np.repeat((img * 255.0 + 0.5).astype(np.uint8)[..., None], 3, axis=2)


def object_texture_path(index: int) -> Path:
    """The cached PNG of object texture ``index``, written on first use."""
    path = cache_dir() / f"object_{int(index):04d}.png"
    if not path.is_file():
        import cv2

        tmp = path.with_name(f".{path.stem}.{os.getpid()}.png")
        if not cv2.imwrite(str(tmp), object_texture_image(index)):
            raise OSError(f"could not write texture {tmp}")
        os.replace(tmp, path)
    return path
