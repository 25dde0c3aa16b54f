"""QoS profiles as rosbag2 writes them in the channel metadata ``offered_qos_profiles``.

:class:`OfferedQos` is a profile as plain data, the policies by their rosbag2 names, so that a
recording is written without rclpy (``gear-sim simulate --out`` does not load the ROS client
library), read back as such, and offered on the graph through ``nodes.qos.rclpy_profile``;
rclpy's ``QoSProfile`` is taken wherever a profile is.
"""


from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import yaml

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.units import NS_PER_S

from .errors import BagFormatError

#: The names each policy takes in ``offered_qos_profiles`` (Jazzy's rmw policies, lower case).
POLICY_NAMES: dict[str, tuple[str, ...]] = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_topic", "unknown", "best_available"),
}


@dataclass(frozen=True)
class OfferedQos:
    """A QoS profile by the names rosbag2 records (Jazzy), durations in ns.

    The defaults are rclpy's ``QoSProfile(depth=10)``: keep last, reliable, volatile, the
    middleware's default deadline, lifespan, liveliness and lease (0).

    Raises
    ------
    ParameterError
        A policy name not in :data:`POLICY_NAMES`, a negative depth or duration.
    """

    depth: int = 10
    history: str = "keep_last"
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = "system_default"
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for policy, names in POLICY_NAMES.items():
            if getattr(self, policy) not in names:
                raise ParameterError(policy, getattr(self, policy), f"one of {', '.join(names)}")
        for name in ("depth", "deadline_ns", "lifespan_ns", "liveliness_lease_duration_ns"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 0:
                raise ParameterError(name, getattr(self, name), "an integer >= 0")

    @classmethod
    def of(cls, profile: Any) -> OfferedQos:
        """The record of an :class:`OfferedQos` or an rclpy ``QoSProfile`` (its policies are
        enums, its durations have ``nanoseconds``)."""
        if isinstance(profile, OfferedQos):
            return profile
        return cls(depth=int(profile.depth), history=profile.history.name.lower(),
                   reliability=profile.reliability.name.lower(),
                   durability=profile.durability.name.lower(),
                   deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
                   liveliness=profile.liveliness.name.lower(),
                   liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
                   avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def qos_profiles_to_yaml(profiles: Sequence[Any]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML (Jazzy: policy names, durations as sec/nsec) of
    :class:`OfferedQos` records or rclpy ``QoSProfile`` objects."""
    entries = []
    for profile in map(OfferedQos.of, profiles):
        entries.append({
            "history": profile.history,
            "depth": profile.depth,
            "reliability": profile.reliability,
            "durability": profile.durability,
            "deadline": _duration_to_yaml(profile.deadline_ns),
            "lifespan": _duration_to_yaml(profile.lifespan_ns),
            "liveliness": profile.liveliness,
            "liveliness_lease_duration": _duration_to_yaml(profile.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": profile.avoid_ros_namespace_conventions,
        })
    return yaml.safe_dump(entries, sort_keys=False)


def qos_profiles_from_yaml(text: str) -> list[OfferedQos]:
    """Parse ``offered_qos_profiles`` (Jazzy names or pre-Iron integers); ``""`` gives ``[]``.

    Raises
    ------
    BagFormatError
        If the text is not such a YAML list.
    """
    if not text.strip():
        return []
    try:
        return [OfferedQos(
            history=_policy_name("HistoryPolicy", entry["history"]),
            depth=int(entry["depth"]),
            reliability=_policy_name("ReliabilityPolicy", entry["reliability"]),
            durability=_policy_name("DurabilityPolicy", entry["durability"]),
            deadline_ns=_duration_from_yaml(entry["deadline"]),
            lifespan_ns=_duration_from_yaml(entry["lifespan"]),
            liveliness=_policy_name("LivelinessPolicy", entry["liveliness"]),
            liveliness_lease_duration_ns=_duration_from_yaml(entry["liveliness_lease_duration"]),
            avoid_ros_namespace_conventions=bool(entry["avoid_ros_namespace_conventions"]),
        ) for entry in yaml.safe_load(text)]
    except (yaml.YAMLError, TypeError, KeyError, ValueError, AttributeError) as error:
        raise BagFormatError(f"offered_qos_profiles is not a rosbag2 QoS list: {error}") from None


def _duration_to_yaml(nanoseconds: int) -> dict[str, int]:
    seconds, rest = divmod(int(nanoseconds), NS_PER_S)
    return {"sec": seconds, "nsec": rest}


def _duration_from_yaml(node: dict[str, int]) -> int:
    return int(node["sec"]) * NS_PER_S + int(node["nsec"])


def _policy_name(policy: str, value: Any) -> str:
    """A policy's rosbag2 name; a pre-Iron file's integer is named by rclpy's enum of it."""
    if isinstance(value, int):
        import rclpy.qos
        return getattr(rclpy.qos, policy)(value).name.lower()
    return str(value).lower()
