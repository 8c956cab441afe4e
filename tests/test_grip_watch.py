"""The valve watched while it holds: a real trial (franky-sim arm, DHAS gripper on a pymodbus terminal) whose
valve terminal goes away during the carry stops the arm there and is booked aborted with what was lost."""

from __future__ import annotations

import gc
import threading

import numpy as np
import pytest
from loopback_peers import ModbusServer
from test_real_rig_trial import (  # noqa: F401 - recorded: a fixture
    VALVE_COIL,
    _ledger_rows,
    _trial_runner,
    recorded,
    watch_move,
)

from drivers.franka import FrankyArm, FrankyArmConfig
from ogrg_robot.errors import DriverError


@pytest.mark.slow
def test_a_lost_valve_link_during_the_carry_stops_the_arm_and_aborts_the_trial(tmp_path, recorded, sim,  # noqa: F811
                                                                              monkeypatch):
    carrying, carry = watch_move(monkeypatch, "handover", 0.02)
    finished = threading.Event()
    terminal = ModbusServer().start()
    try:
        run, data_dir, _ = _trial_runner(tmp_path, recorded, sim.host, terminal, monkeypatch)

        def pull_the_terminal_mid_carry() -> None:
            while not finished.is_set():
                if carrying.wait(timeout=0.05):
                    terminal.stop()  # the valve terminal's link is gone while the jaws hold the object
                    return

        puller = threading.Thread(target=pull_the_terminal_mid_carry, daemon=True)
        puller.start()
        try:
            result = run("--yes")
        finally:
            finished.set()
            puller.join(timeout=10)
    finally:
        terminal.stop()
    assert carrying.is_set(), (result.output, result.exception)
    assert isinstance(result.exception, DriverError), result.output
    (row,) = _ledger_rows(data_dir)
    assert row["status"] == "aborted"
    reason = row["failure_reason"]
    assert reason.startswith("driver error: lost the link to the gripper's valve: DHAS valve (Modbus TCP 127.0.0.1:")
    assert "found while holding during 'handover'" in reason and reason.endswith("the arm was stopped")
    assert (VALVE_COIL, True) in terminal.coil_writes and terminal.coil_writes[-1] == (VALVE_COIL, True)
    del result  # its traceback holds the trial's franky.Robot: franky-sim serves one client at a time
    gc.collect()

    # The arm stands still where it was stopped: part-way through the carry, not at its end, never back home.
    arm = FrankyArm.from_config(FrankyArmConfig(host=sim.host, model="fr3", realtime="ignore"))
    arm.connect()
    try:
        first, second = arm.joint_state(), arm.joint_state()
    finally:
        arm.disconnect()
    start, end = carry
    assert np.abs(second.dq).max() < 0.01 and np.abs(second.q - first.q).max() < 1e-3
    assert np.abs(second.q - start).max() > 0.02  # it had moved off the carry's start ...
    assert np.abs(second.q - end).max() > 0.05  # ... and was stopped well before its end
