"""The ChArUco board used for hand-eye calibration, and its printable image.

Board frame (OpenCV's): origin at the top-left outer corner of the chessboard as printed,
x along the rows to the right, y down the columns, z into the board. The printed face is
seen from -z, so a camera facing the board looks along +z of the board frame.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import CalibrationBoard

MM_PER_INCH = 25.4


@dataclass(frozen=True)
class BoardSpec(CalibrationBoard):
    """A ChArUco board (the fields and checks of a rig file's ``[calibration_board]``), with its geometry and OpenCV board."""

    @classmethod
    def of(cls, board: CalibrationBoard) -> "BoardSpec":
        """The board a rig file describes."""
        return cls(**dataclasses.asdict(board))

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the chessboard area, metres (excluding any printed margin)."""
        return self.squares_x * self.square_length, self.squares_y * self.square_length

    @property
    def centre(self) -> np.ndarray:
        """The board's centre in the board frame."""
        w, h = self.size
        return np.array([w / 2, h / 2, 0.0])

    @property
    def corner_count(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    def cv_board(self):
        """The OpenCV ``CharucoBoard`` (created on demand; OpenCV objects do not pickle)."""
        import cv2

        try:
            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        except AttributeError:
            raise OgrgError(f"unknown ArUco dictionary '{self.dictionary}'; use e.g. DICT_5X5_100") from None
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_length, self.marker_length, dictionary
        )

    def outline(self) -> np.ndarray:
        """The four outer corners of the chessboard area in the board frame, (4, 3)."""
        w, h = self.size
        return np.array([[0.0, 0.0, 0.0], [w, 0.0, 0.0], [w, h, 0.0], [0.0, h, 0.0]])

    def to_dict(self) -> dict:
        return {
            "squares_x": self.squares_x,
            "squares_y": self.squares_y,
            "square_length": self.square_length,
            "marker_length": self.marker_length,
            "dictionary": self.dictionary,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "BoardSpec":
        return cls(
            squares_x=int(d["squares_x"]),
            squares_y=int(d["squares_y"]),
            square_length=float(d["square_length"]),
            marker_length=float(d["marker_length"]),
            dictionary=str(d["dictionary"]),
        )

    def describe(self) -> str:
        w, h = self.size
        return (
            f"ChArUco {self.squares_x}x{self.squares_y} squares of {self.square_length * 1000:.1f} mm, "
            f"markers {self.marker_length * 1000:.1f} mm, {self.dictionary}; board {w * 1000:.1f} x {h * 1000:.1f} mm"
        )


def board_image(board: BoardSpec, pixels_per_square: int = 100, margin_squares: float = 0.0) -> np.ndarray:
    """A grey image of the board, ``pixels_per_square`` per square, with an optional white margin."""
    margin = int(round(margin_squares * pixels_per_square))
    size = (board.squares_x * pixels_per_square + 2 * margin, board.squares_y * pixels_per_square + 2 * margin)
    return board.cv_board().generateImage(size, marginSize=margin, borderBits=1)


def write_board_png(board: BoardSpec, path: str | Path, dpi: int = 300, margin_mm: float = 10.0) -> Path:
    """Write a printable PNG whose pixel density (pHYs) makes it print at the board's true size.

    A caption in the margin states the sizes so the print can be checked with a ruler.
    """
    import cv2

    if dpi < 72:
        raise OgrgError(f"--dpi {dpi} is too low for a sharp board; use 150 or more")
    px_per_m = dpi / MM_PER_INCH * 1000.0
    pixels_per_square = px_per_m * board.square_length
    if abs(pixels_per_square - round(pixels_per_square)) > 1e-6:
        # Whole pixels per square keep every square the same printed size.
        pixels_per_square = round(pixels_per_square)
        px_per_m = pixels_per_square / board.square_length
    pixels_per_square = int(round(pixels_per_square))
    margin = int(round(margin_mm / 1000.0 * px_per_m))
    caption_h = int(round(0.012 * px_per_m))
    img = board_image(board, pixels_per_square, margin_squares=margin / pixels_per_square)
    canvas = np.full((img.shape[0] + caption_h, img.shape[1]), 255, np.uint8)
    canvas[: img.shape[0]] = img
    actual_dpi = px_per_m * MM_PER_INCH / 1000.0
    text = (f"{board.describe()}. Print at 100% ({actual_dpi:.1f} dpi); "
            f"check one square measures {board.square_length * 1000:.1f} mm.")
    scale = max(0.3, caption_h / 60.0)
    (tw, _), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    if tw > canvas.shape[1] - 2 * margin:
        scale *= (canvas.shape[1] - 2 * margin) / tw
    cv2.putText(canvas, text, (margin, img.shape[0] + caption_h // 2), cv2.FONT_HERSHEY_SIMPLEX, scale, 0, 1, cv2.LINE_AA)
    ok, encoded = cv2.imencode(".png", canvas)
    if not ok:
        raise OgrgError("OpenCV could not encode the board image as PNG")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(_with_phys(encoded.tobytes(), px_per_m))
    return path


def png_pixels_per_metre(data: bytes) -> float | None:
    """The pixel density a PNG's pHYs chunk states (None when it states none)."""
    pos = 8
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        if kind == b"pHYs":
            x, _y, unit = struct.unpack(">IIB", data[pos + 8 : pos + 17])
            return float(x) if unit == 1 else None
        pos += 12 + length
    return None


def _with_phys(png: bytes, px_per_m: float) -> bytes:
    """Insert a pHYs chunk (pixels per metre) right after IHDR."""
    ihdr_end = 8 + 12 + struct.unpack(">I", png[8:12])[0]
    density = int(round(px_per_m))
    payload = struct.pack(">IIB", density, density, 1)
    chunk = struct.pack(">I", len(payload)) + b"pHYs" + payload
    chunk += struct.pack(">I", zlib.crc32(b"pHYs" + payload) & 0xFFFFFFFF)
    return png[:ihdr_end] + chunk + png[ihdr_end:]


def render_board_view(
    board: BoardSpec,
    intrinsics,
    T_camera_board: np.ndarray,
    background: int = 128,
    pixels_per_square: int = 120,
    margin_squares: float = 0.3,
    supersample: int = 3,
) -> np.ndarray:
    """A synthetic pinhole image (RGB uint8) of the board at ``T_camera_board``.

    The board image is warped by the plane's homography K [r1 r2 t] at ``supersample``
    times the resolution and averaged down, so edges are anti-aliased like a real lens's.
    Used by tests and benchmarks to check detection and solving against exact poses.
    """
    import cv2

    img = board_image(board, pixels_per_square, margin_squares)
    margin = (img.shape[1] - board.squares_x * pixels_per_square) / 2.0
    metres_per_px = board.square_length / pixels_per_square
    # Source pixel centres (integer coordinates in OpenCV) to board-frame metres.
    S = np.array(
        [[metres_per_px, 0, (0.5 - margin) * metres_per_px], [0, metres_per_px, (0.5 - margin) * metres_per_px], [0, 0, 1]]
    )
    ss = max(1, int(supersample))
    K = intrinsics.K.copy()
    K[:2, :2] *= ss
    # Pixel centre i of the output is at (i + 0.5) * ss - 0.5 in the supersampled image.
    K[0, 2] = (intrinsics.cx + 0.5) * ss - 0.5
    K[1, 2] = (intrinsics.cy + 0.5) * ss - 0.5
    R, t = T_camera_board[:3, :3], T_camera_board[:3, 3]
    H = K @ np.column_stack([R[:, 0], R[:, 1], t]) @ S
    size = (intrinsics.width * ss, intrinsics.height * ss)
    grey = cv2.warpPerspective(img, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    if ss > 1:
        grey = cv2.resize(grey, (intrinsics.width, intrinsics.height), interpolation=cv2.INTER_AREA)
    return np.repeat(grey[:, :, None], 3, axis=2)
