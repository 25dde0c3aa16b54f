"""QoS profiles as rosbag2 writes them in the channel metadata ``offered_qos_profiles``.
"""


from __future__ import annotations

from typing import Any, Sequence

import yaml
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from gear_vibration_sim.units import NS_PER_S

from .errors import BagFormatError

# --- QoS ---------------------------------------------------------------------------------------

def qos_profiles_to_yaml(profiles: Sequence[QoSProfile]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML (Jazzy: policy names, durations as sec/nsec)."""
    entries = [{
        "history": HistoryPolicy(profile.history).name.lower(),
        "depth": int(profile.depth),
        "reliability": ReliabilityPolicy(profile.reliability).name.lower(),
        "durability": DurabilityPolicy(profile.durability).name.lower(),
        "deadline": _duration_to_yaml(profile.deadline),
        "lifespan": _duration_to_yaml(profile.lifespan),
        "liveliness": LivelinessPolicy(profile.liveliness).name.lower(),
        "liveliness_lease_duration": _duration_to_yaml(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    } for profile in profiles]
    return yaml.safe_dump(entries, sort_keys=False)


def qos_profiles_from_yaml(text: str) -> list[QoSProfile]:
    """Parse ``offered_qos_profiles`` (Jazzy names or pre-Iron integers); ``""`` gives ``[]``.

    Raises
    ------
    BagFormatError
        If the text is not such a YAML list.
    """
    if not text.strip():
        return []
    try:
        return [QoSProfile(
            history=_policy(HistoryPolicy, entry["history"]),
            depth=int(entry["depth"]),
            reliability=_policy(ReliabilityPolicy, entry["reliability"]),
            durability=_policy(DurabilityPolicy, entry["durability"]),
            deadline=_duration_from_yaml(entry["deadline"]),
            lifespan=_duration_from_yaml(entry["lifespan"]),
            liveliness=_policy(LivelinessPolicy, entry["liveliness"]),
            liveliness_lease_duration=_duration_from_yaml(entry["liveliness_lease_duration"]),
            avoid_ros_namespace_conventions=bool(entry["avoid_ros_namespace_conventions"]),
        ) for entry in yaml.safe_load(text)]
    except (yaml.YAMLError, TypeError, KeyError, ValueError) as error:
        raise BagFormatError(f"offered_qos_profiles is not a rosbag2 QoS list: {error}") from None


def _duration_to_yaml(duration: Duration) -> dict[str, int]:
    seconds, nanoseconds = divmod(duration.nanoseconds, NS_PER_S)
    return {"sec": seconds, "nsec": nanoseconds}


def _duration_from_yaml(node: dict[str, int]) -> Duration:
    return Duration(nanoseconds=int(node["sec"]) * NS_PER_S + int(node["nsec"]))


def _policy(enum: type, value: Any) -> Any:
    return enum(value) if isinstance(value, int) else enum[str(value).upper()]
