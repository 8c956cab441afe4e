"""A fixed simulated RGB-D camera, rendered by pybullet's headless TinyRenderer.

Conventions: the camera frame is OpenCV's (x right, y down, z forward) and the
intrinsics are a pinhole ``K`` with pixel centres at integer coordinates. The pybullet
view and projection matrices are built from ``T_base_camera`` and ``K``, so a base-frame
point projects through ``K @ inv(T_base_camera)`` onto the pixel where it is drawn.

Segmentation (ground truth only): ``RGBDFrame.segmentation`` holds the pybullet body id of
each scene object (the same ids as ``SimWorld.objects()``) and -1 everywhere else: the
table, the robot and anything attached to it (e.g. a calibration board) are all -1.
``SimCamera.render()`` keeps them apart (raw body and link ids) for tests and tools.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import Camera, CameraIntrinsics, RGBDFrame
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y
from ogrg_robot.sim.world import SimWorld

# Straight down over the workspace centre, 0.75 m above the table (z = table_z + 0.75).
DEFAULT_POSITION = (0.55, 0.0, 0.75)
# Vertical field of view: with 4:3 images at 0.75 m this sees x in [0.31, 0.79] and
# y in [-0.33, 0.33] on the table, the whole workspace with room for objects at its edge.
DEFAULT_VFOV_DEG = 36.0
NEAR, FAR = 0.1, 2.5


# A RealSense D435's colour stream: 640x480 with a 69.4 x 42.5 degree field of view.
D435_SIZE = (640, 480)
D435_VFOV_DEG = 42.5
# Active stereo depth noise grows with the square of the distance; a D435 is about 2 mm RMS at 0.75 m.
STEREO_REFERENCE_M = 0.75
DEPTH_QUANTUM_M = 0.001  # the D435's depth unit
EDGE_JUMP_M = 0.02  # a jump this large to a neighbour is a depth edge, where stereo matching fails


@dataclass(frozen=True)
class Lighting:
    """TinyRenderer's light: its direction (towards the light, base frame), colour and the three coefficients."""

    direction: tuple[float, float, float] = (0.3, 0.2, 1.0)
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05


@dataclass(frozen=True)
class SimCameraConfig:
    """``[camera]`` of a simulated rig's file: where the camera is, what it sees, how its depth is noisy.

    The pose is ``T_base_camera`` (a 4x4 matrix, OpenCV axes) or ``position`` and ``look_at``
    (the image's top towards ``image_up``; ``look_at`` by default the workspace centre on the table);
    without either, the default look-down camera 0.75 m above the table. Given coordinates are the base
    frame's, whatever the table's height.
    Intrinsics: ``fx, fy, cx, cy`` when given, else square pixels with ``vfov_deg`` at
    ``width`` x ``height`` (default: a D435's colour stream). ``depth_noise``: "none",
    "gaussian" (``depth_noise_m`` standard deviation everywhere) or "stereo" (``depth_noise_m``
    RMS at 0.75 m, growing with distance squared, quantized to 1 mm, no reading at depth edges).
    """

    position: tuple[float, float, float] | None = None
    look_at: tuple[float, float, float] | None = None  # None: (0.55, 0, table_z)
    image_up: tuple[float, float, float] = (1.0, 0.0, 0.0)
    T_base_camera: tuple[tuple[float, float, float, float], ...] | None = None
    width: int = D435_SIZE[0]
    height: int = D435_SIZE[1]
    vfov_deg: float = D435_VFOV_DEG
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    depth_noise: Literal["none", "gaussian", "stereo"] = "none"
    depth_noise_m: float = 0.002
    shadows: bool = False

    def __post_init__(self) -> None:
        if self.T_base_camera is not None and (self.position is not None or len(self.T_base_camera) != 4):
            raise OgrgError("give T_base_camera (4 rows of 4) or position and look_at, not both")
        if self.width <= 0 or self.height <= 0 or not 0.0 < self.vfov_deg < 180.0:
            raise OgrgError(f"width, height and vfov_deg must be positive (vfov below 180), got "
                             f"{self.width}x{self.height}, {self.vfov_deg}")
        if self.depth_noise_m < 0:
            raise OgrgError(f"depth_noise_m must be >= 0, got {self.depth_noise_m}")

    def pose(self, table_z: float = 0.0) -> np.ndarray:
        """T_base_camera; ``table_z``, the table's top, places the defaults (the look-down camera, ``look_at``)."""
        if self.T_base_camera is not None:
            return np.array(self.T_base_camera, dtype=float)
        if self.position is not None:
            target = self.look_at if self.look_at is not None else table_centre(table_z)
            return look_at_pose(self.position, target, self.image_up)
        return default_pose(table_z)

    def intrinsics(self) -> CameraIntrinsics:
        k = intrinsics_from_fov(self.width, self.height, self.vfov_deg)
        return CameraIntrinsics(fx=self.fx or k.fx, fy=self.fy or self.fx or k.fy,
                                cx=k.cx if self.cx is None else self.cx, cy=k.cy if self.cy is None else self.cy,
                                width=self.width, height=self.height)


def table_centre(table_z: float = 0.0) -> tuple[float, float, float]:
    """The workspace centre on a table whose top is at ``table_z``: where the default cameras look."""
    return (DEFAULT_POSITION[0], DEFAULT_POSITION[1], table_z)


def default_pose(table_z: float = 0.0) -> np.ndarray:
    """The default look-down camera over a table whose top is at ``table_z``: as high above it as over z = 0."""
    x, y, height = DEFAULT_POSITION
    return look_down_pose((x, y, table_z + height))


def look_down_pose(position=DEFAULT_POSITION) -> np.ndarray:
    """T_base_camera for a camera looking straight down, image top towards base +x, image left towards +y."""
    T = np.eye(4)
    # Columns are the camera axes in the base frame: x_cam = -y_base, y_cam = -x_base, z_cam = -z_base.
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = position
    return T


def look_at_pose(position, target=(0.55, 0.0, 0.0), image_up=(1.0, 0.0, 0.0)) -> np.ndarray:
    """T_base_camera for a camera at ``position`` looking at ``target``, the image's top towards ``image_up``.

    ``image_up`` is a base-frame direction (default +x, as the look-down camera); it must not be
    parallel to the viewing direction. ``look_at_pose((0.55, 0, 0.75))`` equals ``look_down_pose()``.
    """
    position, target = np.asarray(position, dtype=float), np.asarray(target, dtype=float)
    z = target - position
    z /= np.linalg.norm(z)
    down = -np.asarray(image_up, dtype=float)
    x = np.cross(down, z)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("image_up is parallel to the viewing direction")
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = position
    return T


def intrinsics_from_fov(width: int, height: int, vfov_deg: float = DEFAULT_VFOV_DEG) -> CameraIntrinsics:
    """Square pixels, principal point at the image centre."""
    f = (height / 2) / math.tan(math.radians(vfov_deg) / 2)
    return CameraIntrinsics(fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)


def view_matrix(T_base_camera: np.ndarray) -> list[float]:
    """pybullet's (OpenGL, column-major) view matrix for an OpenCV-convention camera pose."""
    T_cam_base = np.linalg.inv(T_base_camera)
    T_gl_cam = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL eye frame: y up, looking along -z
    return (T_gl_cam @ T_cam_base).flatten(order="F").tolist()


def projection_matrix(k: CameraIntrinsics, near: float = NEAR, far: float = FAR) -> list[float]:
    """pybullet's (OpenGL, column-major) projection for pinhole ``k``; image row 0 is the top.

    TinyRenderer samples column j at window x = j and row r at window y = H - 1 - r
    (measured: centroids of flat plates), hence ``cx`` as is and ``cy + 1`` below, so that
    OpenCV pixel centres (integers) land where the renderer draws.
    """
    w, h = k.width, k.height
    P = np.array([
        [2 * k.fx / w, 0.0, 1 - 2 * k.cx / w, 0.0],
        [0.0, 2 * k.fy / h, 2 * (k.cy + 1) / h - 1, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])
    return P.flatten(order="F").tolist()


def depth_buffer_to_metric(d: np.ndarray, near: float = NEAR, far: float = FAR) -> np.ndarray:
    return far * near / (far - (far - near) * d)


@dataclass
class SimRender:
    """One raw render: what ``capture`` builds its frame from, with robot and table still told apart."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, NaN where nothing was drawn
    body: np.ndarray  # (H, W) int32 pybullet body id, -1 where nothing was drawn
    link: np.ndarray  # (H, W) int32 link index (-1 = base link or nothing)
    timestamp: float


class SimCamera(Camera):
    """A fixed RGB-D camera in a ``SimWorld``.

    ``T_base_camera`` defaults to ``default_pose(world.table_z)``; ``intrinsics`` default to a 36 degree
    vertical field of view at ``size``. ``depth_noise_std`` (metres, Gaussian, off by
    default) is drawn from a generator seeded by ``seed``.
    """

    def __init__(
        self,
        world: SimWorld,
        size: tuple[int, int] = (320, 240),
        T_base_camera: np.ndarray | None = None,
        intrinsics: CameraIntrinsics | None = None,
        depth_noise_std: float = 0.0,
        seed: int = 0,
        near: float = NEAR,
        far: float = FAR,
        shadows: bool = False,
        depth_model: Literal["gaussian", "stereo"] = "gaussian",
        lighting: Lighting | None = None,
    ) -> None:
        self.world = world
        width, height = int(size[0]), int(size[1])
        self._intrinsics = intrinsics if intrinsics is not None else intrinsics_from_fov(width, height)
        self.T_base_camera = np.array(default_pose(world.table_z) if T_base_camera is None else T_base_camera,
                                      dtype=float)
        self.depth_noise_std = float(depth_noise_std)
        self._rng = np.random.default_rng(seed)
        self.near, self.far = float(near), float(far)
        self.shadows = bool(shadows)
        self.depth_model = depth_model
        self.lighting = lighting  # None: pybullet's own coefficients, the light from (0.3, 0.2, 1.0)
        self.rgb_noise_std = 0.0  # grey levels of Gaussian sensor noise on the colour image (off by default)
        self.blur_px = 0.0  # Gaussian blur sigma of the colour image (off by default)

    @classmethod
    def from_config(cls, world: SimWorld, config: SimCameraConfig, seed: int = 0) -> SimCamera:
        noise = 0.0 if config.depth_noise == "none" else config.depth_noise_m
        model: Literal["gaussian", "stereo"] = "stereo" if config.depth_noise == "stereo" else "gaussian"
        return cls(world, size=(config.width, config.height), T_base_camera=config.pose(world.table_z),
                   intrinsics=config.intrinsics(), depth_noise_std=noise, seed=seed, shadows=config.shadows,
                   depth_model=model)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    def reseed(self, seed: int | tuple[int, ...]) -> None:
        """Restart the noise generator (so a capture's noise depends on ``seed`` only)."""
        self._rng = np.random.default_rng(seed)

    def set_intrinsics(self, intrinsics: CameraIntrinsics) -> None:
        """Another lens (or image size) for the next captures."""
        self._intrinsics = intrinsics

    def render(self) -> SimRender:
        import pybullet as p

        k = self._intrinsics
        hidden = self._links_out_of_view()
        try:
            for link, colour in hidden:
                p.changeVisualShape(self.world.robot_id, link, rgbaColor=(*colour[:3], 0.0),
                                    physicsClientId=self.world.client)
            _, _, rgba, depth_buffer, seg = p.getCameraImage(
                k.width, k.height,
                viewMatrix=view_matrix(self.T_base_camera),
                projectionMatrix=projection_matrix(k, self.near, self.far),
                renderer=p.ER_TINY_RENDERER,
                shadow=int(self.shadows),
                **self._light_arguments(),
                flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
                physicsClientId=self.world.client,
            )
        finally:
            for link, colour in hidden:
                p.changeVisualShape(self.world.robot_id, link, rgbaColor=colour, physicsClientId=self.world.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[:, :, :3].copy()
        d = np.asarray(depth_buffer, dtype=np.float64).reshape(k.height, k.width)
        seg = np.asarray(seg, dtype=np.int64).reshape(k.height, k.width)
        nothing = seg < 0
        depth = depth_buffer_to_metric(d, self.near, self.far).astype(np.float32)
        depth[nothing | (d >= 1.0)] = np.nan
        body = np.where(nothing, -1, seg & 0xFFFFFF).astype(np.int32)
        links = np.where(nothing, -1, (seg >> 24) - 1).astype(np.int32)
        return SimRender(rgb=rgb, depth=depth, body=body, link=links, timestamp=self.world.time)

    def _degraded(self, rgb: np.ndarray) -> np.ndarray:
        if self.rgb_noise_std <= 0 and self.blur_px <= 0:
            return rgb
        from scipy import ndimage

        image = rgb.astype(np.float32)
        if self.blur_px > 0:
            image = ndimage.gaussian_filter(image, sigma=(self.blur_px, self.blur_px, 0))
        image = image + self._rng.normal(0.0, self.rgb_noise_std, image.shape).astype(np.float32)
        return np.clip(np.round(image), 0, 255).astype(np.uint8)

    def _light_arguments(self) -> dict[str, object]:
        if self.lighting is None:
            return {"lightDirection": (0.3, 0.2, 1.0)}
        light = self.lighting
        return {"lightDirection": light.direction, "lightColor": light.colour, "lightAmbientCoeff": light.ambient,
                "lightDiffuseCoeff": light.diffuse, "lightSpecularCoeff": light.specular}

    def _links_out_of_view(self) -> list[tuple[int, tuple]]:
        """The arm's links (index, colour) whose bounding boxes lie wholly outside the view.

        TinyRenderer rasterises every triangle of every body, in view or not, and skips only
        fully transparent ones: the arm's meshes, out of view at home, were half of each render.
        Without shadows nothing outside the view can change a pixel, so these are hidden while
        rendering (tested: the same pixels over random arm poses).
        """
        import pybullet as p

        if self.shadows:
            return []
        c, robot = self.world.client, self.world.robot_id
        T_cam_base = np.linalg.inv(self.T_base_camera)
        hidden = []
        for shape in p.getVisualShapeData(robot, physicsClientId=c):
            link, colour = shape[1], tuple(shape[7])
            if colour[3] <= 0.0:
                continue
            lo, hi = p.getAABB(robot, link, physicsClientId=c)
            if not self._box_in_view(lo, hi, T_cam_base):
                hidden.append((link, colour))
        return hidden

    def _box_in_view(self, lo, hi, T_cam_base: np.ndarray) -> bool:
        """Whether an axis-aligned base-frame box may draw a pixel: its part beyond the near
        plane, projected, overlaps the image (with a pixel of margin for edges on the border)."""
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        cam = (corners @ T_cam_base.T)[:, :3]
        points = [q for q in cam if q[2] >= self.near]
        for i in range(8):  # edges join corners that differ in one coordinate (one bit of i)
            for bit in (1, 2, 4):
                j = i | bit
                if j != i and (cam[i, 2] - self.near) * (cam[j, 2] - self.near) < 0:
                    t = (self.near - cam[i, 2]) / (cam[j, 2] - cam[i, 2])
                    points.append(cam[i] + t * (cam[j] - cam[i]))
        if not points:
            return False  # wholly behind the near plane
        q = np.asarray(points)
        k = self._intrinsics
        u = k.fx * q[:, 0] / q[:, 2] + k.cx
        v = k.fy * q[:, 1] / q[:, 2] + k.cy
        margin = 1.0
        return bool(u.max() >= -margin and u.min() <= k.width - 1 + margin
                    and v.max() >= -margin and v.min() <= k.height - 1 + margin)

    def capture(self) -> RGBDFrame:
        r = self.render()
        depth = r.depth
        if self.depth_noise_std > 0 and self.depth_model == "stereo":
            depth = stereo_depth(depth, self.depth_noise_std, self._rng)
        elif self.depth_noise_std > 0:
            depth = (depth + self._rng.normal(0.0, self.depth_noise_std, depth.shape)).astype(np.float32)
        objects = np.asarray(self.world.object_ids(), dtype=np.int32)
        segmentation = np.where(np.isin(r.body, objects), r.body, -1).astype(np.int32)
        return RGBDFrame(
            rgb=self._degraded(r.rgb), depth=depth, intrinsics=self._intrinsics, T_base_camera=self.T_base_camera.copy(),
            timestamp=r.timestamp, segmentation=segmentation,
        )


def stereo_depth(depth: np.ndarray, rms_at_reference: float, rng: np.random.Generator) -> np.ndarray:
    """``depth`` as an active stereo camera measures it: noise ~ z^2, 1 mm steps, no reading at depth edges."""
    z = depth.astype(np.float64)
    sigma = rms_at_reference * (z / STEREO_REFERENCE_M) ** 2
    noisy = np.round((z + rng.normal(0.0, 1.0, z.shape) * np.nan_to_num(sigma)) / DEPTH_QUANTUM_M) * DEPTH_QUANTUM_M
    padded = np.pad(z, 1, mode="edge")
    jump = np.zeros(z.shape)
    for dv, du in ((0, 1), (1, 0), (1, 2), (2, 1)):
        jump = np.fmax(jump, np.abs(padded[dv:dv + z.shape[0], du:du + z.shape[1]] - z))
    noisy[jump > EDGE_JUMP_M] = np.nan
    return noisy.astype(np.float32)


def covers_workspace(camera: SimCamera, table_z: float | None = None) -> bool:
    """Whether every corner of the scene workspace (on the table: ``table_z`` None is the world's) projects inside
    ``camera``'s image."""
    return sees_workspace(camera.intrinsics, camera.T_base_camera,
                          camera.world.table_z if table_z is None else table_z)


def sees_workspace(k: CameraIntrinsics, T_base_camera: np.ndarray, table_z: float = 0.0) -> bool:
    """Whether every corner of the scene workspace projects inside the image of a camera ``k`` at ``T_base_camera``."""
    T_cam_base = np.linalg.inv(T_base_camera)
    for x in WORKSPACE_X:
        for y in WORKSPACE_Y:
            p = T_cam_base @ np.array([x, y, table_z, 1.0])
            u, v = k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy
            if not (p[2] > 0 and 0 <= u <= k.width - 1 and 0 <= v <= k.height - 1):
                return False
    return True
