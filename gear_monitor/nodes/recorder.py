"""MCAP recorder node: what ``ros2 bag record -s mcap`` does, for this project's topics.

The node polls the ROS graph and subscribes to each wanted topic as soon as it has a publisher
(graph polling, as rosbag2 does), with a *raw* subscription: the CDR bytes go to
:class:`~gear_vibration_sim.mcap_io.BagWriter` as they are, so recording costs no
deserialization and memory stays bounded (the writer flushes each full chunk to the OS).

How messages are taken
    The subscriptions belong to a hidden node that no executor spins (``_<name>_intake``); a
    timer of the recorder takes every message waiting on each of them every
    :data:`TAKE_PERIOD_S`, with its message info. An executor would wake once per message: with
    the topics of a fleet (65 subscriptions for 16 gearboxes, over a thousand messages a second)
    rclpy's ``SingleThreadedExecutor``, which rebuilds its wait set in Python on each wake, took
    half a core, and the ``EventsExecutor`` that spins the other nodes cannot pass message info
    (README, "Fleet scale"). The recorder node itself (parameters, timers) is spun by
    :func:`~gear_vibration_sim.nodes.runner.spin_until` on an ``EventsExecutor``. Messages wait in
    the subscriptions' keep-last ``queue_depth`` history meanwhile: a topic faster than
    ``queue_depth`` messages per take period would lose some.

Which topics
    ``topics`` (``--topics``) lists them (relative names are resolved in the node's namespace);
    empty, the node records every topic of its namespace (all topics in ``/``) plus
    ``/diagnostics``, leaving out hidden topics (a name part starting with ``_``) and ROS 2's own
    ``/rosout`` and ``/parameter_events`` (``defaults.ROS_INFRASTRUCTURE_TOPICS``).
Parameters
    Read-only: the file, the split and the subscriptions are set up once at start, so a runtime
    change is refused (``Trying to set a read-only parameter``) instead of being accepted and
    ignored.
QoS
    The subscription is reliable only if every publisher offers reliable, transient-local only if
    every publisher offers it (so latched messages published before the recorder started are
    recorded), keep-last ``queue_depth``; the publishers' offered profiles go into the channel
    metadata ``offered_qos_profiles`` for the player. This is rosbag2's rule. A publisher that
    joins later with an incompatible profile is reported by a warning.
Time stamps
    ``log_time`` is when the message was received, on the node clock: the middleware's reception
    time stamp (system time), with ``use_sim_time:=true`` shifted onto ``/clock`` by the offset
    between the two clocks when it is taken (exact while ``/clock`` runs at real-time rate, else
    off by at most a take period times the rate's difference from 1); the node clock when taken
    if the middleware gives no reception stamp. rosbag2 logs its node clock when its callback
    runs, which an executor's delay makes later. ``publish_time`` is the DDS source
    timestamp of the message (the sender's system time) from rclpy's message info, or
    ``log_time`` when the middleware gives none.
Stopping
    SIGINT and SIGTERM finish the file (open chunk, indexes, statistics, footer) and exit with 0.
    After SIGKILL the complete chunks are readable with ``BagReader(path, recover=True)`` or
    ``gear-monitor info --recover`` / ``gear-monitor replay --recover``.
"""

from __future__ import annotations

import argparse
import bisect
import datetime
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import rclpy
from rclpy.clock import Clock as NodeClock
from rclpy.clock import ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

from gear_vibration_sim.bag.errors import BagExistsError, MessageTypeError
from gear_vibration_sim.bag.format import COMPRESSION_CHOICES, DEFAULT_CHUNK_SIZE
from gear_vibration_sim.bag.schema import message_class
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.messages.cdr import INT32, CdrReader
from gear_vibration_sim.nodes.parameters import descriptor
from gear_vibration_sim.nodes.runner import spin_until
from gear_vibration_sim.shutdown import stop_on_signals
from gear_vibration_sim.units import NS_PER_S

from .defaults import CLOCK_TOPIC, RECORDER_QUEUE_DEPTH, ROS_INFRASTRUCTURE_TOPICS

#: Topic recorded besides the namespace's topics when no list is given (aggregated diagnostics).
DIAGNOSTICS_TOPIC = "/diagnostics"
#: rosbag2's default topic polling interval.
DEFAULT_DISCOVERY_PERIOD_S = 0.1
#: How often the waiting messages are taken, s (see "How messages are taken").
TAKE_PERIOD_S = 0.02


def subscription_qos(offered: Sequence[QoSProfile], depth: int = RECORDER_QUEUE_DEPTH) -> QoSProfile:
    """The QoS to subscribe with so that every offered profile matches (rosbag2's rule).

    Reliable if every publisher is reliable, else best effort (a reliable request does not match a
    best-effort offer); transient local if every publisher is, else volatile. Deadline, lifespan
    and liveliness keep their defaults, which match any offer.

    Parameters
    ----------
    offered : sequence of QoSProfile
        The publishers' profiles (``get_publishers_info_by_topic``); empty gives reliable and
        volatile.
    depth : int
        Keep-last history depth.
    """
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    transient = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient
                    else DurabilityPolicy.VOLATILE))


def default_output_name(now: datetime.datetime | None = None) -> str:
    """``recording_<UTC time>.mcap``, e.g. ``recording_20250114T093000Z.mcap``."""
    now = now or datetime.datetime.now(datetime.timezone.utc)
    return f"recording_{now.astimezone(datetime.timezone.utc):%Y%m%dT%H%M%SZ}.mcap"


def _matches(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether a publisher's offer satisfies a subscription's reliability and durability."""
    return not ((requested.reliability == ReliabilityPolicy.RELIABLE
                 and offered.reliability != ReliabilityPolicy.RELIABLE)
                or (requested.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    and offered.durability != DurabilityPolicy.TRANSIENT_LOCAL))


@dataclass
class _Recording:
    """A recorded topic's subscription, its message class and the publisher count last looked
    at."""

    subscription: Any
    msg_class: type
    publishers: int


def _is_hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


class RecorderNode(Node):
    """Record topics to an MCAP file as rosbag2 would.

    Parameters (ROS)
    ----------------
    output : str
        File to write, or a directory for the default name; ``""``: the default name in the
        working directory.
    topics : string array
        Topics to record; empty: the namespace's topics plus ``/diagnostics``, without
        ``/rosout`` and ``/parameter_events``.
    overwrite : bool
        Replace an existing file (default: refuse).
    max_bytes : int
        Split into ``<stem>_<n>.mcap`` files of at most this many bytes of messages (0: no split).
    max_duration_s : float
        Split when a file spans this long (0: no split).
    chunk_size : int
        Uncompressed bytes per chunk: the most a killed recorder loses.
    compression : str
        Chunk compression: ``none`` (the default), ``lz4`` or ``zstd``.
    queue_depth : int
        Subscription history depth.
    discovery_period_s : float
        Graph polling period.

    Raises
    ------
    BagExistsError
        The output exists and ``overwrite`` is false.
    ParameterError
        A parameter is out of range.
    """

    def __init__(self, **node_kwargs: Any):
        super().__init__("recorder", **node_kwargs)

        def fixed(name: str, value: Any) -> Any:
            return self.declare_parameter(
                name, value, descriptor("Fixed for the run (see gear-monitor record --help).",
                                        read_only=True)).value

        output = fixed("output", "")
        topics = fixed("topics", Parameter.Type.STRING_ARRAY) or []
        overwrite = fixed("overwrite", False)
        max_bytes = fixed("max_bytes", 0)
        max_duration_s = fixed("max_duration_s", 0.0)
        chunk_size = fixed("chunk_size", DEFAULT_CHUNK_SIZE)
        compression = fixed("compression", "none")
        if compression not in COMPRESSION_CHOICES:
            raise ParameterError("compression", compression, " or ".join(COMPRESSION_CHOICES))
        self._depth = fixed("queue_depth", RECORDER_QUEUE_DEPTH)
        period = fixed("discovery_period_s", DEFAULT_DISCOVERY_PERIOD_S)
        if self._depth < 1:
            raise ParameterError("queue_depth", self._depth, "an integer >= 1")
        if not period > 0:
            raise ParameterError("discovery_period_s", period, "> 0 s")
        if max_bytes < 0 or max_duration_s < 0:
            raise ParameterError("max_bytes/max_duration_s", (max_bytes, max_duration_s),
                                 ">= 0 (0: no split)")

        path = Path(output) if output else Path(default_output_name())
        if path.is_dir():
            path = path / default_output_name()
        self._wanted = {self.resolve_topic_name(t) for t in topics}
        try:
            self._writer = BagWriter(path, overwrite=overwrite, chunk_size=chunk_size,
                                     compression=COMPRESSION_CHOICES[compression],
                                     max_bytes=max_bytes or None,
                                     max_duration_s=max_duration_s or None)
        except BagExistsError as error:
            raise BagExistsError(f"{error} (command line: --overwrite)") from None
        self._topic_subscriptions: dict[str, _Recording] = {}
        self._intake = Node(f"_{self.get_name()}_intake", namespace=self.get_namespace(),
                            context=self.context, start_parameter_services=False,
                            enable_rosout=False)
        self._sim_clock = _ClockAtReception(self._intake, self._depth)
        self._skipped: set[str] = set()
        self._counts: dict[str, int] = {}
        #: Taken messages received after the last take began, written at the next one.
        self._deferred: list[tuple[int, str, bytes, int]] = []
        self._cutoff_ns = 0
        #: Set when writing failed (disk full...): the recording stops with a non-zero status.
        self.failure: str | None = None
        self.get_logger().info(
            f"recording to {path} "
            f"({', '.join(sorted(self._wanted)) if self._wanted else self._scope()})")
        # Steady clock: with use_sim_time a node-clock timer would wait for /clock, and a player
        # waiting for our subscriptions before it publishes /clock would wait forever.
        steady = NodeClock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period, self._discover, clock=steady)
        self.create_timer(TAKE_PERIOD_S, self.take_waiting, clock=steady)
        self._discover()

    @property
    def paths(self) -> tuple[Path, ...]:
        """Files written so far."""
        return self._writer.paths

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages recorded per topic."""
        return dict(self._counts)

    def close(self) -> None:
        """Finish the file(s): open chunk, indexes, statistics, footer."""
        self._writer.close()
        total = sum(self._counts.values())
        self.get_logger().info(
            f"recorded {total} messages on {len(self._counts)} topics to "
            f"{', '.join(str(p) for p in self._writer.paths)}")

    def destroy_node(self) -> None:
        self._intake.destroy_node()
        super().destroy_node()

    # discovery

    def _scope(self) -> str:
        namespace = self.get_namespace()
        return ("all topics" if namespace == "/"
                else f"topics under {namespace}/ and {DIAGNOSTICS_TOPIC}")

    def _wants(self, topic: str) -> bool:
        if self._wanted:
            return topic in self._wanted
        namespace = self.get_namespace().rstrip("/")
        return (topic == DIAGNOSTICS_TOPIC or topic.startswith(namespace + "/")) \
            and not _is_hidden(topic) and topic not in ROS_INFRASTRUCTURE_TOPICS

    def _discover(self) -> None:
        self._check_new_publishers()
        for topic, types in self.get_topic_names_and_types():
            known = topic in self._topic_subscriptions or topic in self._skipped
            if known or not self._wants(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"it has {len(types)} types ({', '.join(types)})")
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if offered:  # subscribe only once a publisher tells us the QoS to ask for
                self._subscribe(topic, types[0], offered)

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not recording {topic}: {reason}")

    def _subscribe(self, topic: str, type_name: str, offered: list[QoSProfile]) -> None:
        try:
            msg_class = message_class(type_name)
            self._writer.add_topic(topic, type_name, offered)
        except MessageTypeError as error:
            self._skip(topic, str(error))
            return
        qos = subscription_qos(offered, self._depth)
        self._counts[topic] = 0
        # No QoS event handlers (they would be waitables of an executor) and a callback that
        # never runs: the intake node is not spun, take_waiting takes the messages.
        subscription = self._intake.create_subscription(
            msg_class, topic, _taken_by_timer, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._topic_subscriptions[topic] = _Recording(subscription, msg_class, len(offered))
        self.get_logger().info(f"subscribed to {topic} [{type_name}] "
                               f"{qos.reliability.name.lower()}/{qos.durability.name.lower()}")

    def _check_new_publishers(self) -> None:
        """Warn about publishers that joined with a QoS the subscription cannot match.

        Polled with the graph instead of an incompatible-QoS event handler: rclpy's executor
        walks every event handler on each wake, which costs about 10 % of a core at 5 kHz.
        """
        for topic, recording in self._topic_subscriptions.items():
            count = self.count_publishers(topic)
            if count == recording.publishers:
                continue
            recording.publishers = count
            qos = recording.subscription.qos_profile
            incompatible = [info.node_name for info in self.get_publishers_info_by_topic(topic)
                            if not _matches(info.qos_profile, qos)]
            if incompatible:
                self.get_logger().warning(
                    f"publisher(s) {', '.join(incompatible)} of {topic} offer a QoS that the "
                    f"recorder's {qos.reliability.name.lower()}/{qos.durability.name.lower()} "
                    f"subscription does not match: their messages are not recorded")

    def take_waiting(self, *, final: bool = False) -> None:
        """Take every message waiting on every subscription (at most ``queue_depth`` each) with
        rclpy's own take call, and write them in the order they were received; a write that
        fails stops the recording.

        Only the messages received before the take began are written (``final``: all): one
        that arrives during the take, on a topic already taken from, waits for the next take,
        so the file is in reception order across takes, as an executor's would be.
        """
        if self.failure is not None:
            return
        clock = self.get_clock()
        cutoff_ns = time.time_ns()      # the reception stamps' clock: system time
        taken = self._deferred
        for topic, recording in self._topic_subscriptions.items():
            handle = recording.subscription.handle
            with handle:
                for _ in range(self._depth):
                    message = handle.take_message(recording.msg_class, True)
                    if message is None:
                        break
                    data, info = message
                    taken.append((info.get("received_timestamp") or 0, topic, data,
                                  info.get("source_timestamp") or 0))
        taken.sort(key=lambda message: message[0])
        due = len(taken) if final else bisect.bisect_right(taken, cutoff_ns,
                                                           key=lambda message: message[0])
        self._deferred = taken[due:]
        if clock.ros_time_is_active:
            # After the messages: every /clock received before them is taken.
            self._sim_clock.take(keep_from_ns=self._cutoff_ns)
            on_clock = self._sim_clock.at
        else:
            on_clock = None
        self._cutoff_ns = cutoff_ns
        now_ns = clock.now().nanoseconds
        counts = self._counts
        for received, topic, data, publish_time in taken[:due]:
            log_time = (on_clock(received) if on_clock else received) or now_ns
            try:
                self._writer.write(topic, data, log_time, publish_time or log_time)
            except (OSError, GearSimError) as error:
                self.failure = f"cannot write {topic}: {error}"
                return
            counts[topic] += 1


class _ClockAtReception:
    """The ``/clock`` in force when a message was received, from the system-time reception
    stamps of the ``/clock`` messages (taken like the recorded ones, so the recorder's log time
    on simulated time is what its node clock read when the message arrived).

    Parameters
    ----------
    intake : Node
        The recorder's node that is not spun.
    depth : int
        ``/clock`` messages kept between two takes.
    """

    def __init__(self, intake: Node, depth: int):
        self._subscription = intake.create_subscription(
            Clock, CLOCK_TOPIC, _taken_by_timer,
            QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self._received_ns: list[int] = []
        self._clock_ns: list[int] = []

    def take(self, keep_from_ns: int) -> None:
        """Take the ``/clock`` messages received since the last take, forgetting those that
        were superseded before system time ``keep_from_ns`` (no message still to be logged was
        received before it)."""
        first = max(bisect.bisect_right(self._received_ns, keep_from_ns) - 1, 0)
        del self._received_ns[:first], self._clock_ns[:first]
        handle = self._subscription.handle
        with handle:
            while (message := handle.take_message(Clock, True)) is not None:
                data, info = message
                reader = CdrReader(data)
                sec, nanosec = reader.uint32(INT32), reader.uint32()
                self._received_ns.append(info.get("received_timestamp") or 0)
                self._clock_ns.append(sec * NS_PER_S + nanosec)

    def at(self, received_ns: int) -> int:
        """The clock in force at system time ``received_ns`` (0: none yet, or no stamp)."""
        k = bisect.bisect_right(self._received_ns, received_ns) - 1
        return self._clock_ns[k] if received_ns and k >= 0 else 0


def _taken_by_timer(_: bytes) -> None:
    """The intake subscriptions' callback, never called: their node is not spun."""


def _overrides(options: argparse.Namespace) -> list[Parameter]:
    """Command-line options as parameter overrides (they win over ``--ros-args -p``)."""
    pairs = [("output", options.output), ("topics", options.topics),
             ("overwrite", options.overwrite or None), ("max_bytes", options.max_bytes),
             ("max_duration_s", options.max_duration), ("chunk_size", options.chunk_size),
             ("compression", options.compression),
             ("queue_depth", options.queue_depth)]
    return [Parameter(name, value=value) for name, value in pairs if value is not None]


def run(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """Record until SIGINT or SIGTERM; return the exit status.

    Parameters
    ----------
    options : argparse.Namespace
        Parsed :func:`add_arguments` options.
    ros_args : sequence of str
        Command line handed to ``rclpy.init`` (``--ros-args ...``).
    """
    with stop_on_signals() as stop:
        return _record(options, ros_args, stop)


def _record(options: argparse.Namespace, ros_args: Sequence[str], stop: list[bool]) -> int:
    # The flag is looked at between executor waits, so the file is never cut in a write.
    rclpy.init(args=list(ros_args), signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = RecorderNode(parameter_overrides=_overrides(options))
        executor = EventsExecutor()
        try:
            executor.add_node(node)
            spin_until(executor, lambda: not stop and node.failure is None)
        finally:
            executor.shutdown()
        node.take_waiting(final=True)  # what arrived since the last take
        if node.failure is not None:
            print(f"record: error: {node.failure}", file=sys.stderr)
            return 1
        return 0
    except (GearSimError, ParameterException, NameValidationException) as error:
        print(f"record: error: {error}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()  # also after an unexpected exception: the file stays readable
            node.destroy_node()
        rclpy.try_shutdown()
