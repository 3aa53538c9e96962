"""The Python messages are the Rust ones: built from wire.json, checked by ctypes."""

import copy
import ctypes

import pytest

from tactus import _wire as wire


def test_every_message_has_the_rust_size_alignment_and_offsets_and_its_pinned_name():
    d = wire.DESCRIPTION
    assert {m["name"] for m in d["messages"]} == {
        "PlantState", "JointCommand", "WireSetpoint", "Request", "Telemetry", "Response",
        "TickRecord", "AcceptedOrder", "RobotLinkStatus",
    }
    for m in d["messages"]:
        cls = wire.MESSAGES[m["name"]]
        assert ctypes.sizeof(cls) == m["size"] and ctypes.alignment(cls) == m["align"], m["name"]
        assert cls.type_name() == m["type_name"] and m["type_name"].startswith("tactus::")
        assert [f[0] for f in cls._fields_] == [f["name"] for f in m["fields"]]
    # The response carries a whole telemetry and the request a whole set-point.
    assert wire.Response.telemetry.size == ctypes.sizeof(wire.Telemetry)
    assert wire.Request.setpoint.size == ctypes.sizeof(wire.WireSetpoint)
    # The plant state and the telemetry each carry a whole robot link's status.
    link = ctypes.sizeof(wire.MESSAGES["RobotLinkStatus"])
    assert wire.PlantState.link.size == wire.Telemetry.link.size == link
    # An accepted order carries two whole set-points.
    assert wire.MESSAGES["AcceptedOrder"].resolved.size == ctypes.sizeof(wire.WireSetpoint)


def _perturbed(edit):
    d = copy.deepcopy(wire.DESCRIPTION)
    telemetry = next(m for m in d["messages"] if m["name"] == "Telemetry")
    edit(telemetry)
    return d


def test_a_layout_that_differs_from_the_rust_one_is_refused_with_the_field_named():
    # One field retyped (a u32 read as u64): ctypes' layout no longer matches the offsets.
    def widen(t):
        f = next(f for f in t["fields"] if f["type"] == "u32" and f["name"] != "schema")
        f["type"] = "u64"

    with pytest.raises(wire.LayoutError, match="Telemetry"):
        wire.build(_perturbed(widen))

    # One offset moved (as if Rust had reordered two fields of equal size).
    def shift(t):
        t["fields"][-1]["offset"] += 8

    with pytest.raises(wire.LayoutError, match=r"Telemetry\.\w+: ctypes puts it at"):
        wire.build(_perturbed(shift))

    # A type Python does not know.
    def unknown(t):
        t["fields"][0]["type"] = "u128"

    with pytest.raises(wire.LayoutError, match="unknown type"):
        wire.build(_perturbed(unknown))


def test_service_names_and_enums_come_from_the_description():
    assert wire.service_name("control", "lab") == f"tactus/v{wire.SCHEMA_VERSION}/lab/control/requests"
    assert wire.ENUMS["Mode"][0] == "idle" and wire.CODES["RequestKind"]["status"] == 1
    assert "plant-silent" in wire.CODES["Fault"]
