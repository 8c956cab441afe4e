"""Pictures for the operator: numbered markers on a frame, saved as PNG (the clarifying question, labelling)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError


def marker_radius(image: np.ndarray) -> int:
    return max(9, image.shape[0] // 40)


def draw_number(image: np.ndarray, u: int, v: int, number: int) -> None:
    """A white disc with ``number`` in black at pixel (u, v) of the BGR ``image``, drawn in place."""
    import cv2

    radius = marker_radius(image)
    cv2.circle(image, (u, v), radius, (255, 255, 255), -1)
    cv2.circle(image, (u, v), radius, (0, 0, 0), 2)
    scale = radius / 16
    (w, h), _ = cv2.getTextSize(str(number), cv2.FONT_HERSHEY_SIMPLEX, scale, 2)
    cv2.putText(image, str(number), (u - w // 2, v + h // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 2)


def save_picture(image: np.ndarray, path: Path) -> Path:
    """The BGR ``image`` written as ``path`` (its folder made); a one-line OgrgError when it cannot be written."""
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise OgrgError(f"could not write the picture {path}; check that its folder is writable")
    return path
