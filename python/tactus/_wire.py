"""The wire messages as ctypes structures, built from ``wire.json``.

``wire.json`` is generated from ``core/src/wire/messages.rs`` by the Rust test
``core/tests/wire_layout.rs`` (which fails when the file is stale). Here each message
becomes a ``ctypes.Structure`` with its pinned iceoryx2 type name, and ctypes' own layout
of it (size, alignment, every field's offset) is checked against the description: a
structure that would not match the Rust one is refused with :class:`LayoutError`, never
sent.
"""

from __future__ import annotations

import ctypes
import json
from importlib import resources
from typing import Any, Dict, Type

SCALARS: Dict[str, Any] = {
    "u8": ctypes.c_uint8,
    "i8": ctypes.c_int8,
    "u16": ctypes.c_uint16,
    "i16": ctypes.c_int16,
    "u32": ctypes.c_uint32,
    "i32": ctypes.c_int32,
    "f32": ctypes.c_float,
    "u64": ctypes.c_uint64,
    "i64": ctypes.c_int64,
    "f64": ctypes.c_double,
}


class LayoutError(Exception):
    """A message's ctypes layout differs from the Rust description."""


def load_description() -> Dict[str, Any]:
    """The packaged ``wire.json``."""
    text = resources.files("tactus").joinpath("wire.json").read_text(encoding="utf-8")
    return json.loads(text)


def build(description: Dict[str, Any]) -> Dict[str, Type[ctypes.Structure]]:
    """One ctypes structure per message, checked against ``description``."""
    classes: Dict[str, Type[ctypes.Structure]] = {}
    for m in description["messages"]:
        fields = []
        for f in m["fields"]:
            element = SCALARS.get(f["type"]) or classes.get(f["type"])
            if element is None:
                raise LayoutError(f"{m['name']}.{f['name']}: unknown type {f['type']!r}")
            fields.append((f["name"], element * f["length"] if f["length"] is not None else element))
        type_name = m["type_name"]
        cls = type(
            m["name"],
            (ctypes.Structure,),
            {"_fields_": fields, "type_name": staticmethod(lambda tn=type_name: tn), "__doc__": f"`{type_name}`"},
        )
        if ctypes.sizeof(cls) != m["size"] or ctypes.alignment(cls) != m["align"]:
            raise LayoutError(
                f"{m['name']}: ctypes lays it out in {ctypes.sizeof(cls)} bytes aligned to {ctypes.alignment(cls)}, "
                f"Rust in {m['size']} aligned to {m['align']}"
            )
        for f in m["fields"]:
            got = getattr(cls, f["name"])
            if got.offset != f["offset"] or got.size != f["size"]:
                raise LayoutError(
                    f"{m['name']}.{f['name']}: ctypes puts it at {got.offset} ({got.size} bytes), "
                    f"Rust at {f['offset']} ({f['size']} bytes)"
                )
        classes[m["name"]] = cls
    return classes


DESCRIPTION = load_description()
MESSAGES = build(DESCRIPTION)
SCHEMA_VERSION: int = DESCRIPTION["schema_version"]
MAX_JOINTS: int = DESCRIPTION["max_joints"]

#: code → name of each wire enum (``Mode``, ``Fault``, ``Phase``, ``TickStatus``,
#: ``RequestKind``).
ENUMS: Dict[str, Dict[int, str]] = {
    name: {e["code"]: e["name"] for e in table} for name, table in DESCRIPTION["enums"].items()
}
#: name → code, the other way round.
CODES: Dict[str, Dict[str, int]] = {name: {v: k for k, v in t.items()} for name, t in ENUMS.items()}

PlantState = MESSAGES["PlantState"]
JointCommand = MESSAGES["JointCommand"]
WireSetpoint = MESSAGES["WireSetpoint"]
Request = MESSAGES["Request"]
Telemetry = MESSAGES["Telemetry"]
Response = MESSAGES["Response"]


#: How every process opens the request service and telemetry (core's ``service_settings``).
SERVICE_SETTINGS: Dict[str, Dict[str, int]] = DESCRIPTION["service_settings"]
#: The control socket's place and a non-root user's iceoryx2 domain (core's ``places``).
PLACES: Dict[str, str] = DESCRIPTION["places"]


def service_name(key: str, instance: str) -> str:
    """The iceoryx2 service name ``key`` (e.g. ``control``) of ``instance``."""
    return DESCRIPTION["services"][key].replace("INSTANCE", instance)
