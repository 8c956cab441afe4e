"""FESTO DHAS soft gripper: passive fin-ray fingers on a pneumatic jaw, switched by one valve.

The gripper has no width or force feedback. It opens or closes when its solenoid valve is
switched, and the driver then waits a settle time for the air to move the jaws. The valve
is driven through an interchangeable backend:

* ``ModbusValve``: a valve terminal (e.g. Festo CPX/VTUG) over Modbus TCP; the valve is a
  coil, or a holding register (a whole word, or one bit of it). A pressure switch or jaw
  sensor wired to a discrete input can tell whether an object is held.
* ``SerialRelayValve``: a serial relay board; the bytes that switch the relay on and off
  are configured as hex strings (e.g. an LCUS-1 board: ``A0 01 01 A2`` / ``A0 01 00 A1``).

Rig-file sections (``driver = "dhas-modbus"`` or ``"dhas-serial"``) are documented in
docs/real-rig.md; their keys are the fields of ``ModbusDhasConfig`` and ``SerialDhasConfig``,
from which ``ModbusDhasGripper.from_config`` and ``SerialDhasGripper.from_config`` build an
unconnected gripper.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import Gripper

if TYPE_CHECKING:
    from pymodbus.client import ModbusTcpClient
    from serial import SerialBase


class Valve(Protocol):
    """A solenoid valve output, and optionally a switch input, on some bus."""

    def connect(self) -> None: ...

    def disconnect(self) -> None: ...

    def set(self, energised: bool) -> None: ...

    def read(self) -> bool | None:
        """The output's current state where the bus can read it back, else None."""
        ...

    def read_switch(self) -> bool | None:
        """The pressure switch's level, or None when none is wired."""
        ...

    def describe(self) -> str: ...


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class ModbusValve:
    """A valve on a Modbus TCP valve terminal: one coil, or a holding register (optionally one bit of it)."""

    def __init__(
        self,
        host: str,
        port: int = 502,
        device_id: int = 1,
        coil: int | None = None,
        register: int | None = None,
        bit: int | None = None,
        on_value: int = 1,
        off_value: int = 0,
        pressure_switch: int | None = None,
        timeout_s: float = 1.0,
    ) -> None:
        if (coil is None) == (register is None):
            raise OgrgError("DHAS Modbus valve: give exactly one of coil = N or register = N (the valve's output address)")
        if bit is not None and register is None:
            raise OgrgError("DHAS Modbus valve: bit = N selects a bit of a holding register; it needs register = N")
        if bit is not None and not 0 <= int(bit) <= 15:
            raise OgrgError(f"DHAS Modbus valve: bit must be 0..15 (a bit of a 16-bit register), got {bit}")
        for name, value in (("on_value", on_value), ("off_value", off_value)):
            if not 0 <= int(value) <= 0xFFFF:
                raise OgrgError(f"DHAS Modbus valve: {name} must fit a 16-bit register, got {value}")
        self.host = str(host)
        self.port = int(port)
        self.device_id = int(device_id)
        self.coil = None if coil is None else int(coil)
        self.register = None if register is None else int(register)
        self.bit = None if bit is None else int(bit)
        self.on_value = int(on_value)
        self.off_value = int(off_value)
        self.pressure_switch = None if pressure_switch is None else int(pressure_switch)
        self.timeout_s = float(timeout_s)
        self._client: ModbusTcpClient | None = None

    def describe(self) -> str:
        where = f"coil {self.coil}" if self.coil is not None else f"register {self.register}"
        if self.bit is not None:
            where += f" bit {self.bit}"
        return f"Modbus TCP {self.host}:{self.port} device {self.device_id} {where}"

    def connect(self) -> None:
        if self._client is not None:
            return
        try:
            from pymodbus.client import ModbusTcpClient
        except ImportError:
            raise OgrgError("the DHAS Modbus backend needs pymodbus: pip install 'ogrg-robot[dhas]'") from None
        client = ModbusTcpClient(self.host, port=self.port, timeout=self.timeout_s, retries=1)
        if not client.connect():
            client.close()
            raise DriverError(
                f"no Modbus TCP server answers at {self.host}:{self.port}; check the valve terminal's power, "
                "cable and IP address (and that Modbus TCP is enabled on it)"
            )
        self._client = client

    def disconnect(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None

    def _call(self, doing: str, method: str, *args: Any, **kwargs: Any) -> Any:
        if self._client is None:
            raise DriverError(f"the DHAS valve ({self.describe()}) is not connected; call connect() first")
        try:
            response = getattr(self._client, method)(*args, device_id=self.device_id, **kwargs)
        except Exception as exc:  # noqa: BLE001 - pymodbus raises ModbusException and OSError subclasses
            raise DriverError(f"DHAS valve ({self.describe()}): {doing} failed ({_one_line(exc)}); check the connection") from None
        if response.isError():
            raise DriverError(
                f"DHAS valve ({self.describe()}): the terminal refused {doing} ({response}); check the address "
                "and device id in the rig file against the terminal's Modbus map"
            )
        return response

    def set(self, energised: bool) -> None:
        if self.coil is not None:
            self._call(f"writing coil {self.coil}", "write_coil", self.coil, bool(energised))
            return
        if self.bit is None:
            value = self.on_value if energised else self.off_value
        else:  # read-modify-write: the register's other bits drive other valves
            word = self._call(f"reading register {self.register}", "read_holding_registers", self.register,
                              count=1).registers[0]
            value = word | (1 << self.bit) if energised else word & ~(1 << self.bit) & 0xFFFF
        self._call(f"writing register {self.register}", "write_register", self.register, value)

    def read(self) -> bool | None:
        if self.coil is not None:
            return bool(self._call(f"reading coil {self.coil}", "read_coils", self.coil, count=1).bits[0])
        word = self._call(f"reading register {self.register}", "read_holding_registers", self.register,
                          count=1).registers[0]
        if self.bit is not None:
            return bool(word >> self.bit & 1)
        if word == self.on_value:
            return True
        return False if word == self.off_value else None

    def read_switch(self) -> bool | None:
        if self.pressure_switch is None:
            return None
        return bool(self._call(f"reading discrete input {self.pressure_switch}", "read_discrete_inputs",
                               self.pressure_switch, count=1).bits[0])


def parse_hex_bytes(text: str, name: str) -> bytes:
    """'A0 01 01 A2', 'A00101A2' or '0xA0 0x01 ...' -> bytes."""
    cleaned = str(text).replace("0x", "").replace("0X", "").replace(":", " ").replace(",", " ")
    try:
        data = bytes.fromhex(cleaned)
    except ValueError:
        raise OgrgError(f"DHAS serial relay: {name} must be hex bytes like \"A0 01 01 A2\", got \"{text}\"") from None
    if not data:
        raise OgrgError(f"DHAS serial relay: {name} is empty; give the bytes that switch the relay")
    return data


class SerialRelayValve:
    """A valve switched by a relay on a serial (USB) relay board: fixed command bytes for on and off."""

    def __init__(
        self, port: str, on_command: str, off_command: str, baudrate: int = 9600, timeout_s: float = 1.0
    ) -> None:
        self.port = str(port)
        self.on_command = parse_hex_bytes(on_command, "on_command")
        self.off_command = parse_hex_bytes(off_command, "off_command")
        self.baudrate = int(baudrate)
        self.timeout_s = float(timeout_s)
        self._serial: SerialBase | None = None

    def describe(self) -> str:
        return f"serial relay {self.port} @ {self.baudrate} baud"

    def connect(self) -> None:
        if self._serial is not None:
            return
        try:
            import serial
        except ImportError:
            raise OgrgError("the DHAS serial backend needs pyserial: pip install 'ogrg-robot[dhas]'") from None
        try:
            self._serial = serial.serial_for_url(self.port, baudrate=self.baudrate, timeout=self.timeout_s,
                                                 write_timeout=self.timeout_s)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DriverError(
                f"cannot open the relay board's serial port {self.port} ({_one_line(exc)}); check the USB cable, the "
                "port name and that your user may use it (the dialout group)"
            ) from None

    def disconnect(self) -> None:
        if self._serial is not None:
            self._serial.close()
            self._serial = None

    def set(self, energised: bool) -> None:
        if self._serial is None:
            raise DriverError(f"the DHAS valve ({self.describe()}) is not connected; call connect() first")
        command = self.on_command if energised else self.off_command
        try:
            written = self._serial.write(command)
            self._serial.flush()
        except Exception as exc:  # noqa: BLE001 - SerialException, SerialTimeoutException, OSError
            raise DriverError(f"DHAS valve ({self.describe()}): writing the relay command failed ({_one_line(exc)})") from None
        if written != len(command):
            raise DriverError(f"DHAS valve ({self.describe()}): only {written} of {len(command)} command bytes were sent")

    def read(self) -> bool | None:
        return None  # a plain relay board cannot report its state

    def read_switch(self) -> bool | None:
        return None


class DhasGripper(Gripper):
    """The DHAS soft gripper on one valve. ``close_when_energised`` says which way the valve closes it.

    ``holding`` uses the valve backend's switch input, when one is wired: the switch's
    level ``holding_when_switch`` means an object is held. Only a sensor that can tell an
    object from jaws closed on nothing should be wired for it (a jaw position sensor at the
    closed end, or a pressure switch on the opening line; docs/real-rig.md): a switch on the
    closing line reaches full pressure either way. Without one it returns None (success
    then comes from vision or the operator).

    ``check`` reads the valve's output (and the switch) back: a lost link, or an output that
    no longer matches the command (the terminal's fault reaction reset it), raises
    ``DriverError``. The trial loop calls it every ``check_period_s`` while the jaws are
    closed, from a watch thread; a lock keeps its bus traffic apart from ``open``/``close``.
    """

    kind = "soft"

    def __init__(
        self,
        valve: Valve,
        close_settle_s: float = 0.5,
        open_settle_s: float = 0.4,
        close_when_energised: bool = True,
        max_width: float = 0.08,
        holding_when_switch: bool = True,
        check_period_s: float = 0.05,
    ) -> None:
        if close_settle_s < 0 or open_settle_s < 0:
            raise OgrgError("DHAS gripper: settle times must be >= 0 s")
        if not check_period_s > 0:
            raise OgrgError(f"DHAS gripper: check_period_s must be > 0 s, got {check_period_s}")
        self.valve = valve
        self.close_settle_s = float(close_settle_s)
        self.open_settle_s = float(open_settle_s)
        self.close_when_energised = bool(close_when_energised)
        self.max_width = float(max_width)
        self.holding_when_switch = bool(holding_when_switch)
        self.check_period_s = float(check_period_s)
        self._closed = False
        self._bus = threading.Lock()  # one exchange with the valve at a time: the watch thread polls too

    def connect(self) -> None:
        self.valve.connect()
        # Learn the jaw's state without switching it: it may be holding something.
        try:
            with self._bus:
                energised = self.valve.read()
        except BaseException:
            self.valve.disconnect()
            raise
        if energised is not None:
            self._closed = energised == self.close_when_energised

    def disconnect(self) -> None:
        self.valve.disconnect()

    def open(self) -> None:
        with self._bus:
            self.valve.set(not self.close_when_energised)
            self._closed = False
        time.sleep(self.open_settle_s)

    def close(self) -> None:
        with self._bus:
            self.valve.set(self.close_when_energised)
            self._closed = True
        time.sleep(self.close_settle_s)

    @property
    def is_closed(self) -> bool:
        return self._closed

    def holding(self) -> bool | None:
        with self._bus:
            level = self.valve.read_switch()
        if level is None:
            return None
        return self._closed and level == self.holding_when_switch

    def check(self) -> None:
        with self._bus:
            closed = self._closed
            try:
                energised = self.valve.read()
                self.valve.read_switch()  # where one is wired: its input is on the same link
            except DriverError as exc:
                raise DriverError(f"lost the link to the gripper's valve: {exc}") from None
        if energised is None:
            return  # a relay board cannot be read back: nothing to compare
        if energised != (closed == self.close_when_energised):
            state = "energised" if energised else "de-energised"
            raise DriverError(
                f"the gripper's valve ({self.valve.describe()}) reads {state} although the jaws were commanded "
                f"{'closed' if closed else 'open'}: its output was reset (the terminal's fault reaction, or another "
                "program); set the fault reaction to hold the outputs (docs/real-rig.md)"
            )

    def describe(self) -> str:
        return f"DHAS soft gripper on {self.valve.describe()}"


# ----------------------------------------------------------------------------- drivers

G = TypeVar("G", bound=DhasGripper)

@dataclass(frozen=True, kw_only=True)
class DhasConfig:
    """The gripper's keys in ``[gripper]``, whichever valve backend switches it."""

    close_settle_s: float = 0.5  # s the air takes to close the jaws
    open_settle_s: float = 0.4
    close_when_energised: bool = True
    max_width: float = 0.08  # m
    holding_when_switch: bool = True  # the switch's level that means "an object is held"
    check_period_s: float = 0.05  # s between reads of the valve while the jaws hold (a lost link stops the arm)


@dataclass(frozen=True, kw_only=True)
class ModbusDhasConfig(DhasConfig):
    """``[gripper]`` with ``driver = "dhas-modbus"`` (see ``ModbusValve``)."""

    host: str
    port: int = 502
    device_id: int = 1
    coil: int | None = None
    register: int | None = None
    bit: int | None = None
    on_value: int = 1
    off_value: int = 0
    pressure_switch: int | None = None  # discrete input
    timeout_s: float = 1.0


@dataclass(frozen=True, kw_only=True)
class SerialDhasConfig(DhasConfig):
    """``[gripper]`` with ``driver = "dhas-serial"`` (see ``SerialRelayValve``)."""

    port: str
    on_command: str  # hex bytes, e.g. "A0 01 01 A2"
    off_command: str
    baudrate: int = 9600
    timeout_s: float = 1.0


def _gripper(cls: type[G], valve: Valve, config: DhasConfig) -> G:
    return cls(valve, close_settle_s=config.close_settle_s, open_settle_s=config.open_settle_s,
               close_when_energised=config.close_when_energised, max_width=config.max_width,
               holding_when_switch=config.holding_when_switch, check_period_s=config.check_period_s)


class ModbusDhasGripper(DhasGripper):
    """``driver = "dhas-modbus"``: the DHAS gripper on a valve of a Modbus TCP valve terminal."""

    config_class: ClassVar[type[ModbusDhasConfig]] = ModbusDhasConfig

    @classmethod
    def from_config(cls, config: ModbusDhasConfig) -> ModbusDhasGripper:
        """The gripper a rig file's [gripper] describes; not yet connected."""
        valve = ModbusValve(
            host=config.host, port=config.port, device_id=config.device_id, coil=config.coil,
            register=config.register, bit=config.bit, on_value=config.on_value, off_value=config.off_value,
            pressure_switch=config.pressure_switch, timeout_s=config.timeout_s,
        )
        return _gripper(cls, valve, config)


class SerialDhasGripper(DhasGripper):
    """``driver = "dhas-serial"``: the DHAS gripper on a serial relay board."""

    config_class: ClassVar[type[SerialDhasConfig]] = SerialDhasConfig

    @classmethod
    def from_config(cls, config: SerialDhasConfig) -> SerialDhasGripper:
        """The gripper a rig file's [gripper] describes; not yet connected."""
        valve = SerialRelayValve(port=config.port, on_command=config.on_command, off_command=config.off_command,
                                 baudrate=config.baudrate, timeout_s=config.timeout_s)
        return _gripper(cls, valve, config)
