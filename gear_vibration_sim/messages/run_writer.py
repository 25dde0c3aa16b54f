"""Offline recordings with exactly the messages the live ``sim`` node publishes.

Same topics, types, QoS metadata and stamps: the messages come from the same
:class:`~gear_vibration_sim.topics.MessageBuilder`, and every message is logged at its
``header.stamp`` (``log_time = publish_time = stamp``). A file written here and a ``ros2 bag
record`` of the node therefore differ only in ``log_time`` (the receive time there) and in what
only a live run has: the ``/diagnostics`` status here carries the operating point and the counts
but no ``lag_s``, ``overruns``, ``cpu_percent`` or ``seed``, and is stamped at every whole simulated second
after the start.

Ground truth: ``sim/truth`` holds the engine's state before the first block and whenever it has
changed since the previous block (a change made to the engine between two :meth:`McapRunWriter.write_block`
calls, before the next ``advance``, takes effect at that block's first sample), and the state in
force again at every whole simulated second (logged then, ``header.stamp`` still the change's).
"""

from __future__ import annotations

import os
from typing import Callable

from diagnostic_msgs.msg import DiagnosticStatus

from gear_vibration_sim.bag.format import CHUNK_COMPRESSION
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.limits import samples_per_block
from gear_vibration_sim.units import NS_PER_S
from gear_vibration_sim.validation import require_int

from .diagnostics import TruthTracker, diagnostics_message, operating_point
from .diagnostics_cdr import encode_diagnostic_array
from .topics import (
    DIAGNOSTICS_TOPIC,
    TRUTH_TOPIC,
    MessageBuilder,
    topic_layout,
)


def absolute_topic(namespace: str, name: str) -> str:
    """``name`` resolved in ``namespace`` as ROS does for a relative name (absolute names stay)."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


class McapRunWriter:
    """Write an engine's blocks to MCAP as the node would publish them, block by block.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file to create.
    engine : StreamingEngine
        The engine the blocks come from (sample rate, operating point).
    frame_id : str
        Gearbox name (``header.frame_id``, diagnostics ``hardware_id``).
    namespace : str
        Namespace the relative topics are recorded under, as ``-r __ns:=...`` does for the node.
    start_stamp_ns : int
        Stamp of sample 0, ns.
    overwrite : bool
        Replace an existing file.
    compression : str
        Chunk compression, ``""`` (none, the default), ``"lz4"`` or ``"zstd"``.

    Raises
    ------
    BagExistsError, BagNotFoundError
        From :class:`~gear_vibration_sim.mcap_io.BagWriter`.
    """

    def __init__(self, path: str | os.PathLike, engine: StreamingEngine, *, frame_id: str = "gearbox",
                 namespace: str = "/", start_stamp_ns: int = 0, overwrite: bool = False,
                 compression: str = CHUNK_COMPRESSION):
        self._engine = engine
        self._frame_id = frame_id
        self._namespace = namespace
        self._builder = MessageBuilder.for_engine(engine, frame_id, start_stamp_ns)
        self._bag = BagWriter(path, overwrite=overwrite, compression=compression)
        self._truth = TruthTracker(frame_id, engine.seed)
        self._truth_topic = absolute_topic(namespace, TRUTH_TOPIC)
        self._topics_added = False
        self._topic_names: dict[str, str] = {}
        self._blocks = 0
        self._samples = 0
        self._start_index: int | None = None
        self._next_status_s = 1

    def write_block(self, block: SimulationBlock) -> None:
        """Write the messages of the next block (blocks must be contiguous)."""
        if not self._topics_added:
            # The block QoS depth depends on the block length, known from the first block.
            for spec in topic_layout(self._engine.sample_rate, max(1, len(block))):
                self._topic_names[spec.name] = absolute_topic(self._namespace, spec.name)
                self._bag.add_topic(self._topic_names[spec.name], spec.msg_type, spec.qos)
            self._topics_added = True
            self._start_index = block.start_index
        stamp_ns = self._builder.sample_stamp_ns(block.start_index)
        truth = self._truth.observe(self._engine, block.start_index, stamp_ns)
        if truth is not None:
            self._bag.write(self._truth_topic, encode_diagnostic_array(truth), stamp_ns)
        # A topic's messages of the block as one batch.
        for topic, datas, stamps in self._builder.build_batches(block):
            self._bag.write_batch(self._topic_names[topic], datas, stamps)
        self._blocks += 1
        self._samples += len(block)
        self._write_due_status(block.start_index + len(block))

    def _write_due_status(self, samples_done: int) -> None:
        """One status per whole simulated second reached, as the node's 1 Hz timer would."""
        rate = self._engine.sample_rate
        while samples_done - self._start_index >= self._next_status_s * rate:
            stamp_ns = self._builder.sample_stamp_ns(self._start_index) + self._next_status_s * NS_PER_S
            values = {"blocks_published": self._blocks, "samples_published": self._samples,
                      **operating_point(self._engine)}
            status = diagnostics_message(stamp_ns, self._frame_id, DiagnosticStatus.OK,
                                         "offline simulation", values)
            self._bag.write(DIAGNOSTICS_TOPIC, encode_diagnostic_array(status), stamp_ns)
            self._bag.write(self._truth_topic, encode_diagnostic_array(self._truth.latest), stamp_ns)
            self._next_status_s += 1

    def close(self) -> None:
        """Finish the file (indexes, statistics, footer); a second call does nothing."""
        self._bag.close()

    def __enter__(self) -> McapRunWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def write_mcap(engine: StreamingEngine, n_samples: int, path: str | os.PathLike, *,
               block_samples: int | None = None, frame_id: str = "gearbox", namespace: str = "/",
               start_stamp_ns: int = 0, overwrite: bool = False,
               progress: Callable[[float], None] | None = None) -> None:
    """Advance ``engine`` by ``n_samples`` and record them as the live node publishes them.

    Parameters
    ----------
    engine : StreamingEngine
        Advanced in place from wherever it is (stamps count from its sample 0).
    n_samples : int
        Samples to simulate, >= 1.
    path : str or os.PathLike
        The ``.mcap`` file to create.
    block_samples : int or None
        Samples per block message (the node's ``block_duration_s * sample_rate_hz``; ``None``:
        its default, ``DEFAULT_BLOCK_DURATION_S`` of samples); the last block may be shorter.
    frame_id, namespace, start_stamp_ns, overwrite
        As for :class:`McapRunWriter`.
    progress : callable, optional
        Called with the fraction done after every block.
    """
    total = require_int("n_samples", n_samples, 1)
    if block_samples is None:
        block_samples = samples_per_block(engine.sample_rate)
    block_samples = require_int("block_samples", block_samples, 1)
    with McapRunWriter(path, engine, frame_id=frame_id, namespace=namespace,
                       start_stamp_ns=start_stamp_ns, overwrite=overwrite) as writer:
        done = 0
        while done < total:
            block = engine.advance(min(block_samples, total - done))
            writer.write_block(block)
            done += len(block)
            if progress is not None:
                progress(done / total)
