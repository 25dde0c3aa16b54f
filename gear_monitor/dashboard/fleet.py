"""The dashboard's model of the fleet: what was received per gearbox, as plain Python (no ROS).

The node (:mod:`gear_monitor.nodes.dashboard_node`) turns each message into a call here; the web
server (:mod:`.server`) reads JSON-ready snapshots. Both run in their own threads, so every
public method takes the fleet's lock. Statuses arrive as ``(level, message, values)`` with the
KeyValues as the text the publisher wrote; numbers are parsed for the charts, and the page shows
the text as published.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_vibration_sim.numerics.sample_block import SampleBlock

from .reduction import DashboardConfig, GearboxView

#: ``DiagnosticStatus.level`` values.
LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
#: Simulator status keys shown on a tile (the simulator's true state).
SIM_KEYS = ("speed_rpm", "torque_Nm", "crack_depth_mm", "crack_angle_deg", "cracked_tooth",
            "sample_rate_hz", "lag_s", "cpu_percent")
#: Alarm-log entries kept per gearbox.
ALARM_LOG_LENGTH = 200


def _float(text: str | None) -> float | None:
    try:
        value = float(text)                     # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


@dataclass
class Gearbox:
    """Everything received about one gearbox (namespace ``namespace``)."""

    namespace: str
    name: str
    view: GearboxView
    block_times: deque = field(default_factory=lambda: deque(maxlen=200))
    last_data_s: float = -math.inf
    indicators: dict | None = None
    windows: int = 0
    history: deque = field(default_factory=deque)
    alarm: dict | None = None
    alarm_log: deque = field(default_factory=lambda: deque(maxlen=ALARM_LOG_LENGTH))
    sim_status: dict | None = None
    monitor_status: dict | None = None
    sample_rate: float | None = None


class Fleet:
    """Gearboxes by namespace, with what the page shows of each.

    Parameters
    ----------
    config : DashboardConfig
        Reduction settings of every gearbox view.
    stale_timeout_s : float
        A gearbox silent this long (no block, no window of its monitor, no status of its
        simulator), or whose monitor reports its blocks stale, is STALE.
    history_s : float
        Span of indicator z-scores kept for the chart, s of the monitor's window stamps.
    thresholds : (float, float)
        ``k_warn`` and ``k_error`` drawn on the z-score chart.
    clock : callable
        Monotonic time in s (a test can drive it).
    """

    def __init__(self, config: DashboardConfig, *, stale_timeout_s: float = 3.0,
                 history_s: float = 300.0, thresholds: tuple[float, float] = (5.0, 10.0),
                 baseline_average: np.ndarray | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.stale_timeout_s = stale_timeout_s
        self.history_s = history_s
        self.thresholds = thresholds
        self._baseline_average = baseline_average
        self._clock = clock
        self._lock = threading.Lock()
        self._gearboxes: dict[str, Gearbox] = {}
        self._viewed: set[str] = set()
        self.bad_blocks = 0
        #: Called (outside the lock) with each alarm entry as it is received.
        self.alarm_listeners: list[Callable[[dict], None]] = []

    # -- input (the node's thread) ------------------------------------------------------------
    def add(self, namespace: str, name: str) -> bool:
        """Add a gearbox found on the graph; False if it was known."""
        with self._lock:
            if namespace in self._gearboxes:
                return False
            self._gearboxes[namespace] = Gearbox(
                namespace, name, GearboxView(self.config, self._baseline_average))
            return True

    def on_block(self, namespace: str, block: SampleBlock) -> None:
        """A decoded block of ``namespace``'s ``vibration/block`` (raises BlockFormatError)."""
        with self._lock:
            gearbox = self._gearboxes[namespace]
            gearbox.view.push(block)
            now = self._clock()
            gearbox.last_data_s = now
            gearbox.block_times.append((now, block.n_samples))
            if block.frame_id:
                gearbox.name = block.frame_id

    def on_indicators(self, namespace: str, stamp_ns: int, level: int, message: str,
                      values: Mapping[str, str]) -> None:
        """One window's status from ``namespace``'s ``monitor/indicators``."""
        z = {name: _float(values.get(f"{name}_z")) for name in INDICATOR_NAMES}
        entry = {"t": stamp_ns / 1e9, "z": [z[name] for name in INDICATOR_NAMES],
                 "score": _float(values.get("score"))}
        with self._lock:
            gearbox = self._gearboxes[namespace]
            gearbox.last_data_s = self._clock()
            gearbox.windows += 1
            gearbox.indicators = {"stamp_s": stamp_ns / 1e9, "level": level,
                                  "message": message, "values": dict(values),
                                  "seq": gearbox.windows}
            history = gearbox.history
            history.append({**entry, "seq": gearbox.windows})
            while history and history[0]["t"] < entry["t"] - self.history_s:
                history.popleft()
            if history and history[-1]["t"] < history[0]["t"]:   # time went back: a new run
                while len(history) > 1:
                    history.popleft()

    def on_alarm(self, namespace: str, stamp_ns: int, level: int, message: str,
                 values: Mapping[str, str], received_wall_s: float) -> None:
        """The latched alarm state from ``namespace``'s ``monitor/alarm``."""
        entry = {"gearbox": None, "namespace": namespace, "stamp_s": stamp_ns / 1e9,
                 "level": level, "message": message, "state": values.get("state", ""),
                 "previous_state": values.get("previous_state", ""),
                 "severity": values.get("severity", ""), "fired": values.get("fired", ""),
                 "transition_time_s": values.get("transition_time_s", ""),
                 "received_wall_s": received_wall_s}
        with self._lock:
            gearbox = self._gearboxes[namespace]
            entry["gearbox"] = gearbox.name
            gearbox.alarm = entry
            gearbox.alarm_log.append(entry)
        for listener in self.alarm_listeners:
            listener(entry)

    def on_status(self, hardware_id: str, name: str, level: int, message: str,
                  values: Mapping[str, str]) -> None:
        """A status from ``/diagnostics``: the simulator's or the monitor's of a known gearbox."""
        with self._lock:
            gearbox = next((g for g in self._gearboxes.values() if g.name == hardware_id), None)
            if gearbox is None:
                return
            now = self._clock()
            status = {"level": level, "message": message, "values": dict(values), "at": now}
            if name == f"gear_vibration_sim: {hardware_id}":
                previous = gearbox.sim_status
                samples = _float(values.get("samples_published"))
                if previous is not None and samples is not None:
                    before = _float(previous["values"].get("samples_published"))
                    if before is not None and samples >= before and now > previous["at"]:
                        gearbox.sample_rate = (samples - before) / (now - previous["at"])
                gearbox.sim_status = status
                gearbox.last_data_s = max(gearbox.last_data_s, now)
            elif name == f"gear_monitor: {hardware_id}":
                gearbox.monitor_status = status

    # -- output (the web server's thread) -----------------------------------------------------
    def set_viewed(self, names: set[str]) -> None:
        """The gearboxes some page shows now (the server's thread)."""
        with self._lock:
            self._viewed = set(names)

    def namespaces_needing_blocks(self) -> set[str]:
        """Namespaces whose blocks the node subscribes to: those a page shows, and those whose
        baseline average is still being learned (so that it is learned from the stream's start,
        before a crack, whenever a page opens)."""
        with self._lock:
            return {g.namespace for g in self._gearboxes.values()
                    if g.name in self._viewed or not g.view.baseline_learned}

    def restart_stream(self, namespace: str) -> None:
        """The node (re)subscribes to the blocks of ``namespace``: start its waveform afresh."""
        with self._lock:
            gearbox = self._gearboxes[namespace]
            gearbox.view.restart()
            gearbox.block_times.clear()

    def names(self) -> list[str]:
        with self._lock:
            return [g.name for g in self._gearboxes.values()]

    def fleet(self) -> dict:
        """One tile per gearbox."""
        with self._lock:
            now = self._clock()
            return {"type": "fleet", "thresholds": list(self.thresholds),
                    "gearboxes": [self._tile(g, now) for g in
                                  sorted(self._gearboxes.values(), key=lambda g: g.name)]}

    def _tile(self, gearbox: Gearbox, now: float) -> dict:
        silent_s = now - gearbox.last_data_s
        monitor_state = (gearbox.monitor_status["values"].get("state")
                         if gearbox.monitor_status else None)
        stale = silent_s > self.stale_timeout_s or monitor_state == "stale"
        recent = list(itertools.takewhile(lambda entry: entry[0] >= now - 2.0,
                                          reversed(gearbox.block_times)))[::-1]
        # Samples per second from the blocks while they are received, else from the
        # simulator's 1 Hz count of published samples.
        rate = (sum(n for _, n in recent[1:]) / (recent[-1][0] - recent[0][0])
                if len(recent) > 2 and recent[-1][0] > recent[0][0] else gearbox.sample_rate)
        if stale:
            rate = 0.0
        alarm = gearbox.alarm
        indicators = gearbox.indicators
        values = indicators["values"] if indicators else {}
        sim = gearbox.sim_status["values"] if gearbox.sim_status else {}
        collected, needed = gearbox.view.baseline_progress
        return {
            "name": gearbox.name, "namespace": gearbox.namespace,
            "state": "stale" if stale else (alarm["state"] if alarm else "waiting"),
            "alarm_state": alarm["state"] if alarm else None,
            "alarm_level": alarm["level"] if alarm else None,
            "stale": stale, "silent_s": None if math.isinf(silent_s) else round(silent_s, 3),
            "severity": values.get("severity"), "score": values.get("score"),
            "fired": values.get("fired"), "window_stamp_s": indicators["stamp_s"] if indicators else None,
            "windows": gearbox.windows,
            "sim": {key: sim[key] for key in SIM_KEYS if key in sim},
            "monitor_state": monitor_state,
            "learning_progress": (gearbox.monitor_status["values"].get("learning_progress")
                                  if gearbox.monitor_status else None),
            "data_rate_hz": None if rate is None else round(rate, 1),
            "blocks": gearbox.view.blocks,
            "view_baseline": [collected, needed],
        }

    def detail(self, name: str, after_seq: int) -> dict | None:
        """The gearbox view of ``name``, with the z-score windows after ``after_seq``."""
        with self._lock:
            gearbox = next((g for g in self._gearboxes.values() if g.name == name), None)
            if gearbox is None:
                return None
            indicators = gearbox.indicators
            return {"type": "detail", "gearbox": name, **gearbox.view.snapshot(),
                    "indicators": None if indicators is None else {
                        key: indicators[key] for key in ("stamp_s", "level", "message", "values")},
                    "indicator_names": list(INDICATOR_NAMES),
                    "history": [h for h in gearbox.history if h["seq"] > after_seq],
                    "seq": gearbox.windows,
                    "alarm_log": list(gearbox.alarm_log)[-50:]}
