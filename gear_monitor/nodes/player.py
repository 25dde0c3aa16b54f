"""MCAP player node: republish a recording with its recorded timing, as ``ros2 bag play`` does.

Timing
    Message ``i`` is due at ``wall_0 + (log_time_i - log_time_0) / rate`` on the monotonic clock,
    computed from the same origin for every message, so lateness never accumulates (no drift over
    long files); the player sleeps until each due time and publishes late messages at once.
    ``log_time`` (the receive time the recorder wrote) alone drives the timing, as in rosbag2.
Publishing
    rclpy's ``Publisher.publish`` takes serialized ``bytes``, so the recorded CDR goes out as it
    is, without deserialization. Each publisher offers a QoS derived from the recorded
    ``offered_qos_profiles``: reliable if any recorded publisher was reliable, transient local if
    any was (either way every subscriber that matched a recorded publisher matches the player),
    keep-last ``queue_depth``.
Clock
    With ``clock_hz`` > 0 (``--clock [HZ]``) the node publishes ``/clock`` (best effort, as rclpy's
    time source subscribes to it) at that rate and just before every message, holding the
    recording's time, so ``use_sim_time`` nodes run on the recording's clock.
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TextIO

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from gear_vibration_sim.bag.errors import BagError, BagTruncatedError
from gear_vibration_sim.bag.qos import qos_profiles_from_yaml
from gear_vibration_sim.bag.reader import BagMessage, BagReader
from gear_vibration_sim.bag.schema import message_class
from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.nodes.qos import rclpy_profile
from gear_vibration_sim.shutdown import stop_on_signals
from gear_vibration_sim.units import NS_PER_S

from .defaults import CLOCK_TOPIC, PLAYER_DELAY_S, PLAYER_QUEUE_DEPTH, ROS_INFRASTRUCTURE_TOPICS

#: Longest wait for reliable subscribers to acknowledge the last messages: a little more than
#: Fast DDS's 3 s heartbeat period, after which a reader acknowledges at the latest.
ACK_TIMEOUT_S = 4.0
#: Longest single sleep, so that SIGINT/SIGTERM are acted on promptly.
_MAX_SLEEP_NS = 50_000_000
_PROGRESS_PERIOD_NS = 100_000_000
_MATCH_POLL_S = 0.02


class PlaybackError(BagError):
    """The recording cannot be played as asked (no messages, unknown topic, mixed types)."""


def publisher_qos(offered: Sequence[QoSProfile], depth: int = PLAYER_QUEUE_DEPTH) -> QoSProfile:
    """QoS the player offers on a topic, from the recorded publishers' profiles.

    Reliable if any recorded publisher was reliable, transient local if any was: a reliable or
    transient-local offer also serves best-effort and volatile subscribers, so every subscriber
    that matched one of the recorded publishers matches the player. No profile gives rclpy's
    default (reliable, volatile). Keep last ``depth``.
    """
    reliable = not offered or any(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient = any(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))


@dataclass(frozen=True)
class Timeline:
    """Mapping between recording time and the monotonic clock for one pass over the file.

    Parameters
    ----------
    bag_origin_ns : int
        Log time that plays at ``wall_origin_ns``.
    wall_origin_ns : int
        ``time.monotonic_ns()`` at the start of the pass.
    rate : float
        Playback speed factor (2 = twice as fast).
    """

    bag_origin_ns: int
    wall_origin_ns: int
    rate: float

    def due(self, log_time_ns: int) -> int:
        """Monotonic time at which a message of this log time is published."""
        return self.wall_origin_ns + round((log_time_ns - self.bag_origin_ns) / self.rate)

    def bag_time(self, wall_ns: int) -> int:
        """Recording time shown at monotonic time ``wall_ns``."""
        return self.bag_origin_ns + round((wall_ns - self.wall_origin_ns) * self.rate)


class _Progress:
    """``time / duration (percent)`` on one self-overwriting line, at most 10 times a second."""

    def __init__(self, stream: TextIO, duration_ns: int):
        self._stream = stream
        self._duration_s = duration_ns / NS_PER_S
        self._next_ns = 0

    def show(self, elapsed_ns: int, now_ns: int, *, force: bool = False) -> None:
        if now_ns < self._next_ns and not force:
            return
        self._next_ns = now_ns + _PROGRESS_PERIOD_NS
        elapsed_s = max(0.0, elapsed_ns / NS_PER_S)
        percent = 100.0 * elapsed_s / self._duration_s if self._duration_s > 0 else 100.0
        self._stream.write(f"\r[replay] {elapsed_s:9.2f} / {self._duration_s:.2f} s "
                           f"({min(percent, 100.0):5.1f} %)")
        self._stream.flush()

    def finish(self) -> None:
        self._stream.write("\n")
        self._stream.flush()


class PlayerNode(Node):
    """Republish recorded topics with their recorded timing.

    Parameters (ROS)
    ----------------
    files : string array
        The ``.mcap`` files (several, e.g. split parts, are merged by log time).
    rate : float
        Speed factor (> 0).
    loop : bool
        Start again at the end.
    start_offset_s : float
        Skip this much of the beginning of the recording.
    topics : string array
        Only these topics (default: all but ``/rosout`` and ``/parameter_events``, which
        replayed would pose as log lines and parameter changes of nodes that are not running).
    clock_hz : float
        Publish ``/clock`` at this rate (0: no clock).
    recover : bool
        Play what a killed recorder left (files without summary or footer).
    delay_s : float
        Wait before the first message.
    wait_for_subscribers : int
        Before that, wait until every played topic has this many matched subscribers.
    queue_depth : int
        Publishers' history depth.
    progress : bool
        Show progress on stderr even when it is not a terminal.

    Raises
    ------
    BagError
        A file is missing, not a ROS 2 MCAP file, truncated (without ``recover``), or the
        selection has no message.
    ParameterError
        A parameter is out of range.
    """

    def __init__(self, **node_kwargs: Any):
        super().__init__("player", **node_kwargs)
        files = self.declare_parameter("files", Parameter.Type.STRING_ARRAY).value or []
        self._rate = self.declare_parameter("rate", 1.0).value
        self._loop = self.declare_parameter("loop", False).value
        offset_s = self.declare_parameter("start_offset_s", 0.0).value
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY).value or []
        self._clock_hz = self.declare_parameter("clock_hz", 0.0).value
        recover = self.declare_parameter("recover", False).value
        self._delay_s = self.declare_parameter("delay_s", PLAYER_DELAY_S).value
        depth = self.declare_parameter("queue_depth", PLAYER_QUEUE_DEPTH).value
        progress = self.declare_parameter("progress", False).value
        self._wait_for_subscribers = self.declare_parameter("wait_for_subscribers", 0).value
        _require("files", files, bool(files), "at least one file")
        _require("rate", self._rate, self._rate > 0, "> 0")
        _require("start_offset_s", offset_s, offset_s >= 0, ">= 0 s")
        _require("clock_hz", self._clock_hz, self._clock_hz >= 0, ">= 0 Hz (0: no clock)")
        _require("delay_s", self._delay_s, self._delay_s >= 0, ">= 0 s")
        _require("queue_depth", depth, depth >= 1, ">= 1")
        _require("wait_for_subscribers", self._wait_for_subscribers,
                 self._wait_for_subscribers >= 0, ">= 0")

        self._readers: list[BagReader] = []
        try:
            for path in files:
                self._readers.append(_open(path, recover))
            self._types = self._topic_types()
            self._selected = self._select([self.resolve_topic_name(t) for t in topics])
            with_messages = [r for r in self._readers if r.message_count]
            if not with_messages:
                raise PlaybackError(f"{', '.join(files)}: no messages to play")
            start = min(r.start_time_ns for r in with_messages)
            self._end_ns = max(r.end_time_ns for r in with_messages)
            self._origin_ns = start + round(offset_s * NS_PER_S)
            if self._origin_ns > self._end_ns:
                raise PlaybackError(f"start offset {offset_s} s is past the end of the recording "
                                    f"({(self._end_ns - start) / NS_PER_S:.3f} s long)")
            self._topic_publishers = {
                topic: self.create_publisher(message_class(self._types[topic]), topic,
                                             publisher_qos(self._offered(topic), depth))
                for topic in self._selected}
        except BaseException:
            self.close()
            raise
        self._clock_publisher = (self.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
            if self._clock_hz > 0 else None)
        self._show_progress = progress or sys.stderr.isatty()
        self.published = 0
        self.get_logger().info(
            f"playing {len(self._selected)} topics, {(self._end_ns - self._origin_ns) / 1e9:.2f} s "
            f"at rate {self._rate:g}{' in a loop' if self._loop else ''}")

    def close(self) -> None:
        """Close the recordings."""
        for reader in self._readers:
            reader.close()

    def wait_for_acks(self, timeout_s: float = ACK_TIMEOUT_S) -> bool:
        """Wait until reliable subscribers have acknowledged everything published (so the last
        messages are not lost when the process ends); False on timeout."""
        deadline = time.monotonic() + timeout_s
        return all(publisher.wait_for_all_acked(
            Duration(nanoseconds=max(0, round((deadline - time.monotonic()) * NS_PER_S))))
            for publisher in self._topic_publishers.values())

    def play(self, stop: Callable[[], bool]) -> bool:
        """Play until the end (or forever with ``loop``) or until ``stop()`` is true.

        Returns
        -------
        bool
            True if the end was reached, False if stopped.
        """
        progress = _Progress(sys.stderr, self._end_ns - self._origin_ns) \
            if self._show_progress else None
        try:
            if not self._wait_for_matches(stop):
                return False
            wall_start = time.monotonic_ns()
            if not self._wait(wall_start + round(self._delay_s * NS_PER_S), None, stop):
                return False
            while True:
                if not self._play_once(Timeline(self._origin_ns, time.monotonic_ns(), self._rate),
                                       stop, progress):
                    return False
                if not self._loop:
                    return True
        finally:
            if progress is not None:
                progress.finish()

    # internals

    def _wait_for_matches(self, stop: Callable[[], bool]) -> bool:
        """Wait until every played topic has ``wait_for_subscribers`` matched subscribers.

        Discovery of a new process can take one announcement period of the middleware (about
        3 s with Fast DDS), so a fixed delay is not enough where every message must arrive.
        """
        wanted = self._wait_for_subscribers
        if wanted and not self._matched(wanted):
            self.get_logger().info(f"waiting for {wanted} subscriber(s) on every played topic")
        while not self._matched(wanted):
            if stop():
                return False
            time.sleep(_MATCH_POLL_S)
        return True

    def _matched(self, wanted: int) -> bool:
        return all(publisher.get_subscription_count() >= wanted
                   for publisher in self._topic_publishers.values())

    def _topic_types(self) -> dict[str, str]:
        types: dict[str, str] = {}
        for reader in self._readers:
            for name, info in reader.topics.items():
                if types.setdefault(name, info.type_name) != info.type_name:
                    raise PlaybackError(f"topic {name} has type {types[name]} in one file and "
                                        f"{info.type_name} in {reader.path}")
        return types

    def _select(self, topics: list[str]) -> list[str]:
        unknown = [t for t in topics if t not in self._types]
        if unknown:
            raise PlaybackError(f"topic(s) {', '.join(unknown)} not in the recording; it has "
                                f"{', '.join(sorted(self._types)) or 'no topics'}")
        selected = sorted(topics or (t for t in self._types if t not in ROS_INFRASTRUCTURE_TOPICS))
        if self._clock_hz > 0 and CLOCK_TOPIC in selected:
            self.get_logger().warning("the recorded /clock is not played: --clock publishes it")
            selected.remove(CLOCK_TOPIC)
        if not any(reader.topics[t].message_count for reader in self._readers
                   for t in selected if t in reader.topics):
            raise PlaybackError(f"no messages on {', '.join(selected) or 'any topic'}")
        return selected

    def _offered(self, topic: str) -> list[QoSProfile]:
        return [rclpy_profile(profile) for reader in self._readers if topic in reader.topics
                for profile in qos_profiles_from_yaml(reader.topics[topic].offered_qos_profiles)]

    def _messages(self) -> Iterator[BagMessage]:
        streams = [reader.messages(self._selected, deserialize=False) for reader in self._readers]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def _play_once(self, timeline: Timeline, stop: Callable[[], bool],
                   progress: _Progress | None) -> bool:
        clock = self._clock_publisher
        for message in self._messages():
            if message.log_time_ns < self._origin_ns:
                continue
            if not self._wait(timeline.due(message.log_time_ns), timeline, stop, progress):
                return False
            if clock is not None:
                self._publish_clock(message.log_time_ns)
            data = message.message  # publish() takes exactly bytes, not other buffers
            self._topic_publishers[message.topic].publish(
                data if type(data) is bytes else bytes(data))
            self.published += 1
            if progress is not None:
                progress.show(message.log_time_ns - self._origin_ns, time.monotonic_ns())
        if progress is not None:
            progress.show(self._end_ns - self._origin_ns, time.monotonic_ns(), force=True)
        return True

    def _wait(self, due_ns: int, timeline: Timeline | None, stop: Callable[[], bool],
              progress: _Progress | None = None) -> bool:
        """Sleep until ``due_ns`` (monotonic), ticking /clock; False if stopped meanwhile."""
        tick_ns = round(NS_PER_S / self._clock_hz) if self._clock_hz > 0 else 0
        while True:
            if stop():
                return False
            now = time.monotonic_ns()
            if now >= due_ns:
                return True
            if progress is not None and timeline is not None:
                progress.show(timeline.bag_time(now) - self._origin_ns, now)
            wake = min(due_ns, now + _MAX_SLEEP_NS)
            if timeline is not None and tick_ns:
                # Ticks sit on a fixed grid from the pass's origin, so their rate does not drift.
                next_tick = now + tick_ns - (now - timeline.wall_origin_ns) % tick_ns
                if next_tick < wake:
                    time.sleep((next_tick - now) / NS_PER_S)
                    self._publish_clock(timeline.bag_time(next_tick))
                    continue
            time.sleep((wake - now) / NS_PER_S)

    def _publish_clock(self, time_ns: int) -> None:
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(max(time_ns, 0), NS_PER_S)
        self._clock_publisher.publish(message)


def _require(name: str, value: Any, ok: bool, allowed: str) -> None:
    if not ok:
        raise ParameterError(name, value, allowed)


def _open(path: str, recover: bool) -> BagReader:
    try:
        return BagReader(path, recover=recover)
    except BagTruncatedError as error:
        raise error.on_command_line() from None


def _overrides(options: argparse.Namespace) -> list[Parameter]:
    """Command-line options as parameter overrides (they win over ``--ros-args -p``)."""
    pairs = [("files", [str(Path(f)) for f in options.files]), ("rate", options.rate),
             ("loop", options.loop or None), ("start_offset_s", options.start_offset),
             ("topics", options.topics), ("clock_hz", options.clock),
             ("recover", options.recover or None), ("delay_s", options.delay),
             ("queue_depth", options.queue_depth), ("progress", options.progress or None),
             ("wait_for_subscribers", options.wait_for_subscribers)]
    return [Parameter(name, value=value) for name, value in pairs if value is not None]


def run(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """Play until the end, or until SIGINT or SIGTERM; return the exit status.

    Parameters
    ----------
    options : argparse.Namespace
        Parsed :func:`add_arguments` options.
    ros_args : sequence of str
        Command line handed to ``rclpy.init`` (``--ros-args ...``).
    """
    with stop_on_signals() as stop:
        return _play(options, ros_args, stop)


def _play(options: argparse.Namespace, ros_args: Sequence[str], stop: list[bool]) -> int:
    rclpy.init(args=list(ros_args), signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = PlayerNode(parameter_overrides=_overrides(options))
        finished = node.play(lambda: bool(stop) or not rclpy.ok())
        if finished and not node.wait_for_acks():
            node.get_logger().warning("some subscribers did not acknowledge the last messages")
        node.get_logger().info(f"published {node.published} messages")
        return 0
    except (GearSimError, ParameterException, NameValidationException) as error:
        print(f"replay: error: {error}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
