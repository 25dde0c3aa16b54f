"""DiagnosticArray statuses read straight from CDR: what rclpy's deserializer gives, bad input;
messages written straight to CDR: the bytes of an independent serializer (rosbags)."""

from __future__ import annotations

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message
from rosbags_cdr import rosbags_cdr
from std_msgs.msg import Header

from gear_vibration_sim.messages.diagnostics import diagnostics_message
from gear_vibration_sim.messages.diagnostics_cdr import (
    DiagnosticsFormatError,
    decode_statuses,
    encode_diagnostic_array,
)
from gear_vibration_sim.messages.stamps import time_msg


def rclpy_view(payload: bytes) -> tuple[int, list[tuple]]:
    """The same fields as rclpy deserializes them."""
    msg = deserialize_message(payload, DiagnosticArray)
    stamp = msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec, [
        (s.level[0], s.name, s.message, s.hardware_id, {kv.key: kv.value for kv in s.values})
        for s in msg.status]


def mixed_array() -> DiagnosticArray:
    """Lengths 0 to 7 (every CDR padding), non-ASCII text, no values, several statuses."""
    statuses = [
        DiagnosticStatus(level=DiagnosticStatus.STALE, name="gear_monitor: gb1",
                         message="Fenster 12 – Zahnfuß", hardware_id="gb1",
                         values=[KeyValue(key="k" * n, value="v" * (7 - n)) for n in range(8)]),
        DiagnosticStatus(level=DiagnosticStatus.OK, name="", message="", hardware_id="",
                         values=[]),
        DiagnosticStatus(level=DiagnosticStatus.WARN, name="x", message="µ", hardware_id="gb2",
                         values=[KeyValue(key="score", value="7.25"),
                                 KeyValue(key="fired", value="rms,peak")]),
    ]
    return DiagnosticArray(header=Header(stamp=time_msg(1_234_567_890_123), frame_id="plant"),
                           status=statuses)


MESSAGES = [
    diagnostics_message(5_000_000_007, "gb1", DiagnosticStatus.ERROR, "crack 1.5 mm",
                        {"speed_rpm": 2400.0, "cracked_tooth": 3, "lag_s": 0.0125}),
    mixed_array(),
    DiagnosticArray(),
]
MESSAGE_IDS = ["simulator status", "mixed", "empty"]


@pytest.mark.parametrize("msg", MESSAGES, ids=MESSAGE_IDS)
def test_decoded_statuses_are_rclpys(msg):
    payload = serialize_message(msg)
    stamp_ns, statuses = decode_statuses(payload)
    assert (stamp_ns, [tuple(s) for s in statuses]) == rclpy_view(payload)
    assert all(type(s.level) is int for s in statuses)


def test_a_truncated_or_foreign_payload_is_refused_in_one_line():
    payload = serialize_message(mixed_array())
    for broken in (payload[:40], payload[:-9], payload[:4] + b"\xff" * 40):
        with pytest.raises(DiagnosticsFormatError, match="not valid CDR"):
            decode_statuses(broken)


@pytest.mark.parametrize("msg", MESSAGES, ids=MESSAGE_IDS)
def test_encoded_array_is_rosbags_bytes_and_decodes_to_the_message(msg):
    payload = encode_diagnostic_array(msg)
    assert payload == rosbags_cdr(msg)
    assert deserialize_message(payload, DiagnosticArray) == msg
    assert len(payload) == len(serialize_message(msg))
