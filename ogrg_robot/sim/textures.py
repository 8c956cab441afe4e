"""Procedural table-top textures: wood, checker, noise, stripes, tiles and speckle, in muted colours.

Texture ``i`` is a deterministic function of ``i``. Indices in ``TRAIN_BACKGROUNDS`` are for
data collection and training; ``HELDOUT_BACKGROUNDS`` are never used in training and serve
the unseen-background evaluation. Colours are kept muted (low saturation, mid brightness)
so that the catalog's saturated objects stay visible on every background.

Images are written once as PNG files into a cache folder under the system temp directory
(pybullet loads textures from files) and reused.
"""

from __future__ import annotations

import colorsys
import os
import tempfile
from pathlib import Path

import numpy as np

# The one background split: collection and training draw from TRAIN_BACKGROUNDS; the unseen-background
# evaluation uses only HELDOUT_BACKGROUNDS.
TRAIN_BACKGROUNDS = range(0, 20)
HELDOUT_BACKGROUNDS = range(20, 30)
SIZE = 512  # pixels per side; the texture spans the whole table top
VERSION = 1  # bump when the generators change, so stale cached files are not reused

FAMILIES = ("wood", "checker", "noise", "stripes", "tiles", "speckle")


def cache_dir() -> Path:
    path = Path(os.environ.get("OGRG_TEXTURE_CACHE", Path(tempfile.gettempdir()) / f"ogrg-textures-v{VERSION}"))
    path.mkdir(parents=True, exist_ok=True)
    return path


def family(index: int) -> str:
    return FAMILIES[int(index) % len(FAMILIES)]


def texture_image(index: int, size: int = SIZE) -> np.ndarray:
    """The RGB image (size x size x 3, uint8) of texture ``index``."""
    if index < 0:
        raise ValueError(f"texture index must be >= 0, got {index}")
    rng = np.random.default_rng(10_000 + int(index))
    kind = family(index)
    base = _muted(rng)
    other = _muted(rng, like=base)
    img = _GENERATORS[kind](rng, size, base, other)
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
        h, s, v = rng.uniform(0, 1), rng.uniform(0.05, 0.3), rng.uniform(0.45, 0.8)
    else:
        h0, s0, v0 = colorsys.rgb_to_hsv(*like)
        h = (h0 + rng.uniform(-0.08, 0.08)) % 1.0
        s = float(np.clip(s0 + rng.uniform(-0.1, 0.1), 0.03, 0.3))
        v = float(np.clip(v0 + rng.choice([-1, 1]) * rng.uniform(0.12, 0.25), 0.35, 0.85))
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


_GENERATORS = {
    "wood": _wood,
    "checker": _checker,
    "noise": _noise,
    "stripes": _stripes,
    "tiles": _tiles,
    "speckle": _speckle,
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
