"""Score, affordance and grasp maps as pictures a person can read: a colour map and a labelled scale.

rerun's ``Image`` has no colour map of its own and ``DepthImage`` would call every value a depth
in metres, so each map is drawn here: the values through a matplotlib colour map, with a colour
bar beside it that names the bottom and top of the range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BAR_WIDTH_PX = 10
MARGIN_PX = 64  # room right of the map for the bar and its labels


@dataclass(frozen=True)
class MapStyle:
    colour_map: str
    lo: float | None  # None: the map's own minimum
    hi: float | None  # None: the map's own maximum
    unit: str = ""
    scale: float = 1.0  # shown value = stored value * scale (radians shown as degrees)


# Maps in [0, 1] keep that range so two trials compare by colour; angles are cyclic.
STYLES: dict[str, MapStyle] = {
    "score": MapStyle("viridis", 0.0, 1.0),
    "quality": MapStyle("viridis", 0.0, 1.0),
    "affordance_max": MapStyle("viridis", 0.0, 1.0),
    "angle": MapStyle("twilight", -90.0, 90.0, "deg", float(np.degrees(1.0))),
    "width_px": MapStyle("plasma", 0.0, None, "px"),
}
DEFAULT_STYLE = MapStyle("viridis", None, None)


@dataclass(frozen=True)
class MapPicture:
    rgb: np.ndarray  # (H, W + MARGIN_PX, 3) uint8
    lo: float
    hi: float
    unit: str

    @property
    def range_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{_fmt(self.lo)} to {_fmt(self.hi)}{unit}"


def _fmt(value: float) -> str:
    return f"{value:.0f}" if abs(value) >= 10 else f"{value:.2g}"


def map_picture(name: str, values: np.ndarray) -> MapPicture:
    """``values`` (H, W) coloured by ``name``'s style, with a colour bar and its range written beside it."""
    import cv2
    from matplotlib import colormaps

    style = STYLES.get(name, DEFAULT_STYLE)
    shown = np.asarray(values, dtype=np.float64) * style.scale
    finite = shown[np.isfinite(shown)]
    data_lo = float(finite.min()) if finite.size else 0.0
    data_hi = float(finite.max()) if finite.size else 1.0
    lo = style.lo if style.lo is not None and data_lo >= style.lo else data_lo
    hi = style.hi if style.hi is not None and data_hi <= style.hi else data_hi
    if hi <= lo:
        hi = lo + 1.0
    cmap = colormaps[style.colour_map]
    unit_values = np.clip((np.nan_to_num(shown, nan=lo) - lo) / (hi - lo), 0.0, 1.0)
    picture = (cmap(unit_values)[..., :3] * 255).astype(np.uint8)
    h = picture.shape[0]
    canvas = np.full((h, picture.shape[1] + MARGIN_PX, 3), 255, np.uint8)
    canvas[:, : picture.shape[1]] = picture
    x0 = picture.shape[1] + 4
    gradient = np.linspace(1.0, 0.0, h)[:, None].repeat(BAR_WIDTH_PX, axis=1)
    canvas[:, x0 : x0 + BAR_WIDTH_PX] = (cmap(gradient)[..., :3] * 255).astype(np.uint8)
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.35
    text_x = x0 + BAR_WIDTH_PX + 3
    cv2.putText(canvas, _fmt(hi), (text_x, 10), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(canvas, _fmt(lo), (text_x, h - 3), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    if style.unit:
        cv2.putText(canvas, style.unit, (text_x, h // 2 + 4), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    return MapPicture(canvas, lo, hi, style.unit)
