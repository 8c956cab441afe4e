"""Drivers are found by name through the ``ogrg_robot.drivers`` entry-point group.

An entry is named ``<kind>.<name>`` (kinds: arm, gripper, camera, rig) and points at a
driver class with two members:

* ``config_class``: a dataclass whose fields are the keys the driver's rig-file section
  allows (for a whole-rig driver: the options ``open_rig`` passes it);
* ``from_config(config)``: builds the device, not yet connected, from one such config
  (a whole-rig driver: ``from_config(rig_config, config)`` builds and connects the rig).

A lab adds its own driver by declaring an entry point in its own package; the core never
imports ``drivers`` directly:

    [project.entry-points."ogrg_robot.drivers"]
    "arm.franky" = "drivers.franka:FrankyArm"

``parse_config`` fills a driver's config from a rig-file section: an unknown key is refused
by name with the allowed list, a value of the wrong type by its key and the type it needs.
"""

from __future__ import annotations

import dataclasses
import json
import numbers
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from importlib.metadata import entry_points
from typing import Any, ClassVar, Literal, Protocol, TypeVar

from ogrg_robot.errors import OgrgError

GROUP = "ogrg_robot.drivers"
KINDS = ("arm", "gripper", "camera", "rig")

C = TypeVar("C")


class DriverConfig(Protocol):
    """A driver's config: an instance of any dataclass."""

    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]


class Driver(Protocol):
    """What an entry point names: a driver class (or any object with these two members)."""

    config_class: type[DriverConfig]
    from_config: Callable[..., Any]


def available(kind: str) -> list[str]:
    prefix = f"{kind}."
    return sorted(ep.name[len(prefix):] for ep in entry_points(group=GROUP) if ep.name.startswith(prefix))


def load_driver(kind: str, name: str) -> Driver:
    """The driver registered as ``<kind>.<name>``; OgrgError names the installed ones, or the extra to install."""
    if kind not in KINDS:
        raise OgrgError(f"unknown driver kind '{kind}'; expected one of {', '.join(KINDS)}")
    matches = [ep for ep in entry_points(group=GROUP) if ep.name == f"{kind}.{name}"]
    if not matches:
        known = ", ".join(available(kind)) or "none installed"
        raise OgrgError(f"no {kind} driver named '{name}' (installed: {known}); check the rig file's {kind}.driver")
    try:
        driver: Driver = matches[0].load()
    except ImportError as exc:
        missing = exc.name or str(exc)
        raise OgrgError(
            f"the {kind} driver '{name}' needs '{missing}', which is not installed: "
            f"pip install 'ogrg-robot[{_extra_for(name)}]'"
        ) from None
    return driver


def _extra_for(driver_name: str) -> str:
    for extra in ("franka", "realsense", "dhas"):
        if extra in driver_name or (extra == "franka" and "franky" in driver_name):
            return extra
    return "all"


# ----------------------------------------------------------------------------- configs from rig files


def parse_config(config_class: type[C], values: Mapping[str, Any], where: str, also_allowed: Sequence[str] = ()) -> C:
    """``config_class(**values)`` after checking every key and value against the dataclass's fields.

    ``where`` starts every error message (e.g. "rig file lab.toml: [gripper]"); ``also_allowed``
    are keys the caller has taken out of ``values`` already (e.g. ``driver``), named first in
    the allowed list. Integers pass for floats (as floats), lists for tuples (as tuples).
    """
    if not dataclasses.is_dataclass(config_class):
        raise TypeError(f"{config_class!r} is not a dataclass")
    fields = [f for f in dataclasses.fields(config_class) if f.init]
    names = [f.name for f in fields]
    unknown = [key for key in values if key not in names]
    if unknown:
        keys = ", ".join(f"'{key}'" for key in unknown)
        plural = "s" if len(unknown) > 1 else ""
        raise OgrgError(f"{where} has unknown key{plural} {keys}; allowed: {', '.join([*also_allowed, *names])}")
    hints = typing.get_type_hints(config_class)
    kwargs: dict[str, Any] = {}
    for f in fields:
        if f.name in values:
            kwargs[f.name] = _checked(values[f.name], hints[f.name], f"{where} {f.name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise OgrgError(f"{where} needs {f.name} ({_describe(hints[f.name])})")
    try:
        return config_class(**kwargs)
    except OgrgError as exc:
        raise OgrgError(f"{where}: {exc}") from None


class _WrongType(Exception):
    pass


def _checked(value: Any, tp: Any, what: str) -> Any:
    try:
        return _convert(value, tp)
    except _WrongType:
        if typing.get_origin(tp) is Literal:
            raise OgrgError(f"{what} must be {_describe(tp)}, got {json.dumps(value, default=str)}") from None
        raise OgrgError(f"{what} must be {_describe(tp)}, got {value!r}") from None


def _convert(value: Any, tp: Any) -> Any:
    """``value`` as type ``tp`` (the few conversions of parse_config), or _WrongType."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any:
        return value
    if origin is typing.Union or origin is types.UnionType:
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is not type(None):
                try:
                    return _convert(value, arg)
                except _WrongType:
                    pass
        raise _WrongType
    if origin is Literal:
        if any(value == a and type(value) is type(a) for a in args):
            return value
        raise _WrongType
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _WrongType
    if tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return value
        raise _WrongType
    if tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        raise _WrongType
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise _WrongType
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0]) for v in value)
        if len(value) != len(args):
            raise _WrongType
        return tuple(_convert(v, a) for v, a in zip(value, args))
    if origin is dict:
        if isinstance(value, dict):
            return value
        raise _WrongType
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise _WrongType
    raise TypeError(f"parse_config cannot check values of type {tp!r}")


def _describe(tp: Any) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        return " or ".join(_describe(a) for a in args if a is not type(None))
    if origin is Literal:
        return "one of " + ", ".join(json.dumps(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(args[0])}"
        if len(set(args)) == 1:
            return f"a list of {len(args)} {_plural(args[0])}"
        return "a list of " + ", ".join(_describe(a) for a in args)
    if origin is dict:
        return "a table"
    names = {str: "a string", int: "an integer", float: "a number", bool: "true or false"}
    if tp in names:
        return names[tp]
    return f"a {getattr(tp, '__qualname__', tp)}"


def _plural(tp: Any) -> str:
    return {str: "strings", int: "integers", float: "numbers", bool: "booleans"}.get(tp, _describe(tp))
