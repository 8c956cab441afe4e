"""The simulated rig: world, camera, arm and soft gripper in pybullet (DIRECT mode)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import JointTrajectory
from ogrg_robot.rig import PANDA_HOME_Q, open_rig, sim_config
from ogrg_robot.sim import catalog, textures
from ogrg_robot.sim.arm import SimArm
from ogrg_robot.sim.camera import SimCamera, covers_workspace, look_down_pose
from ogrg_robot.sim.gripper import SoftGripper
from ogrg_robot.sim.rig import SimRig, open_sim_rig
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y, PlacedObject, SceneSpec
from ogrg_robot.sim.world import SimWorld

FEW_OBJECTS = (
    PlacedObject("mustard_bottle", 0.62, 0.10, 0.3),
    PlacedObject("sponge", 0.45, -0.08, 1.0),
    PlacedObject("apple", 0.50, 0.12, 0.0),
    PlacedObject("banana", 0.66, -0.12, 0.5),
    PlacedObject("red_cup", 0.40, 0.02, 0.0),
)


def quintic(q0, q1, duration: float, dt: float = 0.004, label: str = "test") -> JointTrajectory:
    """A rest-to-rest minimum-jerk joint trajectory, sampled every ``dt``."""
    t = np.arange(0.0, duration, dt)
    t = np.append(t, duration)
    s = t / duration
    h = 10 * s**3 - 15 * s**4 + 6 * s**5
    dh = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddh = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = np.asarray(q1, float) - np.asarray(q0, float)
    return JointTrajectory(t, q0 + h[:, None] * d, dh[:, None] * d, ddh[:, None] * d, label=label)


def top_down_ik(world: SimWorld, position, yaw: float = 0.0, rest=PANDA_HOME_Q) -> np.ndarray:
    """Joint angles putting panda_grasptarget at ``position``, pointing down (pybullet's IK, tests only)."""
    lo = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973, 0.0, 0.0]
    hi = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973, 0.04, 0.04]
    q = p.calculateInverseKinematics(
        world.robot_id, world.link_index("panda_grasptarget"), list(position),
        p.getQuaternionFromEuler((math.pi, 0.0, yaw)),
        lowerLimits=lo, upperLimits=hi, jointRanges=[b - a for a, b in zip(lo, hi)],
        restPoses=list(rest) + [0.04, 0.04], maxNumIterations=200, residualThreshold=1e-6,
        physicsClientId=world.client,
    )
    return np.array(q[:7])


def tool_position(world: SimWorld) -> np.ndarray:
    state = p.getLinkState(world.robot_id, world.link_index("panda_grasptarget"), physicsClientId=world.client)
    return np.array(state[4])


def project(camera: SimCamera, p_base) -> tuple[float, float, float]:
    k = camera.intrinsics
    x, y, z, _ = np.linalg.inv(camera.T_base_camera) @ np.array([*p_base, 1.0])
    return k.fx * x / z + k.cx, k.fy * y / z + k.cy, z


@pytest.fixture
def sim_world():
    world = SimWorld()
    world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    yield world
    world.close()


def test_depth_at_the_table_is_the_camera_height(sim_world):
    sim_world.set_background(0)
    for height in (0.75, 0.9):
        camera = SimCamera(sim_world, T_base_camera=look_down_pose((0.55, 0.0, height)))
        r = camera.render()
        table = r.body == sim_world.table_id
        assert table.mean() > 0.95  # the arm at home leaves the view to the table
        assert np.nanmax(np.abs(r.depth[table] - height)) < 0.002
        assert np.all(np.isfinite(camera.capture().depth[table]))


def test_depth_at_an_object_top_is_metric(sim_world):
    box = catalog.get("mustard_bottle")
    sim_world.load_scene(SceneSpec(objects=(PlacedObject(box.name, 0.5, -0.05, 0.0),)))
    camera = SimCamera(sim_world)
    u, v, _ = project(camera, (0.5, -0.05, box.height))
    frame = camera.capture()
    assert abs(frame.depth[round(v), round(u)] - (0.75 - box.height)) < 0.002


def test_segmentation_marks_each_object_with_its_instance_id(sim_world):
    sim_world.load_scene(SceneSpec(objects=FEW_OBJECTS))
    camera = SimCamera(sim_world)
    frame = camera.capture()
    objects = sim_world.objects()
    assert sorted(np.unique(frame.segmentation)) == sorted([-1] + [o.instance_id for o in objects])
    for obj in objects:
        spec = catalog.get(obj.name)
        top = (obj.position[0], obj.position[1], obj.position[2] + spec.height / 2)
        u, v, _ = project(camera, top)
        assert frame.segmentation[round(v), round(u)] == obj.instance_id, obj.name
        # The mask is about as large as the object's top seen from the camera, not a stray pixel.
        assert (frame.segmentation == obj.instance_id).sum() > 200, obj.name
    # The table is background in the frame, but the raw render still tells it apart.
    r = camera.render()
    assert np.all(frame.segmentation[r.body == sim_world.table_id] == -1)
    assert (r.body == sim_world.table_id).any()


def test_a_case_starts_from_the_same_scene_whatever_the_last_one_left():
    """An arm left low over the table (a blocked grasp) must not push the next case's objects as they settle."""
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import limits_for

    spec = SceneSpec(objects=FEW_OBJECTS, seed=3, drop_height=0.1, background=5)
    kinematics = ArmKinematics()
    T_low = kinematics.fk(np.asarray(PANDA_HOME_Q))
    T_low[:3, 3] = [0.50, 0.12, 0.04]  # the hand just above the apple
    q_low = kinematics.ik(T_low, np.asarray(PANDA_HOME_Q), limits_for("panda")).q
    with SimWorld() as world:
        world.start_case(spec, PANDA_HOME_Q)
        first = np.array([o.position for o in world.objects()])
        world.reset_robot(q_low, finger_opening=0.0)
        world.start_case(spec, PANDA_HOME_Q)
        np.testing.assert_allclose([o.position for o in world.objects()], first, atol=1e-9)
        np.testing.assert_allclose(world.arm_q(), PANDA_HOME_Q, atol=1e-4)  # held there (it sags a little)
        world.reset_robot(q_low, finger_opening=0.0)
        world.load_scene(spec)  # what a case got before: the arm where the last one stopped
        moved = np.array([o.position for o in world.objects()])
        assert np.abs(moved - first).max() > 0.005


def test_load_scene_is_deterministic_for_a_seed():
    spec = SceneSpec(objects=FEW_OBJECTS, seed=3, drop_height=0.1, background=5)
    with SimWorld() as a, SimWorld() as b:
        a.reset_robot(PANDA_HOME_Q)
        b.reset_robot(PANDA_HOME_Q)
        a.load_scene(spec)
        first = np.array([o.position for o in a.objects()])
        # Another scene in between, then the same spec again, and the same spec in a fresh world.
        a.load_scene(SceneSpec(objects=FEW_OBJECTS[:2], seed=9, drop_height=0.2))
        assert len(a.objects()) == 2
        a.load_scene(spec)
        b.load_scene(spec)
        again = np.array([o.position for o in a.objects()])
        fresh = np.array([o.position for o in b.objects()])
        np.testing.assert_allclose(again, first, atol=1e-9)
        np.testing.assert_allclose(fresh, first, atol=1e-9)
        assert all(o.position[2] < 0.1 for o in a.objects())  # they fell and came to rest
        b.load_scene(SceneSpec(objects=FEW_OBJECTS, seed=4, drop_height=0.1, background=5))
        other_seed = np.array([o.position for o in b.objects()])
        assert np.abs(other_seed - first).max() > 1e-3


def test_objects_rest_where_the_scene_puts_them(sim_world):
    sim_world.load_scene(SceneSpec(objects=FEW_OBJECTS))
    for placed, obj in zip(FEW_OBJECTS, sim_world.objects()):
        assert obj.name == placed.name
        assert np.hypot(obj.position[0] - placed.x, obj.position[1] - placed.y) < 0.005
        assert abs(sim_world.lowest_point(obj.instance_id)) < 0.002  # on the table, not in it
    assert sim_world.lifted() == []


def test_camera_convention_larger_x_is_higher_larger_y_is_left(sim_world):
    camera = SimCamera(sim_world)
    centroids = {}
    for x, y in [(0.45, 0.0), (0.65, 0.0), (0.55, -0.12), (0.55, 0.12)]:
        sim_world.load_scene(SceneSpec(objects=(PlacedObject("dice", x, y, 0.0),)))
        (obj,) = sim_world.objects()
        vs, us = np.nonzero(camera.capture().segmentation == obj.instance_id)
        centroids[(x, y)] = (us.mean(), vs.mean())
        # Roughly where the pinhole model puts its top (its sides shift the centroid a little).
        u, v, _ = project(camera, (x, y, 0.035))
        assert abs(us.mean() - u) < 2.0 and abs(vs.mean() - v) < 2.0
    assert centroids[(0.65, 0.0)][1] < centroids[(0.45, 0.0)][1] - 20  # larger x: higher in the image
    assert centroids[(0.55, 0.12)][0] < centroids[(0.55, -0.12)][0] - 20  # larger y: further left
    assert covers_workspace(camera)


def test_render_matches_the_pinhole_model_to_a_fraction_of_a_pixel(sim_world):
    """Thin plates at random places: their centroids land where K and T_base_camera project them."""
    camera = SimCamera(sim_world)
    c = sim_world.client
    half = (0.04, 0.03, 0.0005)
    plate = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c),
        baseVisualShapeIndex=p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c),
        physicsClientId=c,
    )
    rng = np.random.default_rng(0)
    offsets = []
    for _ in range(12):
        x, y = rng.uniform(*WORKSPACE_X), rng.uniform(*WORKSPACE_Y)
        p.resetBasePositionAndOrientation(plate, (x, y, 0.001), (0, 0, 0, 1), physicsClientId=c)
        vs, us = np.nonzero(camera.render().body == plate)
        u, v, _ = project(camera, (x, y, 0.0015))
        offsets.append((us.mean() - u, vs.mean() - v))
    offsets = np.array(offsets)
    assert np.abs(offsets).max() < 0.7  # pixel quantisation of each plate's edges
    assert np.abs(offsets.mean(axis=0)).max() < 0.2  # no systematic half-pixel shift


def test_home_pose_does_not_occlude_the_workspace():
    rig = open_rig(sim_config(), seed=0, scene=SceneSpec(objects=FEW_OBJECTS))
    try:
        world = rig.world
        np.testing.assert_allclose(rig.arm.joint_state().q, PANDA_HOME_Q, atol=2e-3)
        r = rig.camera.render()
        k = rig.camera.intrinsics
        corners = [project(rig.camera, (x, y, 0.0))[:2] for x in WORKSPACE_X for y in WORKSPACE_Y]
        u0, v0 = np.floor(np.min(corners, axis=0)).astype(int)
        u1, v1 = np.ceil(np.max(corners, axis=0)).astype(int)
        assert 0 <= u0 and 0 <= v0 and u1 < k.width and v1 < k.height
        assert not (r.body[v0:v1 + 1, u0:u1 + 1] == world.robot_id).any()
        assert rig.truth is world and {o.name for o in world.objects()} == {o.name for o in FEW_OBJECTS}
    finally:
        rig.close()
        rig.world.close()


def test_open_rig_passes_its_options_to_the_simulated_rig():
    T = look_down_pose((0.5, 0.05, 0.8))
    options = dict(seed=3, scene=SceneSpec(objects=FEW_OBJECTS[:2]), camera_size=(64, 48), T_base_camera=T)
    via_registry, direct = open_rig(sim_config(), **options), open_sim_rig(sim_config(), **options)
    try:
        assert isinstance(via_registry, SimRig)
        a, b = via_registry.camera.capture(), direct.camera.capture()
        assert a.rgb.shape == (48, 64, 3) and np.allclose(a.T_base_camera, T)
        np.testing.assert_array_equal(a.rgb, b.rgb)
    finally:
        via_registry.close()
        direct.close()


def test_open_rig_refuses_an_option_the_simulated_rig_lacks():
    with pytest.raises(OgrgError, match=r"^rig driver 'sim' has unknown key 'sede'; allowed: seed, scene, camera_size, "
                                        r"T_base_camera$"):
        open_rig(sim_config(), sede=1)
    with pytest.raises(OgrgError, match=r"^rig driver 'sim' camera_size must be a list of 2 integers, got \(320.5, 240\)$"):
        open_rig(sim_config(), camera_size=(320.5, 240))


def test_follow_ends_within_tolerance_and_records_sim_time(sim_world):
    arm = SimArm(sim_world)
    start = arm.joint_state()
    target = np.asarray(PANDA_HOME_Q) + np.array([0.4, 0.3, -0.3, 0.4, 0.5, -0.3, 0.6])
    result = arm.follow(quintic(start.q, target, 1.0))
    end = arm.joint_state()
    assert np.abs(end.q - target).max() < 2e-3
    assert np.abs(end.dq).max() < 0.02
    stamps = np.array([s.timestamp for s in result.states])
    assert np.all(np.diff(stamps) > 0)
    assert stamps[-1] - stamps[0] == pytest.approx(1.0, abs=0.3)
    assert np.median(np.diff(stamps)) == pytest.approx(0.01, abs=0.003)
    assert len(result.states) >= 90


def test_collision_with_the_table_raises_and_the_arm_holds(sim_world):
    arm = SimArm(sim_world)
    above = top_down_ik(sim_world, (0.5, 0.0, 0.15))
    below = top_down_ik(sim_world, (0.5, 0.0, -0.10), rest=above)  # 10 cm into the table
    arm.follow(quintic(arm.joint_state().q, above, 1.0))
    with pytest.raises(DriverError, match="blocked"):
        arm.follow(quintic(arm.joint_state().q, below, 1.0))
    assert tool_position(sim_world)[2] > -0.02
    held = arm.joint_state().q
    sim_world.step(120)
    assert np.abs(arm.joint_state().q - held).max() < 2e-3


def test_pressing_the_palm_onto_an_object_raises(sim_world):
    """A grasp too deep for a tall object: the palm lands on its top and the arm cannot finish."""
    bottle = catalog.get("mustard_bottle")
    sim_world.load_scene(SceneSpec(objects=(PlacedObject(bottle.name, 0.55, 0.0, 0.0),)))
    arm = SimArm(sim_world)
    above = top_down_ik(sim_world, (0.55, 0.0, 0.25))
    too_deep = top_down_ik(sim_world, (0.55, 0.0, bottle.height / 2), rest=above)  # palm 3.5 cm above the tool
    arm.follow(quintic(arm.joint_state().q, above, 1.0))
    with pytest.raises(DriverError, match="blocked"):
        arm.follow(quintic(arm.joint_state().q, too_deep, 1.0))


def test_keyboard_interrupt_propagates_and_the_arm_holds(sim_world, monkeypatch):
    arm = SimArm(sim_world)
    real_step, steps = sim_world.step, []

    def step_then_interrupt(n: int = 1):
        real_step(n)
        steps.append(n)
        if len(steps) == 100:
            raise KeyboardInterrupt

    monkeypatch.setattr(sim_world, "step", step_then_interrupt)
    target = np.asarray(PANDA_HOME_Q) + 0.5
    with pytest.raises(KeyboardInterrupt):
        arm.follow(quintic(arm.joint_state().q, target, 1.0))
    monkeypatch.undo()
    stopped = arm.joint_state().q
    assert np.abs(stopped - target).max() > 0.2  # it stopped part way
    sim_world.step(240)
    assert np.abs(arm.joint_state().q - stopped).max() < 0.01  # and stays there


def test_soft_gripper_closing_and_lifting_picks_the_object(sim_world):
    spec = catalog.get("mustard_bottle")
    sim_world.load_scene(SceneSpec(objects=(PlacedObject(spec.name, 0.55, 0.05, 0.0), PlacedObject("apple", 0.45, -0.1, 0.0))))
    bottle, apple = sim_world.objects()
    arm, gripper = SimArm(sim_world), SoftGripper(sim_world)
    assert gripper.kind == "soft" and gripper.width() is None and gripper.holding() is None
    gripper.open()
    x, y = bottle.position[:2]
    grasp_z = spec.height - 0.025  # the fingers close 2.5 cm below the top; the palm stays above it
    above = top_down_ik(sim_world, (x, y, grasp_z + 0.15))
    at = top_down_ik(sim_world, (x, y, grasp_z), rest=above)
    arm.follow(quintic(arm.joint_state().q, above, 1.0))
    arm.follow(quintic(arm.joint_state().q, at, 0.8))
    q_before_close = arm.joint_state().q
    t0 = sim_world.time
    gripper.close()
    assert gripper.is_closed
    assert sim_world.time - t0 == pytest.approx(0.3, abs=sim_world.time_step)
    assert np.abs(arm.joint_state().q - q_before_close).max() < 2e-3  # the arm held still
    # Compliant: the fingers stop on the bottle (4.5 cm thick), they do not go through it.
    assert sim_world.finger_q().sum() == pytest.approx(0.045, abs=0.004)
    arm.follow(quintic(arm.joint_state().q, above, 0.8))
    sim_world.step(240)  # held for a second
    assert sim_world.lifted(0.05) == [bottle.instance_id]
    assert sim_world.objects()[0].position[2] > 0.15
    t0 = sim_world.time
    gripper.open()
    assert not gripper.is_closed and sim_world.time - t0 == pytest.approx(0.2, abs=sim_world.time_step)
    sim_world.step(240)
    assert sim_world.lifted() == []
    assert apple.instance_id in [o.instance_id for o in sim_world.objects()]


def test_soft_gripper_closes_fully_on_nothing(sim_world):
    gripper = SoftGripper(sim_world)
    gripper.close()
    assert sim_world.finger_q().max() < 0.003
    gripper.open()
    np.testing.assert_allclose(sim_world.finger_q(), [0.04, 0.04], atol=0.002)


def test_textured_body_attached_to_the_hand_is_rendered(sim_world):
    """A calibration board fixed to the hand shows its texture in the image and follows the arm."""
    arm = SimArm(sim_world)
    arm.follow(quintic(arm.joint_state().q, top_down_ik(sim_world, (0.55, 0.0, 0.3)), 1.0))
    c = sim_world.client
    hand = sim_world.link_index("panda_hand")
    # Beside the hand (along its y axis), so that the camera above sees the board's face.
    # Constraint frames are relative to the link's centre of mass frame; the board starts
    # exactly there, so the constraint does not yank the wrist.
    offset = (0.0, 0.13, 0.0)
    com_pos, com_orn = p.getLinkState(sim_world.robot_id, hand, physicsClientId=c)[:2]
    start_pos, start_orn = p.multiplyTransforms(com_pos, com_orn, offset, (0, 0, 0, 1))
    half = (0.06, 0.06, 0.002)
    board = p.createMultiBody(
        baseMass=0.05,
        baseCollisionShapeIndex=p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c),
        baseVisualShapeIndex=p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c),
        basePosition=start_pos, baseOrientation=start_orn, physicsClientId=c,
    )
    p.changeVisualShape(board, -1, textureUniqueId=p.loadTexture(str(textures.texture_path(1)), physicsClientId=c),
                        physicsClientId=c)
    p.createConstraint(sim_world.robot_id, hand, board, -1, p.JOINT_FIXED, (0, 0, 0), offset, (0, 0, 0),
                       physicsClientId=c)
    sim_world.step(60)
    camera = SimCamera(sim_world)
    r = camera.render()
    pixels = r.body == board
    assert pixels.sum() > 300
    grey = r.rgb[pixels].mean(axis=1)
    assert grey.std() > 8  # the checker texture, not a flat colour
    assert np.all(camera.capture().segmentation[pixels] == -1)  # not a scene object
    before = np.argwhere(pixels).mean(axis=0)
    arm.follow(quintic(arm.joint_state().q, top_down_ik(sim_world, (0.55, 0.1, 0.3)), 0.8))
    after = np.argwhere(camera.render().body == board).mean(axis=0)
    assert after[1] < before[1] - 10  # moved left in the image with the hand (+y)


def test_scene_background_changes_the_table_only(sim_world):
    spec = SceneSpec(objects=FEW_OBJECTS[:2], background=0)
    camera = SimCamera(sim_world)
    sim_world.load_scene(spec)
    a = camera.capture()
    sim_world.load_scene(SceneSpec(objects=FEW_OBJECTS[:2], background=textures.HELDOUT_BACKGROUNDS[0]))
    b = camera.capture()
    table = a.segmentation == -1
    assert np.abs(a.rgb[table].astype(int) - b.rgb[table]).mean() > 5
    np.testing.assert_array_equal(a.segmentation >= 0, b.segmentation >= 0)


def test_simulated_panda_agrees_with_the_pinocchio_kinematics(sim_world):
    """One URDF for both: pybullet's tool frame equals ArmKinematics.fk at random joint angles."""
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import limits_for

    kinematics, limits = ArmKinematics(), limits_for("panda")
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(limits.q_lo, limits.q_hi)
        sim_world.reset_robot(q)
        state = p.getLinkState(sim_world.robot_id, sim_world.link_index("panda_grasptarget"),
                               computeForwardKinematics=True, physicsClientId=sim_world.client)
        T = kinematics.fk(q)
        np.testing.assert_allclose(state[4], T[:3, 3], atol=1e-5)
        np.testing.assert_allclose(np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3), T[:3, :3], atol=1e-5)


@pytest.mark.slow
def test_hiding_the_arm_out_of_view_leaves_every_pixel_unchanged(sim_world):
    """The camera skips the arm's links whose boxes lie outside the view (half of a render's time):
    over random arm poses, some with the arm in view, the image, depth and ids are those of a full render."""
    sim_world.load_scene(SceneSpec(objects=FEW_OBJECTS))
    camera = SimCamera(sim_world)
    lo = np.array([-2.8, -1.7, -2.8, -3.0, -2.8, 0.0, -2.8])
    hi = np.array([2.8, 1.7, 2.8, -0.1, 2.8, 3.7, 2.8])
    rng = np.random.default_rng(3)
    hidden_per_pose, arm_seen = [], 0
    for q in [PANDA_HOME_Q, *rng.uniform(lo, hi, size=(25, 7))]:
        sim_world.reset_robot(q, finger_opening=0.04)
        hidden = camera._links_out_of_view()
        culled = camera.render()
        camera._links_out_of_view = lambda: []  # the full render, every link drawn
        full = camera.render()
        del camera._links_out_of_view
        for name in ("rgb", "depth", "body", "link"):
            np.testing.assert_array_equal(getattr(culled, name), getattr(full, name), err_msg=name)
        hidden_per_pose.append(len(hidden))
        arm_seen += bool((full.body == sim_world.robot_id).any())
    assert hidden_per_pose[0] >= 10  # at home the whole arm is out of view
    assert sum(n > 0 for n in hidden_per_pose) >= 20 and arm_seen >= 2
    # The arm's colours are back after each render.
    colours = [tuple(s[7]) for s in p.getVisualShapeData(sim_world.robot_id, physicsClientId=sim_world.client)]
    assert all(c[3] > 0 for c in colours)
