"""Offline crack analysis of MCAP recordings, and baselines learned from healthy recordings.

The recording is judged by the node's own code (:class:`gear_monitor.detection.pipeline.StreamMonitor`
around :class:`~gear_monitor.detection.detector.CrackDetector`): the blocks of the
``vibration/sensors`` topic (``vibration/block`` if the recording has no sensor stream or the
channel is not a sensor's: :func:`find_block_topic`) in recorded order, under the operating point
of the simulator's statuses recorded on ``/diagnostics`` (or one given by the caller). The
differences from a live run: samples are fed to the detector half a second at a time (same
verdicts, half the cost) and nothing is lost in transport.

Reading: the blocks and statuses are cut out of their chunks through the message indexes
(:func:`gear_vibration_sim.bag.indexed.recorded_messages`) and decoded straight from their CDR
bytes (:func:`gear_vibration_sim.messages.block_cdr.decode_block`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import Baseline, OperatingPoint
from gear_monitor.detection.detector import DetectorConfig, DetectorEvent, Event, WindowResult
from gear_monitor.detection.pipeline import MonitorUpdate, StreamMonitor
from gear_monitor.detection.stream_events import StreamEvent
from gear_monitor.errors import MonitorError
from gear_monitor.messages.status import reported_operating_point
from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.diagnostics import diagnostic_name
from gear_vibration_sim.messages.topics import BLOCK_TOPIC, DIAGNOSTICS_TOPIC, SENSOR_TOPIC, stream_topic
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ
from gear_vibration_sim.units import NS_PER_S

#: Samples fed to the detector per call: half a second of the default stream.
BATCH_SAMPLES = round(0.5 * DEFAULT_SAMPLE_RATE_HZ)
_BLOCK_TYPE = "sensor_msgs/msg/PointCloud2"
class RecordingError(MonitorError):
    """A recording cannot be analysed: no block topic, no operating point, too short..."""


def find_block_topic(reader: BagReader, topic: str | None = None, channel: str | None = None) -> str:
    """The block topic of a recording: ``topic`` if given, else its only stream of ``channel``.

    With ``channel`` a sensor channel, the only ``.../vibration/sensors`` (a quarter of the bytes
    to read), else the only ``.../vibration/block``; with ``channel`` another channel, the only
    ``.../vibration/block``; without ``channel`` (a detector that may read any channel), the only
    ``.../vibration/block``, else the only ``.../vibration/sensors``.

    Raises
    ------
    RecordingError
        If there is no such topic, several (without ``topic``), or it is not a PointCloud2.
    """
    topics = reader.topics
    if channel is None:
        streams: tuple[str, ...] = (BLOCK_TOPIC, SENSOR_TOPIC)
    else:
        streams = (SENSOR_TOPIC, BLOCK_TOPIC) if stream_topic(channel) == SENSOR_TOPIC else (BLOCK_TOPIC,)

    def streams_of(suffix: str) -> list[str]:
        return sorted(name for name in topics if name.rstrip("/").endswith(suffix))

    if topic is None:
        candidates = next((found for found in map(streams_of, streams) if found), [])
        if not candidates:
            raise RecordingError(f"{reader.path} has no {' or '.join(streams)} topic (topics: "
                                 f"{', '.join(sorted(topics)) or 'none'})")
        if len(candidates) > 1:
            raise RecordingError(f"{reader.path} has several block topics; choose one with "
                                 f"--topic: {', '.join(candidates)}")
        topic = candidates[0]
    if topic not in topics:
        blocks = sorted(name for suffix in (BLOCK_TOPIC, SENSOR_TOPIC) for name in streams_of(suffix))
        raise RecordingError(f"{reader.path} has no topic {topic}; its block topics (--topic): "
                             f"{', '.join(blocks) or 'none'}")
    if topics[topic].type_name != _BLOCK_TYPE:
        raise RecordingError(f"{topic} in {reader.path} is {topics[topic].type_name}, not "
                             f"{_BLOCK_TYPE}")
    if topics[topic].message_count == 0:
        raise RecordingError(f"{topic} in {reader.path} holds no messages")
    return topic


#: Decimals of the times in :meth:`Analysis.as_dict`: 1 us, finer than a sample period at
#: every allowed sample rate, coarse enough to drop the float noise of epoch-sized stamps.
TIME_DECIMALS = 6


@dataclass(frozen=True)
class Analysis:
    """The verdicts of the crack detector over one recording.

    Attributes
    ----------
    recording : str
        The file.
    topic : str
        Block topic analysed.
    gearbox : str
        Gearbox (blocks' ``frame_id``) whose simulator status gave the operating point.
    start_stamp_ns : int
        ROS time of the simulator's sample 0: the first block's stamp minus its ``time_s`` (its
        stamp if the blocks have no ``time_s``), so that a recording that starts late, or
        misses the first blocks, keeps the simulator's time; the ``time_s`` of :meth:`as_dict`
        count from it, as the lines of ``gear-monitor demo`` do.
    config : DetectorConfig
        Detector parameters.
    baseline : Baseline or None
        Baseline the windows were judged against (``None`` if none was given or learned).
    baseline_source : str
        Where it came from (a file, or ``"learned from the recording"``).
    windows : list of WindowResult
        Every window's verdict, in time order (times are ROS time in s).
    events : list
        Stream events, detector events and alarm transitions, in time order.
    blocks, samples : int
        Blocks and samples read.
    wall_s : float
        Time the analysis took.
    bad_samples : int
        Samples that were bad data (non-finite or out of range, see
        :attr:`CrackDetector.bad_samples`), dropped and not judged.
    ends_blind : bool
        Whether bad data came after the last judged window: the final level is then
        ``bad_data``, not the last window's.
    learning_progress : tuple of int
        Baseline revolutions collected and needed at the end (equal once a baseline is in use).
    """

    recording: str
    topic: str
    gearbox: str
    start_stamp_ns: int
    config: DetectorConfig
    baseline: Baseline | None
    baseline_source: str
    windows: list[WindowResult]
    events: list[Event]
    blocks: int
    samples: int
    wall_s: float
    bad_samples: int = 0
    ends_blind: bool = False
    learning_progress: tuple[int, int] = (0, 0)

    @property
    def transitions(self) -> list[AlarmTransition]:
        """Alarm level changes, in time order."""
        return [event for event in self.events if isinstance(event, AlarmTransition)]

    def relative_s(self, time_s: float) -> float:
        """A ROS time in s as seconds since the simulator's first sample (``start_stamp_ns``)."""
        return time_s - self.start_stamp_ns / NS_PER_S

    def as_dict(self) -> dict[str, Any]:
        """Everything as JSON-ready data; times in s since the simulator's first sample, rounded to
        :data:`TIME_DECIMALS` decimals, NaN as null."""
        def relative(time_s: float) -> float:
            # ROS times are ~1e9 s: the float difference carries ~1e-7 s of rounding noise.
            return round(self.relative_s(time_s), TIME_DECIMALS)
        alarms = [t for t in self.transitions if t.level.is_alarm]
        levels = [w.level for w in self.windows]
        order = (AlarmLevel.NOT_APPLICABLE, AlarmLevel.OK, AlarmLevel.WARN, AlarmLevel.ERROR)
        return _finite({
            "recording": self.recording, "topic": self.topic, "gearbox": self.gearbox,
            "start_stamp_ns": self.start_stamp_ns, "blocks": self.blocks,
            "samples": self.samples, "wall_s": round(self.wall_s, 3),
            "config": dataclasses.asdict(self.config),
            "baseline": None if self.baseline is None else {
                "source": self.baseline_source, "channel": self.baseline.channel,
                "speed_rpm": self.baseline.operating_point.speed_rpm,
                "torque_Nm": self.baseline.operating_point.torque_Nm,
                "revolution_count": self.baseline.revolution_count,
                "window_revolutions": self.baseline.window_revolutions,
                "hop_revolutions": self.baseline.hop_revolutions},
            "summary": {
                "windows": len(self.windows),
                "highest_level": max(levels, key=order.index).value if levels else None,
                "final_level": ("bad_data" if self.ends_blind else
                                levels[-1].value if levels else None),
                "bad_samples": self.bad_samples,
                "first_alarm_time_s": relative(alarms[0].time_s) if alarms else None,
                "learning_progress": list(self.learning_progress),
                "transitions": len(self.transitions)},
            "windows": [{
                "start_time_s": relative(w.start_time_s), "end_time_s": relative(w.end_time_s),
                "speed_rpm": w.speed_rpm, "level": w.level.value, "severity": w.severity,
                "score": w.score, "fired": list(w.fired), "indicators": w.indicators.as_dict(),
                "z_scores": w.z_scores.as_dict()}
                for w in self.windows],
            "transitions": [{
                "time_s": relative(t.time_s), "previous": t.previous.value, "level": t.level.value,
                "severity": t.severity, "fired": list(t.fired), "reason": t.reason}
                for t in self.transitions],
            "events": [{"kind": e.kind.value, "time_s": relative(e.time_s), "message": e.message}
                       for e in self.events if isinstance(e, (StreamEvent, DetectorEvent))],
        })

    def plot(self, ax=None):
        """Draw ``|z|`` of every indicator over time, alarm levels shaded, thresholds dashed.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Draw into these (default: a new figure).

        Returns
        -------
        Axes
        """
        import matplotlib.pyplot as plt  # optional dependency, only for plotting
        import numpy as np

        if ax is None:
            _, ax = plt.subplots(figsize=(11, 5))
        ends = np.array([self.relative_s(w.end_time_s) for w in self.windows])
        if len(ends):
            z = np.abs(np.array([w.z_scores.as_array() for w in self.windows]))
            for column, name in enumerate(self.windows[0].z_scores.as_dict()):
                ax.plot(ends, np.maximum(z[:, column], 1e-2), lw=1, label=name)
            shades = {AlarmLevel.WARN: ("orange", "WARN"), AlarmLevel.ERROR: ("red", "ERROR"),
                      AlarmLevel.NOT_APPLICABLE: ("grey", "baseline not applicable")}
            labelled = set()
            hop_s = float(np.median(np.diff(ends))) if len(ends) > 1 else 0.0
            for window, end in zip(self.windows, ends):
                if window.level in shades:
                    colour, label = shades[window.level]
                    ax.axvspan(end - hop_s, end, color=colour, alpha=0.2, lw=0,
                               label=None if label in labelled else label)
                    labelled.add(label)
        alarm = self.config.alarm
        for threshold, label in ((alarm.k_warn, "k_warn"), (alarm.k_error, "k_error"),
                                 (alarm.k_immediate, "k_immediate")):
            ax.axhline(threshold, color="k", ls="--", lw=0.8)
            ax.annotate(label, (0.0, threshold), xycoords=("axes fraction", "data"),
                        fontsize="x-small", va="bottom")
        ax.set_yscale("log")
        ax.set_xlabel(f"time since the simulator's first sample, s ({self.topic})")
        ax.set_ylabel(f"|z-score| of the indicators ({self.config.channel})")
        ax.set_title(f"{Path(self.recording).name}: {len(self.windows)} windows, "
                     f"{len(self.transitions)} alarm transitions", fontsize="medium")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="x-small", ncol=3, loc="upper left")
        return ax


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float (NaN score, infinite threshold) as None, for JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value


def _decoded(path: str | os.PathLike, topic: str, number: int, decode: Callable, *args: Any
             ) -> Any:
    """``decode(*args)``, or a :class:`RecordingError` naming the file, topic and message."""
    try:
        return decode(*args)
    except GearSimError as error:
        raise RecordingError(f"{path}: message {number} on {topic}: {error}") from None
    except Exception as error:  # noqa: BLE001 - rclpy's deserializer raises RMWError, TypeError...
        raise RecordingError(f"{path}: message {number} on {topic} is not valid CDR "
                             f"({type(error).__name__}: {error})") from None


def analyze_recording(path: str | os.PathLike, config: DetectorConfig | None = None, *,
                      baseline: Baseline | None = None, baseline_source: str = "",
                      operating_point: OperatingPoint | None = None, topic: str | None = None,
                      gearbox: str | None = None, recover: bool = False,
                      until_learned: bool = False) -> Analysis:
    """Run the crack detector over a recording.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.
    config : DetectorConfig, optional
        Detector parameters (default :class:`DetectorConfig`).
    baseline : Baseline, optional
        Judge against this baseline; without one, it is learned from the start of the recording.
    baseline_source : str
        Description of ``baseline`` for the report.
    operating_point : OperatingPoint, optional
        Operating point of the whole recording; default: the simulator's recorded statuses.
    topic : str, optional
        Block topic (default: the recording's only stream of the monitored channel,
        :func:`find_block_topic`).
    gearbox : str, optional
        Gearbox whose status gives the operating point (default: the blocks' ``frame_id``).
    recover : bool
        Read a recording whose recorder was killed (see :class:`BagReader`).
    until_learned : bool
        Stop as soon as a baseline has been learned (see :func:`learn_baseline`).

    Raises
    ------
    RecordingError
        No (single) block topic, no operating point, no blocks.
    BagError
        The file is missing, not a ROS 2 MCAP, truncated or damaged.
    BaselineMismatchError
        ``baseline`` was learned with another channel, resolution or window.
    BlockFormatError
        A block is not a sample table or lacks the channel.
    """
    started = time.perf_counter()
    config = DetectorConfig() if config is None else config
    with BagReader(path, recover=recover) as reader:
        topic = find_block_topic(reader, topic, config.channel)
        statuses_recorded = DIAGNOSTICS_TOPIC in reader.topics
    if operating_point is None and not statuses_recorded:
        raise RecordingError(f"{path} has no {DIAGNOSTICS_TOPIC} topic to take the operating "
                             f"point from: give the speed and torque")
    wanted = [topic] if operating_point is not None else [topic, DIAGNOSTICS_TOPIC]
    monitor: StreamMonitor | None = None
    early_statuses: list[DiagnosticArray] = []
    windows: list[WindowResult] = []
    events: list[Event] = []
    blocks = samples = 0
    start_stamp_ns = 0

    def collect(update: MonitorUpdate) -> None:
        windows.extend(update.results)
        events.extend(update.events)

    def report(status: DiagnosticArray) -> None:
        reported = reported_operating_point(status, gearbox)
        if reported is not None:
            collect(monitor.on_reported_operating_point(reported))

    counts = dict.fromkeys(wanted, 0)
    for name, payload in recorded_messages(path, wanted, recover=recover):
        counts[name] += 1
        if name == DIAGNOSTICS_TOPIC:
            status = _decoded(path, name, counts[name], deserialize_message, payload,
                              DiagnosticArray)
            if monitor is None:
                early_statuses.append(status)
            else:
                report(status)
            continue
        block = _decoded(path, name, counts[name], decode_block, payload)
        if monitor is None:
            gearbox = gearbox or block.frame_id
            monitor = StreamMonitor(config, baseline,
                                    operating_point=operating_point, batch_samples=BATCH_SAMPLES)
            # The stream's own origin, sample 0 (a recorder started late, or one that missed the
            # first blocks, does not shift the times), as the demo's lines count.
            start_stamp_ns = block.stamp_ns - (
                round(float(block.column("time_s")[0]) * NS_PER_S)
                if "time_s" in block.channel_names else 0)
            for status in early_statuses:
                report(status)
        collect(monitor.on_block(block))
        blocks += 1
        samples += block.n_samples
        if until_learned and monitor.detector.baseline is not None:
            break
    if monitor is None:
        raise RecordingError(f"{topic} in {path} holds no blocks")
    collect(monitor.finish())
    if monitor.operating_point is None and not windows:
        raise RecordingError(
            f"{path}: no operating point for gearbox {gearbox!r}: {DIAGNOSTICS_TOPIC} holds no "
            f"status {diagnostic_name(gearbox)!r} with speed_rpm and torque_Nm; give the speed "
            f"and torque (or the gearbox)")
    detector = monitor.detector
    learned = baseline is None and detector.baseline is not None
    return Analysis(
        recording=os.fspath(path), topic=topic, gearbox=gearbox, start_stamp_ns=start_stamp_ns,
        config=config, baseline=detector.baseline,
        baseline_source="learned from the recording" if learned else baseline_source,
        windows=windows, events=events, blocks=blocks, samples=samples,
        wall_s=time.perf_counter() - started, bad_samples=detector.bad_samples_total,
        ends_blind=detector.bad_samples > 0,
        learning_progress=detector.learning_progress)


def learn_baseline(path: str | os.PathLike, config: DetectorConfig | None = None, *,
                   operating_point: OperatingPoint | None = None, topic: str | None = None,
                   gearbox: str | None = None, recover: bool = False) -> Baseline:
    """Learn a baseline from the start of a healthy recording, as the node would.

    The first ``settle_revolutions`` revolutions are skipped and the next
    ``baseline_revolutions`` averaged (learning starts again if the operating point changes).
    Parameters as for :func:`analyze_recording`.

    Raises
    ------
    RecordingError
        If the recording ends before the baseline is complete, or as :func:`analyze_recording`.
    """
    config = DetectorConfig() if config is None else config
    analysis = analyze_recording(path, config, operating_point=operating_point, topic=topic,
                                 gearbox=gearbox, recover=recover, until_learned=True)
    if analysis.baseline is None:
        raise RecordingError(
            f"{path} is too short for a baseline: {config.settle_revolutions} settling and "
            f"{config.baseline_revolutions} baseline revolutions are needed (after every "
            f"discontinuity or operating-point change), the recording holds "
            f"{analysis.samples} samples in {analysis.blocks} blocks")
    return analysis.baseline
