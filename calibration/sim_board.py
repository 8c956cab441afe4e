"""A textured ChArUco plate on the simulated Panda's hand, for end-to-end calibration in simulation.

The plate is a visual-only pybullet body (no mass, no collision) in the simulated rig's
world, placed at the hand link's pose (``SimWorld.link_pose``) times ``T_link_board`` before
every capture (``sync``), so the board's pose in the hand frame is exact and known: the truth
a solved ``T_gripper_board`` is compared with.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from calibration.board import BoardSpec, board_image
from ogrg_robot.errors import OgrgError
from ogrg_robot.sim.world import SimWorld

# The simulation's board: 5 x 7 squares of 25 mm, small enough to stay in the default
# camera's view (36 degree vertical field of view, 0.75 m above the table) when tilted.
SIM_BOARD = BoardSpec(squares_x=5, squares_y=7, square_length=0.025, marker_length=0.018, dictionary="DICT_5X5_100")
HAND_LINK = "panda_hand"
MARGIN_SQUARES = 0.4  # white border around the chessboard, in squares
PIXELS_PER_SQUARE = 128


def default_mount(board: BoardSpec = SIM_BOARD) -> np.ndarray:
    """T_hand_board: the plate beside the hand, printed face away from the fingers.

    The Panda hand's z axis points to the fingertips and its fingers close along y; the
    plate lies in the hand's x-y plane, level with the hand body, reaching forward along
    +x from 6 cm off the hand's axis so neither the hand nor the fingers cover it. Board
    axes are the hand's axes (board z = hand z), so a camera looking at the hand from the
    side opposite the fingertips sees the printed face.
    """
    w, h = board.size
    margin = MARGIN_SQUARES * board.square_length
    T = np.eye(4)
    # Board origin (the chessboard's top-left corner) so that its near edge, margin included, is at x = 0.06.
    T[:3, 3] = [0.06 + margin, -h / 2, 0.03]
    return T


class SimBoard:
    """A ChArUco plate rigidly attached to a link of the simulated robot."""

    def __init__(
        self,
        world: SimWorld,
        board: BoardSpec = SIM_BOARD,
        T_link_board: np.ndarray | None = None,
        link: str = HAND_LINK,
    ) -> None:
        import pybullet as p

        self._p = p
        self.world = world
        self.board = board
        self.link = link
        world.link_index(link)  # refuses a link the robot does not have
        self.T_link_board = np.array(default_mount(board) if T_link_board is None else T_link_board, dtype=float)
        c = world.client
        w, h = board.size
        m = MARGIN_SQUARES * board.square_length
        # One quad in the board frame (z = 0 plane), margin included; normals towards the printed face (-z).
        x0, y0, x1, y1 = -m, -m, w + m, h + m
        vertices = [[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]]
        # Texture v runs down the image (row 0 at v = 0) in pybullet's TinyRenderer, as checked
        # by tests/test_calibration_sim.py (the board is detected with the right ids and pose).
        uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]
        indices = [0, 2, 1, 0, 3, 2, 0, 1, 2, 0, 2, 3]  # both windings: visible from either side
        normals = [[0.0, 0.0, -1.0]] * 4
        vis = p.createVisualShape(
            p.GEOM_MESH, vertices=vertices, indices=indices, uvs=uvs, normals=normals,
            rgbaColor=(1, 1, 1, 1), physicsClientId=c,
        )
        if vis < 0:
            raise OgrgError("pybullet could not create the calibration board's visual shape")
        self.body_id = p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, baseCollisionShapeIndex=-1,
                                         physicsClientId=c)
        self.texture_id = self._load_texture()
        p.changeVisualShape(self.body_id, -1, textureUniqueId=self.texture_id, rgbaColor=(1, 1, 1, 1),
                            physicsClientId=c)
        self.sync()

    def _load_texture(self) -> int:
        import cv2

        img = board_image(self.board, PIXELS_PER_SQUARE, MARGIN_SQUARES)
        # pybullet reads the file while loading; the temporary copy goes away right after.
        with tempfile.TemporaryDirectory(prefix="ogrg-board-") as tmp:
            path = Path(tmp) / "board.png"
            cv2.imwrite(str(path), img)
            tex = self._p.loadTexture(str(path), physicsClientId=self.world.client)
        if tex < 0:
            raise OgrgError("pybullet could not load the calibration board texture")
        return tex

    def T_base_board(self) -> np.ndarray:
        return self.world.link_pose(self.link) @ self.T_link_board

    def sync(self) -> None:
        """Put the plate where the link is now (call before each capture)."""
        from scipy.spatial.transform import Rotation

        T = self.T_base_board()
        quat = Rotation.from_matrix(T[:3, :3]).as_quat()  # x, y, z, w as pybullet wants
        self._p.resetBasePositionAndOrientation(self.body_id, T[:3, 3].tolist(), quat.tolist(),
                                                physicsClientId=self.world.client)

    def remove(self) -> None:
        self._p.removeBody(self.body_id, physicsClientId=self.world.client)
