"""The simulated world: one pybullet client (DIRECT mode) with a table, a Panda and a scene.

The base frame is pybullet's world frame: the Panda's base stands at the origin, and the
table's top surface is at z = ``table_z`` (a rig file's ``[safety] table_z``, 0 by default:
the base stands on the table). A lower table puts the base on a plinth; a higher one stands
around it (the arm's links start above the base). Objects are placed and rest on the table,
and ``lifted`` counts heights above it. Every pybullet call passes ``physicsClientId``, so
several worlds can live in one process.

``SimWorld`` is also the simulated rig's ground truth (``ogrg_robot.perception.SceneTruth``):
``objects()`` and ``lifted()``. Instance ids are pybullet body ids, the same numbers the
simulated camera writes into ``RGBDFrame.segmentation``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from ogrg_robot.assets import panda_urdf_path
from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog
from ogrg_robot.sim.spec import Clutter, PlacedObject, SceneSpec

TIME_STEP = 1.0 / 240.0
GRAVITY = -9.81

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_LINK_NAMES = ("panda_leftfinger", "panda_rightfinger")
FINGER_OPEN = 0.04  # m per finger: the hand fully open
# Panda joint torque limits (Franka datasheet), N m.
ARM_MAX_TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)

# The table: a static slab under the robot and the workspace, top surface at z = table_z.
TABLE_HALF_EXTENTS = (0.65, 0.6, 0.025)
TABLE_CENTRE_XY = (0.4, 0.0)
# Under a base above the table: a plinth around the Panda's foot (link0 is about 0.2 x 0.2 m).
PLINTH_HALF_XY = (0.12, 0.11)
PLINTH_CENTRE_XY = (-0.04, 0.0)

# Contact model tuned so a force-limited soft grasp holds while lifting: grippy lateral
# friction, small but non-zero spinning and rolling friction (spheres stop rolling).
LATERAL_FRICTION = 1.0
SPINNING_FRICTION = 0.002
ROLLING_FRICTION = 0.0002
RESTITUTION = 0.0

SETTLE_MAX_S = 3.0  # upper bound on settling after a scene is built
SETTLE_MIN_S = 0.25
SETTLE_SPEED = 2e-3  # m/s and rad/s: below this every object counts as at rest


@dataclass(frozen=True)
class _Placed:
    body_id: int
    spec: catalog.CatalogObject
    scale: float = 1.0
    # A mesh body's collision hull vertices (object frame, scaled): its lowest point; None for a primitive.
    points: np.ndarray | None = field(default=None, compare=False)


class SimWorld:
    """A pybullet world with a table, a fixed-base Panda and the objects of one scene."""

    time_step = TIME_STEP

    def __init__(self, seed: int = 0, table_z: float = 0.0) -> None:
        from ogrg_robot.sim.quiet import import_pybullet

        p = import_pybullet()

        self._p = p
        self.seed = int(seed)
        self.table_z = float(table_z)  # the table's top surface, base frame
        self.client: int = p.connect(p.DIRECT)
        if self.client < 0:
            raise OgrgError("pybullet could not start a DIRECT-mode physics client; reinstall pybullet==3.2.7")
        # Disconnect when the world is garbage collected, even if close() is never called.
        self._finalizer = weakref.finalize(self, _disconnect, p, self.client)
        self._steps = 0
        self._placed: list[_Placed] = []
        self._clutter: list[int] = []  # body ids of objects no instruction names (add_clutter)
        self._texture_ids: dict[int, int] = {}
        self._object_texture_ids: dict[int, int] = {}
        # Mesh shapes by (file, scale): pybullet keeps every shape made until the world closes, so a long
        # collection reuses them (scales are drawn in 1 % steps).
        self._mesh_shapes: dict[tuple[str, float], int] = {}
        self.background: int | None = None

        c = self.client
        p.setGravity(0, 0, GRAVITY, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=100, deterministicOverlappingPairs=1, physicsClientId=c)

        self.table_id = self._make_table()
        self.robot_id: int = p.loadURDF(
            str(panda_urdf_path()), basePosition=(0, 0, 0), useFixedBase=True, physicsClientId=c
        )
        # Made after the robot, so that the table and the robot keep their body ids whatever the table's height.
        self.plinth_id: int | None = self._make_plinth() if self.table_z < 0 else None
        self._links = {"panda_link0": -1}
        self._joints: dict[str, int] = {}
        for j in range(p.getNumJoints(self.robot_id, physicsClientId=c)):
            info = p.getJointInfo(self.robot_id, j, physicsClientId=c)
            self._joints[info[1].decode()] = j
            self._links[info[12].decode()] = j
        self.arm_joints = [self._joints[n] for n in ARM_JOINT_NAMES]
        self.finger_joints = [self._joints[n] for n in FINGER_JOINT_NAMES]
        for name in FINGER_LINK_NAMES:
            p.changeDynamics(
                self.robot_id, self._links[name], lateralFriction=LATERAL_FRICTION,
                spinningFriction=SPINNING_FRICTION, rollingFriction=ROLLING_FRICTION, physicsClientId=c,
            )
        # Start with the fingers open and every motor holding its joint where it is.
        for j in self.finger_joints:
            p.resetJointState(self.robot_id, j, FINGER_OPEN, 0.0, physicsClientId=c)
        self.hold_arm(self.arm_q())
        p.setJointMotorControlArray(
            self.robot_id, self.finger_joints, p.POSITION_CONTROL, targetPositions=[FINGER_OPEN, FINGER_OPEN],
            forces=[20.0, 20.0], physicsClientId=c,
        )

    # -- bookkeeping ---------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated seconds since the world was built."""
        return self._steps * TIME_STEP

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self._p.stepSimulation(physicsClientId=self.client)
        self._steps += int(n)

    def close(self) -> None:
        self._finalizer()

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def __enter__(self) -> "SimWorld":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def link_index(self, name: str) -> int:
        """The pybullet link index of a Panda link (``panda_hand``, ``panda_grasptarget``...); -1 is the base."""
        try:
            return self._links[name]
        except KeyError:
            raise OgrgError(f"the Panda has no link '{name}'; links: {', '.join(self._links)}") from None

    def link_pose(self, name: str) -> np.ndarray:
        """T_base_link of a Panda link (4x4) at the arm's current joint angles."""
        p, c = self._p, self.client
        index = self.link_index(name)
        if index == -1:
            pos, orn = p.getBasePositionAndOrientation(self.robot_id, physicsClientId=c)
        else:
            state = p.getLinkState(self.robot_id, index, computeForwardKinematics=1, physicsClientId=c)
            pos, orn = state[4], state[5]
        T = np.eye(4)
        T[:3, :3] = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    # -- robot ---------------------------------------------------------------------------

    def arm_q(self) -> np.ndarray:
        states = self._p.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def arm_dq(self) -> np.ndarray:
        states = self._p.getJointStates(self.robot_id, self.arm_joints, physicsClientId=self.client)
        return np.array([s[1] for s in states])

    def finger_q(self) -> np.ndarray:
        states = self._p.getJointStates(self.robot_id, self.finger_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def command_arm(self, q: np.ndarray, dq: np.ndarray | None = None, position_gain: float = 0.3,
                    velocity_gain: float = 1.0) -> None:
        """Position control with velocity feed-forward, limited to the Panda's joint torques."""
        p = self._p
        q = np.asarray(q, dtype=float)
        dq = np.zeros(7) if dq is None else np.asarray(dq, dtype=float)
        p.setJointMotorControlArray(
            self.robot_id, self.arm_joints, p.POSITION_CONTROL,
            targetPositions=q.tolist(), targetVelocities=dq.tolist(), forces=list(ARM_MAX_TORQUE),
            positionGains=[position_gain] * 7, velocityGains=[velocity_gain] * 7, physicsClientId=self.client,
        )

    def hold_arm(self, q: np.ndarray | None = None) -> None:
        """Hold the arm still at ``q`` (default: where it is now)."""
        self.command_arm(self.arm_q() if q is None else q)

    def reset_robot(self, q7: Sequence[float] | np.ndarray, finger_opening: float | None = None) -> None:
        """Teleport the arm to ``q7`` at rest and hold it there (for fast data collection).

        ``finger_opening`` (0 to 0.04 m per finger) also teleports the fingers; None keeps them.
        """
        q7 = np.asarray(q7, dtype=float)
        if q7.shape != (7,):
            raise OgrgError(f"reset_robot needs 7 joint angles, got shape {q7.shape}")
        for j, qj in zip(self.arm_joints, q7):
            self._p.resetJointState(self.robot_id, j, float(qj), 0.0, physicsClientId=self.client)
        if finger_opening is not None:
            for j in self.finger_joints:
                self._p.resetJointState(self.robot_id, j, float(finger_opening), 0.0, physicsClientId=self.client)
        self.hold_arm(q7)

    # -- the table and its background ----------------------------------------------------

    def _make_table(self) -> int:
        p, c = self._p, self.client
        he = TABLE_HALF_EXTENTS
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=(1, 1, 1, 1), physicsClientId=c)
        body = p.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            basePosition=(TABLE_CENTRE_XY[0], TABLE_CENTRE_XY[1], self.table_z - he[2]), physicsClientId=c,
        )
        p.changeDynamics(
            body, -1, lateralFriction=LATERAL_FRICTION, spinningFriction=SPINNING_FRICTION,
            rollingFriction=ROLLING_FRICTION, restitution=RESTITUTION, physicsClientId=c,
        )
        return body

    def _make_plinth(self) -> int:
        """A static block from the table top up to the base (z = 0), as a real Panda on a plinth stands."""
        p, c = self._p, self.client
        he = (*PLINTH_HALF_XY, -self.table_z / 2)
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=(0.5, 0.5, 0.5, 1), physicsClientId=c)
        return p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                 basePosition=(*PLINTH_CENTRE_XY, self.table_z / 2), physicsClientId=c)

    def set_background(self, index: int) -> None:
        """Put background texture ``index`` (see ogrg_robot.sim.textures) on the table top."""
        from ogrg_robot.sim import textures

        index = int(index)
        if index not in self._texture_ids:
            path = textures.texture_path(index)
            tex = self._p.loadTexture(str(path), physicsClientId=self.client)
            if tex < 0:
                raise OgrgError(f"pybullet could not load the background texture {path}; delete it to regenerate")
            self._texture_ids[index] = tex
        self._p.changeVisualShape(
            self.table_id, -1, textureUniqueId=self._texture_ids[index], rgbaColor=(1, 1, 1, 1),
            physicsClientId=self.client,
        )
        self.background = index

    # -- scenes --------------------------------------------------------------------------

    def clear_scene(self) -> None:
        for body in [pl.body_id for pl in self._placed] + self._clutter:
            self._p.removeBody(body, physicsClientId=self.client)
        self._placed, self._clutter = [], []

    def start_case(self, spec: SceneSpec, q7: Sequence[float] | np.ndarray) -> list[int]:
        """Home the arm to ``q7`` with the fingers open, then load ``spec``: a trial or grasp attempt in a row
        starts from the same scene whatever the last one left (an arm stopped low over the table, an
        object in the hand would otherwise be in the way of the new objects as they fall and settle).
        Open the gripper's driver first, so that its motors hold the fingers open too."""
        self.reset_robot(q7, finger_opening=FINGER_OPEN)
        return self.load_scene(spec)

    def load_scene(self, spec: SceneSpec) -> list[int]:
        """Replace the scene's objects with ``spec``'s and let them settle; returns their body ids.

        Deterministic for a given spec and robot pose: the only randomness (orientations when
        dropped) comes from ``spec.seed``. The robot stays where it is (``start_case`` homes it first).
        """
        self.clear_scene()
        self.set_background(spec.background)
        rng = np.random.default_rng(spec.seed)
        for placed in spec.objects:
            obj = catalog.get(placed.name)
            if placed.restyled:
                self._placed.append(self._create_restyled(obj, placed, spec.drop_height, rng))
            else:
                self._placed.append(_Placed(self._create_object(obj, placed.x, placed.y, placed.yaw,
                                                                spec.drop_height, rng), obj))
        self.settle()
        return [pl.body_id for pl in self._placed]

    def settle(self, max_s: float = SETTLE_MAX_S, min_s: float = SETTLE_MIN_S) -> None:
        """Step until every scene object is at rest (or ``max_s`` of simulated time has passed)."""
        self.step(int(round(min_s / TIME_STEP)))
        check_every = 12
        for _ in range(int((max_s - min_s) / (check_every * TIME_STEP))):
            if all(self._at_rest(body) for body in [pl.body_id for pl in self._placed] + self._clutter):
                return
            self.step(check_every)

    def add_clutter(self, items: Sequence[Clutter], clearance_m: float = 0.08) -> list[int]:
        """Drop ``items`` among the scene's objects and let everything settle; returns their body ids.

        They are not scene objects: ``objects()`` leaves them out, so no instruction names them and no
        check counts them, but the camera sees them and the hand can hit them. An item within
        ``clearance_m`` of a scene object (or of an item already dropped) is left out, so that clutter never
        hides a target or stands where it is grasped.
        """
        import pybullet_data

        p, c = self._p, self.client
        taken = [pos[:2] for pos in (p.getBasePositionAndOrientation(pl.body_id, physicsClientId=c)[0]
                                     for pl in self._placed)]
        for item in items:
            if any(math.hypot(item.x - x, item.y - y) < clearance_m for x, y in taken):
                continue
            urdf = str(Path(pybullet_data.getDataPath(), "random_urdfs", f"{item.mesh:03d}", f"{item.mesh:03d}.urdf"))
            orn = p.getQuaternionFromEuler((0.0, 0.0, item.yaw))
            body = p.loadURDF(urdf, basePosition=(item.x, item.y, self.table_z + 0.1), baseOrientation=orn,
                              physicsClientId=c)
            lo, hi = p.getAABB(body, physicsClientId=c)
            longest = max(h - l for h, l in zip(hi, lo))
            p.removeBody(body, physicsClientId=c)  # loaded again at the size asked for
            scale = item.size_m / longest
            body = p.loadURDF(urdf, basePosition=(item.x, item.y, self.table_z + 0.01 + scale * longest),
                              baseOrientation=orn, globalScaling=scale, physicsClientId=c)
            p.changeDynamics(body, -1, lateralFriction=LATERAL_FRICTION, rollingFriction=ROLLING_FRICTION,
                             spinningFriction=SPINNING_FRICTION, restitution=RESTITUTION, physicsClientId=c)
            self._clutter.append(body)
            taken.append((item.x, item.y))
        self.settle()
        return list(self._clutter)

    def _at_rest(self, body: int) -> bool:
        v, w = self._p.getBaseVelocity(body, physicsClientId=self.client)
        return max(np.abs(v).max(), np.abs(w).max() * 0.05) < SETTLE_SPEED

    def _create_object(self, obj: catalog.CatalogObject, x: float, y: float, yaw: float,
                       drop_height: float, rng: np.random.Generator) -> int:
        p, c = self._p, self.client
        g = obj.geometry
        if g == "box":
            he = [s / 2 for s in obj.size]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=obj.rgba, physicsClientId=c)
        elif g == "cylinder":
            r, h = obj.size
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=obj.rgba, physicsClientId=c)
        elif g == "sphere":
            (r,) = obj.size
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=r, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=r, rgbaColor=obj.rgba, physicsClientId=c)
        else:  # capsule
            r, length = obj.size
            col = p.createCollisionShape(p.GEOM_CAPSULE, radius=r, height=length, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_CAPSULE, radius=r, length=length, rgbaColor=obj.rgba, physicsClientId=c)
        if g == "capsule":
            # Lying on its side: the capsule's axis (pybullet: local z) along the object's yawed x axis.
            orn = p.getQuaternionFromEuler((0.0, math.pi / 2, yaw))
        else:
            orn = p.getQuaternionFromEuler((0.0, 0.0, yaw))
        z = self.table_z + obj.height / 2  # resting on the table (0.0 + h / 2 is h / 2 to the bit)
        if drop_height > 0:
            z += drop_height
            tilt = rng.uniform(-math.pi, math.pi, size=2) if g != "capsule" else rng.uniform(-0.5, 0.5, size=2)
            extra = p.getQuaternionFromEuler((float(tilt[0]), float(tilt[1]), 0.0))
            _, orn = p.multiplyTransforms((0, 0, 0), extra, (0, 0, 0), orn)
            z += 0.5 * max(obj.size)  # room for a tilted object to clear the table
        body = p.createMultiBody(
            baseMass=obj.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            basePosition=(x, y, z), baseOrientation=orn, physicsClientId=c,
        )
        p.changeDynamics(
            body, -1, lateralFriction=LATERAL_FRICTION, spinningFriction=SPINNING_FRICTION,
            rollingFriction=ROLLING_FRICTION, restitution=RESTITUTION, physicsClientId=c,
        )
        return body

    def _create_restyled(self, obj: catalog.CatalogObject, placed: PlacedObject, drop_height: float,
                         rng: np.random.Generator) -> _Placed:
        """``obj`` scaled, recoloured, textured or as its look-alike mesh (see PlacedObject); draws from
        ``rng`` as ``_create_object`` does, so a scene drops the same whatever it looks like."""
        from ogrg_robot.sim import meshes

        p, c = self._p, self.client
        s = float(placed.scale)
        rgba = (*placed.rgb, 1.0) if placed.rgb is not None else obj.rgba
        points = None
        if placed.mesh:
            mesh = meshes.object_mesh(obj)
            col = self._mesh_shape(mesh.collision, s, collision=True)
            vis = self._mesh_shape(mesh.visual, s, collision=False)
            points = mesh.points * s
            orn = p.getQuaternionFromEuler((0.0, 0.0, placed.yaw))  # built resting: yaw only
        else:
            col = self._primitive_collision(obj, s)
            # A textured primitive needs texture coordinates: its own shape as a mesh.
            vis = (self._mesh_shape(meshes.primitive_mesh(obj).visual, s, collision=False) if placed.texture
                   is not None else self._primitive_visual(obj, s, rgba))
            pitch = math.pi / 2 if obj.geometry == "capsule" else 0.0  # a capsule lies on its side
            orn = p.getQuaternionFromEuler((0.0, pitch, placed.yaw))
        z = self.table_z + s * obj.height / 2
        if drop_height > 0:
            z += drop_height
            lying = obj.geometry == "capsule"
            tilt = rng.uniform(-math.pi, math.pi, size=2) if not lying else rng.uniform(-0.5, 0.5, size=2)
            extra = p.getQuaternionFromEuler((float(tilt[0]), float(tilt[1]), 0.0))
            _, orn = p.multiplyTransforms((0, 0, 0), extra, (0, 0, 0), orn)
            z += 0.5 * s * max(obj.size)
        body = p.createMultiBody(
            baseMass=obj.mass * s**3, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
            basePosition=(placed.x, placed.y, z), baseOrientation=orn, physicsClientId=c,
        )
        p.changeDynamics(
            body, -1, lateralFriction=LATERAL_FRICTION, spinningFriction=SPINNING_FRICTION,
            rollingFriction=ROLLING_FRICTION, restitution=RESTITUTION, physicsClientId=c,
        )
        if placed.texture is not None:
            p.changeVisualShape(body, -1, textureUniqueId=self._object_texture(placed.texture), rgbaColor=rgba,
                                physicsClientId=c)
        elif placed.mesh:
            p.changeVisualShape(body, -1, rgbaColor=rgba, physicsClientId=c)
        return _Placed(body, obj, s, points)

    def _primitive_collision(self, obj: catalog.CatalogObject, s: float) -> int:
        p, c = self._p, self.client
        size = [s * v for v in obj.size]
        if obj.geometry == "box":
            return p.createCollisionShape(p.GEOM_BOX, halfExtents=[v / 2 for v in size], physicsClientId=c)
        if obj.geometry == "cylinder":
            return p.createCollisionShape(p.GEOM_CYLINDER, radius=size[0], height=size[1], physicsClientId=c)
        if obj.geometry == "sphere":
            return p.createCollisionShape(p.GEOM_SPHERE, radius=size[0], physicsClientId=c)
        return p.createCollisionShape(p.GEOM_CAPSULE, radius=size[0], height=size[1], physicsClientId=c)

    def _primitive_visual(self, obj: catalog.CatalogObject, s: float, rgba: Sequence[float]) -> int:
        p, c = self._p, self.client
        size = [s * v for v in obj.size]
        if obj.geometry == "box":
            return p.createVisualShape(p.GEOM_BOX, halfExtents=[v / 2 for v in size], rgbaColor=rgba,
                                       physicsClientId=c)
        if obj.geometry == "cylinder":
            return p.createVisualShape(p.GEOM_CYLINDER, radius=size[0], length=size[1], rgbaColor=rgba,
                                       physicsClientId=c)
        if obj.geometry == "sphere":
            return p.createVisualShape(p.GEOM_SPHERE, radius=size[0], rgbaColor=rgba, physicsClientId=c)
        return p.createVisualShape(p.GEOM_CAPSULE, radius=size[0], length=size[1], rgbaColor=rgba,
                                   physicsClientId=c)

    def _mesh_shape(self, path: Path, scale: float, collision: bool) -> int:
        key = (f"{'col' if collision else 'vis'}:{path}", round(scale, 4))
        if key not in self._mesh_shapes:
            p, c = self._p, self.client
            make = p.createCollisionShape if collision else p.createVisualShape
            shape = make(p.GEOM_MESH, fileName=str(path), meshScale=[scale] * 3, physicsClientId=c)
            if shape < 0:
                raise OgrgError(f"pybullet could not load the mesh {path}; delete it to rebuild it")
            self._mesh_shapes[key] = shape
        return self._mesh_shapes[key]

    def _object_texture(self, index: int) -> int:
        from ogrg_robot.sim import textures

        if index not in self._object_texture_ids:
            path = textures.object_texture_path(index)
            tex = self._p.loadTexture(str(path), physicsClientId=self.client)
            if tex < 0:
                raise OgrgError(f"pybullet could not load the object texture {path}; delete it to regenerate")
            self._object_texture_ids[index] = tex
        return self._object_texture_ids[index]

    # -- ground truth (SceneTruth) -------------------------------------------------------

    def object_ids(self) -> list[int]:
        return [pl.body_id for pl in self._placed]

    def catalog_object(self, instance_id: int) -> catalog.CatalogObject:
        for pl in self._placed:
            if pl.body_id == instance_id:
                return pl.spec
        raise OgrgError(f"no scene object has instance id {instance_id}; ids: {self.object_ids()}")

    def objects(self) -> list[SceneObject]:
        out = []
        for pl in self._placed:
            pos, _ = self._p.getBasePositionAndOrientation(pl.body_id, physicsClientId=self.client)
            x, y, z = (float(v) for v in pos)
            out.append(SceneObject(instance_id=pl.body_id, name=pl.spec.name, position=(x, y, z)))
        return out

    def pose(self, instance_id: int) -> np.ndarray:
        """T_base_object of a scene object (4x4)."""
        pos, orn = self._p.getBasePositionAndOrientation(instance_id, physicsClientId=self.client)
        T = np.eye(4)
        T[:3, :3] = np.array(self._p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        T[:3, 3] = pos
        return T

    def lowest_point(self, instance_id: int) -> float:
        """The z (base frame) of the object's lowest point, exact for its primitive shape (and a mesh's hull
        vertices): ``table_z`` for an object resting on the table."""
        placed = next((pl for pl in self._placed if pl.body_id == instance_id), None)
        if placed is None:
            raise OgrgError(f"no scene object has instance id {instance_id}; ids: {self.object_ids()}")
        obj = placed.spec
        T = self.pose(instance_id)
        R, z0 = T[:3, :3], T[2, 3]
        if placed.points is not None:
            return float(z0 + (placed.points @ R[2, :]).min())
        axis_z = R[2, :]  # the z components of the object's local axes
        size = obj.size if placed.scale == 1.0 else tuple(placed.scale * v for v in obj.size)
        if obj.geometry == "box":
            return float(z0 - 0.5 * np.abs(axis_z) @ np.asarray(size))
        if obj.geometry == "sphere":
            return float(z0 - size[0])
        r, length = size
        c = abs(axis_z[2])  # cos of the angle between the shape's axis and vertical
        if obj.geometry == "cylinder":
            return float(z0 - (0.5 * length * c + r * math.sqrt(max(0.0, 1 - c * c))))
        return float(z0 - (0.5 * length * c + r))  # capsule

    def lifted(self, min_height: float = 0.05) -> list[int]:
        """Ids of the objects whose lowest point is at least ``min_height`` above the table."""
        return [pl.body_id for pl in self._placed if self.lowest_point(pl.body_id) - self.table_z >= min_height]


def _disconnect(p: ModuleType, client: int) -> None:
    try:
        p.disconnect(physicsClientId=client)
    except Exception:  # noqa: BLE001 - already gone
        pass
