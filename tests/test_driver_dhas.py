"""The DHAS soft-gripper driver against real peers: a pymodbus TCP server and a pseudo-terminal."""

from __future__ import annotations

import os
import select
import time

import pytest
from loopback_peers import ModbusServer, free_port

from drivers.dhas import DhasGripper, ModbusDhasConfig, ModbusDhasGripper, SerialDhasConfig, SerialDhasGripper
from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.registry import load_driver, parse_config

NO_SETTLE = {"close_settle_s": 0.0, "open_settle_s": 0.0}


@pytest.fixture
def server():
    with ModbusServer() as srv:
        yield srv


def modbus_gripper(section: dict) -> DhasGripper:
    """The gripper a rig file's [gripper] section (without its driver key) describes."""
    return ModbusDhasGripper.from_config(parse_config(ModbusDhasConfig, section, "[gripper]", ("driver",)))


def serial_gripper(section: dict) -> DhasGripper:
    return SerialDhasGripper.from_config(parse_config(SerialDhasConfig, section, "[gripper]", ("driver",)))


def _modbus(server: ModbusServer, **keys) -> DhasGripper:
    return modbus_gripper({"host": "127.0.0.1", "port": server.port, **NO_SETTLE, **keys})


def test_rig_file_driver_names_load_these_drivers():
    assert load_driver("gripper", "dhas-modbus") is ModbusDhasGripper
    assert load_driver("gripper", "dhas-serial") is SerialDhasGripper
    assert ModbusDhasGripper.config_class is ModbusDhasConfig and SerialDhasGripper.config_class is SerialDhasConfig


def test_modbus_coil_follows_close_and_open(server):
    gripper = _modbus(server, coil=3)
    with gripper:
        assert not gripper.is_closed
        gripper.close()
        assert server.coil(3) and gripper.is_closed
        assert not server.coil(2) and not server.coil(4)  # neighbouring valves untouched
        gripper.open()
        assert not server.coil(3) and not gripper.is_closed


def test_valve_that_opens_when_energised(server):
    with _modbus(server, coil=0, close_when_energised=False) as gripper:
        gripper.close()
        assert server.coil(0) is False
        gripper.open()
        assert server.coil(0) is True


def test_register_bit_keeps_the_other_valves_bits(server):
    server.set_register(10, 0x8001)  # two other valves on the same output word are on
    with _modbus(server, register=10, bit=4) as gripper:
        gripper.close()
        assert server.register(10) == 0x8011
        gripper.open()
        assert server.register(10) == 0x8001


def test_register_word_values(server):
    with _modbus(server, register=7, on_value=0x0101, off_value=0x0000) as gripper:
        gripper.close()
        assert server.register(7) == 0x0101
        gripper.open()
        assert server.register(7) == 0


def test_connect_reads_the_valve_state_without_switching_it(server):
    server.set_coil(5, True)  # closed on something before the driver started
    with _modbus(server, coil=5) as gripper:
        assert gripper.is_closed
        assert server.coil(5)


def test_pressure_switch_tells_whether_something_is_held(server):
    with _modbus(server, coil=1, pressure_switch=2) as gripper:
        gripper.close()
        server.set_input(2, True)
        assert gripper.holding() is True
        server.set_input(2, False)
        assert gripper.holding() is False
        server.set_input(2, True)
        gripper.open()
        assert gripper.holding() is False  # an open gripper holds nothing
    with _modbus(server, coil=1) as gripper:
        gripper.close()
        assert gripper.holding() is None  # no switch wired: no claim either way


def test_close_waits_its_settle_time(server):
    with modbus_gripper({"host": "127.0.0.1", "port": server.port, "coil": 0,
                         "close_settle_s": 0.2, "open_settle_s": 0.1}) as gripper:
        t0 = time.monotonic()
        gripper.close()
        closed_after = time.monotonic() - t0
        t0 = time.monotonic()
        gripper.open()
        opened_after = time.monotonic() - t0
    # sleep() never returns early: these are lower bounds, not speed claims
    assert closed_after >= 0.2 and opened_after >= 0.1


def test_server_gone_is_a_clear_driver_error(server):
    gripper = _modbus(server, coil=0)
    gripper.connect()
    server.stop()
    with pytest.raises(DriverError, match=r"DHAS valve \(Modbus TCP 127\.0\.0\.1:\d+ device 1 coil 0\).*failed"):
        gripper.close()
    gripper.disconnect()


def test_check_reads_the_valve_back_and_names_a_lost_link(server):
    gripper = _modbus(server, coil=4, pressure_switch=1)
    gripper.connect()
    gripper.close()
    writes_before = len(server.coil_writes)
    gripper.check()  # the link is up and the output as commanded: nothing to say
    assert len(server.coil_writes) == writes_before  # a check never switches the valve
    server.stop()
    with pytest.raises(DriverError, match=r"^lost the link to the gripper's valve: DHAS valve \(Modbus TCP "
                                          r"127\.0\.0\.1:\d+ device 1 coil 4\): reading coil 4 failed"):
        gripper.check()
    gripper.disconnect()


def test_check_names_an_output_the_terminal_reset(server):
    with _modbus(server, coil=4) as gripper:
        gripper.close()
        server.set_coil(4, False)  # the terminal's fault reaction switched the output off: the jaws open
        with pytest.raises(DriverError, match="reads de-energised although the jaws were commanded closed: its "
                                              "output was reset .*fault reaction to hold the outputs"):
            gripper.check()


def test_check_period_is_a_rig_file_key(server):
    assert _modbus(server, coil=0, check_period_s=0.02).check_period_s == 0.02
    with pytest.raises(OgrgError, match="check_period_s must be > 0 s"):
        _modbus(server, coil=0, check_period_s=0.0)


def test_nothing_listening_is_a_clear_driver_error():
    gripper = modbus_gripper({"host": "127.0.0.1", "port": free_port(), "coil": 0, "timeout_s": 0.5})
    with pytest.raises(DriverError, match="no Modbus TCP server answers at 127.0.0.1"):
        gripper.connect()


def test_wrong_device_id_is_refused_at_connect_with_a_fix(server):
    gripper = _modbus(server, coil=0, device_id=9)
    with pytest.raises(DriverError, match="refused reading coil 0.*check the address and device id"):
        gripper.connect()  # connect reads the valve's state back, so a wrong map shows at once
    gripper.disconnect()


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"coil": 1, "register": 2}, "exactly one of coil"),
        ({}, "exactly one of coil"),
        ({"coil": 1, "bit": 3}, "needs register"),
        ({"register": 1, "bit": 16}, "bit must be 0..15"),
        ({"coil": 1, "colour": "red"}, r"^\[gripper\] has unknown key 'colour'; allowed: driver, close_settle_s, "),
        ({"coil": "1"}, r"^\[gripper\] coil must be an integer, got '1'$"),
        ({"coil": 1, "close_when_energised": 1}, r"close_when_energised must be true or false, got 1"),
    ],
)
def test_bad_modbus_sections_are_refused(keys, message):
    with pytest.raises(OgrgError, match=message):
        modbus_gripper({"host": "127.0.0.1", **keys})


@pytest.fixture
def pty():
    master, slave = os.openpty()
    yield master, os.ttyname(slave)
    os.close(slave)
    os.close(master)


def _read(fd: int, n: int, timeout_s: float = 2.0) -> bytes:
    data = b""
    deadline = time.monotonic() + timeout_s
    while len(data) < n and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            data += os.read(fd, n - len(data))
    return data


def test_serial_relay_writes_the_configured_bytes(pty):
    master, port = pty
    # 0A and 0D would be rewritten by a tty that is not in raw mode
    section = {"port": port, "baudrate": 9600, "on_command": "A0 01 01 A2", "off_command": "0x0A 0x0D 0x00 0xFF", **NO_SETTLE}
    with serial_gripper(section) as gripper:
        gripper.close()
        assert _read(master, 4) == bytes.fromhex("A00101A2")
        gripper.open()
        assert _read(master, 4) == bytes([0x0A, 0x0D, 0x00, 0xFF])
        assert gripper.holding() is None
        assert _read(master, 1, timeout_s=0.1) == b""  # nothing else was sent


def test_serial_port_that_does_not_exist(tmp_path):
    gripper = serial_gripper({"port": str(tmp_path / "ttyUSB9"), "on_command": "01", "off_command": "00"})
    with pytest.raises(DriverError, match="cannot open the relay board's serial port"):
        gripper.connect()


def test_bad_hex_command_is_refused():
    with pytest.raises(OgrgError, match="hex bytes"):
        serial_gripper({"port": "/dev/null", "on_command": "A0 0G", "off_command": "00"})
