"""Scoring a detector node over ROS: each recording of a suite replayed into it, its alarm topic
judged by the recording's truth (``gear-monitor score DIR --ros-detector COMMAND``).

For every recording, in turn: the detector command is started in the recording's namespace
(``--ros-args -r __ns:=<ns>`` appended), a listener (:class:`~gear_monitor.nodes.alarm_listener.
AlarmListener`) subscribes to its alarm topic, and once the detector's publisher is matched the
recording's block topic is replayed into it (``gear-monitor replay --wait-for-subscribers 1``,
at ``--rate``). After the replay and a grace period the detector is stopped (SIGINT) and the
verdicts received are judged like those of an in-process detector
(:func:`gear_monitor.scoring.scorer.judge`). Everything runs in the caller's ROS domain.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

from gear_monitor.errors import MonitorError
from gear_monitor.messages.topics import ALARM_TOPIC
from gear_monitor.nodes.alarm_listener import AlarmListener
from gear_monitor.scoring.scorer import SuiteScore, judge, stream_span_s
from gear_monitor.scoring.truth import TruthError, read_truth
from gear_vibration_sim.messages.topics import BLOCK_TOPIC

from .processes import ProcessGroup, ProcessSpec

#: Seconds the detector gets to start (its alarm publisher matched) before a recording is played.
START_TIMEOUT_S = 60.0
#: Seconds between seeing the detector's publisher and starting the replay.
DISCOVERY_S = 1.0


class DetectorNodeError(MonitorError):
    """The detector command did not start, or died during a recording."""


def _namespace(block_topic: str) -> str:
    """``/gb1/vibration/block`` -> ``/gb1`` (``/`` for a block topic at the root)."""
    return block_topic[: -len(BLOCK_TOPIC)].rstrip("/") or "/"


def score_over_ros(directory: str | os.PathLike, command: str, *, rate: float = 1.0,
                   grace_s: float = 2.0, log=None) -> SuiteScore:
    """Replay every ``.mcap`` of ``directory`` into the detector node ``command`` and judge its
    verdicts (see the module docstring). ``log``: an open file for the children's output.

    Raises
    ------
    TruthError
        No recordings, or one without ground truth.
    DetectorNodeError
        The detector did not come up, or exited during a recording.
    """
    paths = sorted(Path(directory).glob("*.mcap"))
    if not paths:
        raise TruthError(f"{directory}: no .mcap recordings")
    argv = shlex.split(command)
    output = subprocess.DEVNULL if log is None else log
    rclpy.init(args=[])
    executor = SingleThreadedExecutor()

    def spin_for(seconds: float, until=lambda: False) -> None:
        """Take callbacks for ``seconds`` or until ``until()``; one thread, so nothing is left
        running when rclpy shuts down."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            executor.spin_once(timeout_sec=0.05)

    scores = []
    try:
        for path in paths:
            _, truth = read_truth(path)
            block_topic, start_s, end_s = stream_span_s(path)
            namespace = _namespace(block_topic)
            listener = AlarmListener(f"{namespace.rstrip('/')}/{ALARM_TOPIC}")
            executor.add_node(listener)
            # Detector and replay are stopped as a launch stops its nodes (SIGINT, then harder).
            detector_group = ProcessGroup([ProcessSpec("detector", (*argv, "--ros-args", "-r", f"__ns:={namespace}"))])
            replay_group = ProcessGroup([ProcessSpec("replay", (
                sys.executable, "-m", "gear_monitor.cli.replay", os.fspath(path), "--rate", repr(rate),
                "--topics", block_topic, "--wait-for-subscribers", "1"))])
            detector_group.start(dict(os.environ), output)
            detector = detector_group.processes[0]
            try:
                spin_for(START_TIMEOUT_S, lambda: listener.publishers > 0 or detector.poll() is not None)
                if detector.poll() is not None:
                    raise DetectorNodeError(f"--ros-detector {command!r} exited with {detector.returncode} "
                                            f"before publishing {ALARM_TOPIC}")
                if listener.publishers == 0:
                    raise DetectorNodeError(f"--ros-detector {command!r}: no publisher on "
                                            f"{namespace}/{ALARM_TOPIC} after {START_TIMEOUT_S:g} s")
                # Discovery is not symmetric: give the detector's publisher time to see the listener.
                spin_for(DISCOVERY_S)
                replay_group.start(dict(os.environ), output)
                replay = replay_group.processes[0]
                spin_for(float("inf"), lambda: replay.poll() is not None)
                if replay.returncode != 0:
                    raise MonitorError(f"replay of {path} failed with exit status {replay.returncode}")
                spin_for(grace_s)
                if detector.poll() is not None:
                    raise DetectorNodeError(f"--ros-detector {command!r} exited with {detector.returncode} "
                                            f"during {path.name}")
            finally:
                replay_group.stop()
                detector_group.stop()
                executor.remove_node(listener)
            scores.append(judge(os.fspath(path), truth, listener.take(), start_s, end_s))
            listener.destroy_node()
    finally:
        executor.shutdown()
        rclpy.try_shutdown()
    return SuiteScore(tuple(scores))
