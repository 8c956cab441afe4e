"""Whole-arm collision checking of joint paths with Pinocchio's collision models (coal).

The arm's links come from the URDF's collision meshes (as convex hulls), the tool from the rig's
``[tool]`` (boxes for its body and fingers) or the URDF's Franka Hand, and the world from the table,
the rig's ``[[obstacles]]`` and, after a grasp, the held object as a box hanging from the tool point.
Checked pairs: every link against every other link except its neighbours in the chain (they touch
by construction), and every moving body against the world (not the base, which stands on the table).

Paths are checked as continuous polylines through their samples, not only at the samples: the
distance to the nearest contact bounds how far along the path the next query may be without missing
one (conservative advancement), since a point of the arm moves at most ``sum_j R_j |dq_j|``, with
``R_j`` an upper bound of its distance from joint j. Every sample, and every point between two, is
covered, and a path far from everything costs a few queries whatever its number of samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ogrg_robot.hardware import JointTrajectory
from ogrg_robot.motion.geometry import Obstacle, Tool
from ogrg_robot.motion.kinematics import ArmKinematics

# Geometries of the URDF's Franka Hand, replaced by a rig's [tool].
_HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
_FINGERS = ("panda_leftfinger", "panda_rightfinger", "tool_finger_left", "tool_finger_right")
_TABLE_SIZE = 4.0  # m: the table's extent around the base, beyond the arm's reach
_CONTACT = 1e-4  # m: a distance below this counts as a contact (conservative advancement would stall)


@dataclass(frozen=True)
class HeldBox:
    """The held object as a box in the tool frame: centred on the tool axis, hanging ``depth`` down tool z."""

    width: float  # m along tool x and y
    depth: float  # m from the tool point along tool z

    @classmethod
    def from_grasp(cls, T_base_grasp: np.ndarray, table_z: float, width: float, clearance: float) -> HeldBox:
        """The object a grasp at ``T_base_grasp`` would lift: from the tool point down to ``clearance`` above the
        table (along tool z), as wide as the open fingers."""
        T = np.asarray(T_base_grasp, dtype=float)
        down = -float(T[2, 2])  # how much tool z points down
        height = float(T[2, 3]) - table_z - clearance
        depth = height / down if down > 1e-3 else 0.0
        return cls(width=float(width), depth=max(depth, 1e-3))


@dataclass(frozen=True)
class Contact:
    """Where a path first comes too close: the two bodies, their distance (<= 0: touching), the sample near it."""

    first: str
    second: str
    distance: float
    sample: int  # index of the trajectory sample at or just before the contact

    def describe(self) -> str:
        return f"{self.first} would hit {self.second}"

    @property
    def hint(self) -> str:
        if self.second.startswith("panda_") or self.second.startswith("tool_"):
            return "the arm would hit itself: grasp elsewhere, or change home_q / place_q"
        return "move the obstacle (or correct [[obstacles]] in the rig file), or grasp elsewhere"


class CollisionChecker:
    """Checks joint paths of one arm, its tool and its world (table at ``table_z``, ``obstacles``).

    ``clearance`` is kept between the world and every moving body except the fingers and the held
    object against the table: those go down to the table by design, and the fingertips' own floor
    margin (``Workspace.floor_margin``) is checked by the planner.
    """

    def __init__(self, kinematics: ArmKinematics, table_z: float, obstacles: tuple[Obstacle, ...] = (),
                 clearance: float = 0.01) -> None:
        import coal
        import pinocchio as pin

        self._pin, self._coal = pin, coal
        self.kin = kinematics
        self.model = kinematics.model
        self.data = self.model.createData()
        self.table_z = float(table_z)
        self.clearance = float(clearance)
        package = str(kinematics.urdf.parent)
        geom = pin.buildGeomFromUrdf(self.model, str(kinematics.urdf), pin.COLLISION, package_dirs=[package])
        for obj in geom.geometryObjects:
            if hasattr(obj.geometry, "buildConvexRepresentation"):  # meshes: their convex hulls, fast and conservative
                obj.geometry.buildConvexRepresentation(False)
                obj.geometry = obj.geometry.convex
        if kinematics.tool is not None:
            for name in [o.name for o in geom.geometryObjects if _link_name(o.name) in _HAND_LINKS]:
                geom.removeGeometryObject(name)
            self._add_tool(geom, kinematics.tool)
        self._flange_frame = self.model.getFrameId(ArmKinematics.FLANGE_FRAME)
        self._tool_frame = kinematics.tool_frame_id
        self._world: list[int] = []  # the table with clearance and the obstacles
        self._bare_table = -1  # the table for the bodies that come down to it: fingers, the held object
        self._add_world(geom, obstacles)
        self.geom = geom
        self._set_pairs(geom)
        self.gdata = pin.GeometryData(geom)
        self._weights = self._pair_weights(geom)
        self._held: tuple[HeldBox, object, object, np.ndarray] | None = None  # the last held object's model

    # ---- building ---------------------------------------------------------------------------
    def _add_tool(self, geom, tool: Tool) -> None:
        pin, coal = self._pin, self._coal
        flange = self.model.frames[self.model.getFrameId(ArmKinematics.FLANGE_FRAME)]
        T_tcp = tool.T_flange_tcp
        reach = tool.fingertip_beyond_tcp
        finger_top = float(T_tcp[2, 3]) + reach - tool.finger_length  # along flange z, for a tool pointing along it
        body_length = max(finger_top, 1e-3)
        parts = [("tool_body", coal.Box(tool.body_width, tool.body_width, body_length),
                  _translation(0.0, 0.0, 0.5 * body_length))]
        for name, side in (("tool_finger_left", 1.0), ("tool_finger_right", -1.0)):
            centre = np.array([0.0, side * (tool.finger_travel + 0.5 * tool.finger_thickness),
                               reach - 0.5 * tool.finger_length])
            parts.append((name, coal.Box(tool.finger_thickness, tool.finger_thickness, tool.finger_length),
                          T_tcp @ _translation(*centre)))
        for name, shape, T_flange in parts:
            placement = flange.placement * pin.SE3(T_flange[:3, :3], T_flange[:3, 3])
            geom.addGeometryObject(pin.GeometryObject(name, flange.parentJoint, placement, shape))

    def _add_world(self, geom, obstacles: tuple[Obstacle, ...]) -> None:
        pin, coal = self._pin, self._coal
        thick = 0.1
        for name, top in (("the table", self.table_z), ("the table's clearance", self.table_z + self.clearance)):
            box = coal.Box(_TABLE_SIZE, _TABLE_SIZE, thick)
            placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, top - 0.5 * thick]))
            index = geom.addGeometryObject(pin.GeometryObject(name, 0, placement, box))
            if self._bare_table < 0:
                self._bare_table = index
            else:
                self._world.append(index)
        c = self.clearance
        for obstacle in obstacles:
            if obstacle.shape == "box":
                assert obstacle.size is not None  # checked by Obstacle
                shape = coal.Box(*(float(s) + 2 * c for s in obstacle.size))
            else:
                assert obstacle.radius is not None and obstacle.length is not None
                shape = coal.Cylinder(float(obstacle.radius) + c, float(obstacle.length) + 2 * c)
            T = obstacle.T_base_obstacle
            obj = pin.GeometryObject(f"obstacle '{obstacle.name}'", 0, pin.SE3(T[:3, :3], T[:3, 3]), shape)
            self._world.append(geom.addGeometryObject(obj))

    def _arm_joint(self, obj) -> int:
        """The arm joint (0-7) a body moves with: the fingers move with the hand (joint 7)."""
        return min(int(obj.parentJoint), 7)

    def _set_pairs(self, geom, held: int | None = None) -> None:
        pin = self._pin
        geom.removeAllCollisionPairs()
        world = set(self._world) | {self._bare_table}
        margin_table = self._world[0]
        objects = list(geom.geometryObjects)
        for a in range(len(objects)):
            for b in range(a + 1, len(objects)):
                if a in world and b in world:
                    continue
                if a in world or b in world:
                    body, other = (b, a) if a in world else (a, b)
                    if self._arm_joint(objects[body]) == 0:
                        continue  # the base stands on the table; an obstacle in it is not a motion's fault
                    low = _link_name(objects[body].name) in _FINGERS or body == held
                    if (other == self._bare_table and not low) or (other == margin_table and low):
                        continue  # fingers and held object: the bare table; the rest: the table with clearance
                elif held in (a, b):
                    other = b if a == held else a
                    if self._arm_joint(objects[other]) >= 6:
                        continue  # the object is held by the hand, next to the wrist
                elif abs(self._arm_joint(objects[a]) - self._arm_joint(objects[b])) <= 1:
                    continue  # neighbours in the chain touch at their joint
                geom.addCollisionPair(pin.CollisionPair(a, b))

    def _with_held(self, held: HeldBox):
        """A copy of the collision model with the held object attached to the tool point, its data and pair
        weights; kept for the next call (a plan's lift and carry hold the same object)."""
        if self._held is not None and self._held[0] == held:
            return self._held[1:]
        pin, coal = self._pin, self._coal
        geom = self.geom.copy()
        tool = self.model.frames[self._tool_frame]
        T = _translation(0.0, 0.0, 0.5 * held.depth)
        placement = tool.placement * pin.SE3(T[:3, :3], T[:3, 3])
        index = geom.addGeometryObject(pin.GeometryObject(
            "the held object", tool.parentJoint, placement, coal.Box(held.width, held.width, held.depth)))
        self._set_pairs(geom, held=index)
        self._held = (held, geom, pin.GeometryData(geom), self._pair_weights(geom))
        return self._held[1:]

    # ---- checking ---------------------------------------------------------------------------
    def first_contact(self, trajectory: JointTrajectory, held: HeldBox | None = None) -> Contact | None:
        """The first contact along a trajectory's path (through every sample), or None when it is clear."""
        return self.first_contact_path(trajectory.q, held)

    def first_contact_path(self, q_path: np.ndarray, held: HeldBox | None = None) -> Contact | None:
        """The first contact along the joint path (N, 7), through its samples and the lines between them, or None.

        Conservative advancement: at a configuration where pair k is d_k apart, the path may go on as long as
        the pair's bound on how far its bodies moved (``weights[k] @ |dq|``, summed along the path) stays below
        d_k; the next distance query is made there, on a sample or between two.
        """
        pin = self._pin
        q_path = np.asarray(q_path, dtype=float)
        n = len(q_path)
        geom, gdata, weights = (self.geom, self.gdata, self._weights) if held is None else self._with_held(held)
        # swept[k, i]: pair k's bound on its bodies' motion from sample 0 to sample i
        swept = np.zeros((len(weights), n))
        if n > 1:
            steps = np.abs(np.diff(q_path, axis=0))
            for j in range(7):  # one joint at a time, not a BLAS product: its threads spin on a busy machine
                swept[:, 1:] += weights[:, j:j + 1] * steps[:, j]
            np.cumsum(swept[:, 1:], axis=1, out=swept[:, 1:])
        results = gdata.distanceResults
        q9 = self.kin.full_q(q_path[0])
        i, s = 0, 0.0  # the query point: a fraction s of the way from sample i to sample i + 1
        while True:
            q9[:7] = q_path[i] if s == 0.0 else q_path[i] + s * (q_path[i + 1] - q_path[i])
            pin.computeDistances(self.model, self.data, geom, gdata, q9)
            distance = np.fromiter((r.min_distance for r in results), float, len(weights))
            k = int(np.argmin(distance))
            if distance[k] <= _CONTACT:
                pair = geom.collisionPairs[k]
                a, b = (pair.second, pair.first) if pair.first in self._world else (pair.first, pair.second)
                return Contact(_link_name(geom.geometryObjects[a].name), _link_name(geom.geometryObjects[b].name),
                               float(distance[k]), i)
            if i == n - 1:
                return None
            here = swept[:, i] + s * (swept[:, i + 1] - swept[:, i])
            reach = here + distance  # no pair can close its gap before its swept bound gets here
            if np.all(swept[:, i + 1] < reach):
                i, s = _furthest(swept, reach, i + 1), 0.0
            else:
                piece = swept[:, i + 1] - swept[:, i]
                with np.errstate(divide="ignore"):
                    s += float(np.min(distance / piece))
                if s >= 1.0:
                    i, s = i + 1, 0.0

    def _pair_weights(self, geom) -> np.ndarray:
        """(pairs, 7): a pair's bodies come closer by at most ``weights[k] @ |dq|`` when the joints move by dq.

        A body against the world moves with every joint up to its own; two links move relative to each other
        only with the joints between them (the rest moves both rigidly)."""
        radii = self._body_radii(geom)
        joints = [self._arm_joint(o) for o in geom.geometryObjects]
        out = np.zeros((len(geom.collisionPairs), 7))
        for k, pair in enumerate(geom.collisionPairs):
            a, b = pair.first, pair.second
            if joints[a] > joints[b]:
                a, b = b, a
            out[k] = radii[b]
            out[k, :joints[a]] = 0.0  # joints 1..joints[a] carry both bodies
        return out

    def _body_radii(self, geom) -> np.ndarray:
        """(geometries, 7): an upper bound of each body's distance from each joint's axis (0 for joints it does
        not move with)."""
        model = self.model
        radii = np.zeros((len(geom.geometryObjects), 7))
        for i, obj in enumerate(geom.geometryObjects):
            joint = int(obj.parentJoint)
            obj.geometry.computeLocalAABB()
            reach = float(np.linalg.norm(obj.placement.translation + obj.placement.rotation @ obj.geometry.aabb_center))
            reach += float(obj.geometry.aabb_radius)
            # Walk up the chain: the distance from joint j to the body is at most the links in between plus its reach.
            while joint > 0:
                if joint <= 7:
                    radii[i, joint - 1] = reach
                reach += float(np.linalg.norm(model.jointPlacements[joint].translation))
                joint = int(model.parents[joint])
        return radii


def _translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _link_name(geometry_name: str) -> str:
    """pinocchio names a URDF link's collision geometry '<link>_<n>'."""
    head, _, tail = geometry_name.rpartition("_")
    return head if head and tail.isdigit() else geometry_name


def _furthest(swept: np.ndarray, reach: np.ndarray, known: int) -> int:
    """The last sample j >= ``known`` with every pair's swept bound below its reach (``known`` is one): galloping,
    then bisection, so a long path far from every obstacle costs a few column tests."""
    n = swept.shape[1]
    good, step = known, 1
    bad = n
    while good + step < n:
        if np.all(swept[:, good + step] < reach):
            good += step
            step *= 2
        else:
            bad = good + step
            break
    while bad - good > 1:
        mid = (good + bad) // 2
        if np.all(swept[:, mid] < reach):
            good = mid
        else:
            bad = mid
    return good
