"""Reflexes and contact on the Franka, against franky-sim on loopback.

franky-sim 1.0.4 acknowledges the collision behaviour and error recovery commands without simulating them, and
always reports a zero external wrench. So this module's server is franky-sim with two additions in its own
process: it prints every collision behaviour it receives (so the test sees what reached the robot), and it
reports a contact force along z once the end effector is 3 cm below where it started, as a spring (a virtual
table). franky, its reaction and the libfranka protocol are the real ones.
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import loopback_peers
import numpy as np
import pytest
from loopback_peers import FrankySim

from drivers.franka import FrankyArm, FrankyArmConfig
from ogrg_robot.cli.arm import RECOVER_QUESTION, offer_recovery
from ogrg_robot.errors import DriverError, OgrgError, ReflexError
from ogrg_robot.loop import TrialAborted
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.trajectory import plan_joint_move
from ogrg_robot.rig import load_config

FR3 = limits_for("fr3")
TABLE_DROP = 0.03  # m below the start pose where the virtual table is
STIFFNESS = 1000.0  # N/m of the virtual table: 10 N at 1 cm
GUARD_N = 10.0
TORQUE = (31.0, 32.0, 33.0, 34.0, 25.0, 26.0, 27.0)
FORCE = (41.0, 42.0, 43.0, 24.0, 25.0, 26.0)

_PATCH = f"""
import json
from franky_sim import base_simulator as B, franka_robot_protocol as P
_handle = P.SetCollisionBehaviorCommand.handle
def _print_collision(self, server):
    print("COLLISION " + json.dumps({{k: list(v) for k, v in vars(self).items() if k.endswith(("acceleration", "nominal"))}}), flush=True)
    return _handle(self, server)
P.SetCollisionBehaviorCommand.handle = _print_collision
_state, _table = B.BaseRobot.state, {{}}
def _with_table(self):
    s = _state.fget(self)
    z = s.O_T_EE[14]
    depth = _table.setdefault("z", z - {TABLE_DROP}) - z
    return s.replace(O_F_ext_hat_K=(0.0, 0.0, {STIFFNESS} * depth if depth > 0 else 0.0, 0.0, 0.0, 0.0))
B.BaseRobot.state = property(_with_table)
"""


@pytest.fixture(scope="module")
def table_sim():
    original = loopback_peers._SIM_MAIN
    loopback_peers._SIM_MAIN = _PATCH + original
    try:
        with FrankySim() as server:
            yield server
    finally:
        loopback_peers._SIM_MAIN = original


def collision_behaviours(server: FrankySim, wanted: tuple[float, ...], timeout_s: float = 20.0) -> dict:
    """The first collision behaviour the server printed whose torque thresholds are ``wanted``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = server._lines.get(timeout=0.2)
        except queue.Empty:
            continue
        if line.startswith("COLLISION "):
            values = json.loads(line[len("COLLISION "):])
            if tuple(values["lower_torque_thresholds_acceleration"]) == wanted:
                return values
    raise AssertionError(f"the server received no collision behaviour with torque thresholds {wanted}")


def lowered(kin: ArmKinematics, q: np.ndarray, dz: float) -> np.ndarray:
    T = kin.fk(q)
    T[2, 3] -= dz
    result = kin.ik(T, q, FR3)
    assert result.success
    return result.q


@pytest.fixture(scope="module")
def fr3_kin():
    import franky_sim

    return ArmKinematics(urdf=Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf", tool_frame="link8")


@pytest.mark.slow
def test_the_rig_files_collision_thresholds_reach_the_robot(table_sim, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text(f'name = "fr3"\n[arm]\ndriver = "franky"\nhost = "{table_sim.host}"\nmodel = "fr3"\n'
                   f'realtime = "ignore"\n[gripper]\ndriver = "franka-hand"\nhost = "{table_sim.host}"\n'
                   f'[camera]\ndriver = "realsense"\n[contact]\ncollision_torque_nm = {list(TORQUE)}\n'
                   f'collision_force_n = {list(FORCE)}\n')
    arm = FrankyArm.from_config(load_config(rig).arm.config)
    arm.connect()
    try:
        received = collision_behaviours(table_sim, TORQUE)
    finally:
        arm.disconnect()
    for name, values in received.items():
        assert tuple(values) == (TORQUE if "torque" in name else FORCE), name


@pytest.mark.slow
def test_a_guarded_move_stops_at_contact_and_the_same_move_unguarded_does_not(table_sim, fr3_kin):
    arm = FrankyArm.from_config(FrankyArmConfig(host=table_sim.host, model="fr3", speed_scale=0.3, realtime="ignore"))
    arm.connect()
    try:
        q0 = arm.joint_state().q
        z0 = arm.ee_pose()[2, 3]
        down = plan_joint_move(q0, lowered(fr3_kin, q0, 0.06), FR3, speed_scale=0.3, label="descend")
        result = arm.follow(replace(down, guard_force_n=GUARD_N))
        z_stop = arm.ee_pose()[2, 3]
        assert result.contact  # the reaction fired: a handled stop, not a fault
        # Stopped just past the table (10 N at 1 cm in, plus the braking), well short of the 6 cm planned.
        assert z0 - TABLE_DROP - 0.025 < z_stop < z0 - TABLE_DROP, (z0, z_stop)
        back = plan_joint_move(arm.joint_state().q, q0, FR3, speed_scale=0.3, label="back")
        arm.follow(back)
        result = arm.follow(down)  # unguarded: the force is there, nothing reacts to it
        assert not result.contact and arm.ee_pose()[2, 3] < z0 - 0.055
        arm.follow(plan_joint_move(arm.joint_state().q, q0, FR3, speed_scale=0.3, label="back"))
    finally:
        arm.disconnect()


@pytest.mark.slow
def test_ogrg_arm_recover_runs_against_the_robot(table_sim, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text(f'name = "fr3"\n[arm]\ndriver = "franky"\nhost = "{table_sim.host}"\nmodel = "fr3"\n'
                   f'realtime = "ignore"\n[gripper]\ndriver = "franka-hand"\nhost = "{table_sim.host}"\n'
                   '[camera]\ndriver = "realsense"\n')
    env = {**os.environ, "OGRG_DATA_DIR": str(tmp_path / "data")}
    proc = subprocess.run([str(Path(sys.executable).parent / "ogrg"), "arm", "recover", "--rig", str(rig)],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "the arm of rig 'fr3' recovered: it can move again" in proc.stdout
    proc = subprocess.run([str(Path(sys.executable).parent / "ogrg"), "arm", "recover", "--rig", "sim"],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2 and "is simulated" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_recovery_is_offered_after_a_reflex_only(tmp_path, monkeypatch):
    """The decision: a reflex behind the abort and someone to answer; franky's recovery itself is stubbed here."""
    rig = tmp_path / "rig.toml"
    rig.write_text('name = "lab"\n[arm]\ndriver = "franky"\nhost = "127.0.0.1"\n[gripper]\ndriver = "franka-hand"\n'
                   'host = "127.0.0.1"\n[camera]\ndriver = "realsense"\n')
    config = load_config(rig)
    recovered: list[str] = []
    monkeypatch.setattr(FrankyArm, "connect", lambda self: None)
    monkeypatch.setattr(FrankyArm, "recover", lambda self: recovered.append(self.host))

    def aborted(cause: DriverError) -> TrialAborted:
        try:
            try:
                raise cause
            except DriverError as exc:
                raise TrialAborted(str(exc), None) from exc
        except TrialAborted as exc:
            return exc

    asked: list[str] = []
    reflex = aborted(ReflexError("the arm stopped: a reflex"))
    assert offer_recovery(config, aborted(DriverError("lost the connection")), ask=asked.append) is None
    assert offer_recovery(config, reflex, ask=lambda q: asked.append(q) or False) is False
    assert recovered == [] and asked == [RECOVER_QUESTION]
    assert offer_recovery(config, reflex, ask=lambda q: True) is True and recovered == ["127.0.0.1"]
    with pytest.raises(OgrgError, match="is simulated"):
        offer_recovery(load_config("sim"), reflex, ask=lambda q: True)
