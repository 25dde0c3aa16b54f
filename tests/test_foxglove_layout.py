"""The Foxglove layout shipped in ``config/`` plots topics the project publishes (no ROS processes)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from gear_monitor.messages.topics import MONITOR_TOPICS, WINDOW_LEVEL_TOPICS
from gear_vibration_sim.messages.run_writer import absolute_topic
from gear_vibration_sim.messages.topics import LEVEL_TOPICS, fleet_namespace, published_topics

LAYOUT = Path(__file__).resolve().parent.parent / "config" / "foxglove_layout.json"
#: The gearbox the layout shows: the demo's first.
NAMESPACE = fleet_namespace(1)


def _panels_in(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels_in(tree["first"]) + _panels_in(tree["second"])


def _paths(config: dict) -> list[str]:
    return [path["value"] for path in config.get("paths", [])]


def test_every_panel_is_placed_and_every_placed_panel_is_configured():
    layout = json.loads(LAYOUT.read_text())
    placed = _panels_in(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]) and len(placed) == len(set(placed))
    assert {panel.split("!")[0] for panel in placed} <= {"Plot", "StateTransitions", "DiagnosticSummary"}


def test_every_message_path_names_a_published_topic_and_a_field_it_has():
    layout = json.loads(LAYOUT.read_text())
    published = {absolute_topic(NAMESPACE, topic) for topic in (*published_topics(), *MONITOR_TOPICS)}
    vectors = {absolute_topic(NAMESPACE, topic) for topic in (*LEVEL_TOPICS, *WINDOW_LEVEL_TOPICS)}
    paths = [path for config in layout["configById"].values() for path in _paths(config)]
    assert len(paths) >= 10
    for path in paths:
        topic, field = re.fullmatch(r"(/[\w/]+)(\..+)", path).groups()
        assert topic in published, path
        if topic in vectors:
            assert field in (".vector.x", ".vector.y", ".vector.z"), path
        else:
            assert field.startswith(".status[0]."), path
    summary = layout["configById"]["DiagnosticSummary!status"]
    assert summary["topicToRender"] in published
    assert summary["hardwareIdFilter"] == NAMESPACE.strip("/")
