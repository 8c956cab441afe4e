"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture
def one_torch_thread():
    """One torch thread: fast on a shared 2-core machine (no OpenMP spinning); restored afterwards."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def sim():
    """franky-sim serving the libfranka protocol on a loopback address."""
    from loopback_peers import FrankySim

    with FrankySim() as server:
        yield server


@pytest.fixture
def modbus():
    """A pymodbus server on 127.0.0.1 that logs coil writes."""
    from loopback_peers import ModbusServer

    with ModbusServer() as server:
        yield server


@pytest.fixture(scope="module")
def kin():
    """The Panda's kinematics (Pinocchio), built once per test module."""
    from ogrg_robot.motion.kinematics import ArmKinematics

    return ArmKinematics()


@pytest.fixture(scope="module")
def limits():
    from ogrg_robot.motion.limits import limits_for

    return limits_for("panda")
