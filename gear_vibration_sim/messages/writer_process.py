"""An offline recording written by a child process while the engine simulates the next blocks.

A :class:`~.run_writer.McapRunWriter` in a thread of the simulating process gains nothing: its
encoding is Python work that holds the GIL, and each return of a compiled kernel then waits for
it. In a process of its own the writer runs on another core. It is started before the engine is
built, so that its imports (rclpy, the message types, the MCAP writer; not numba) overlap the
engine's; it creates nothing until :meth:`ProcessRunWriter.open`. Each block goes through a pipe with the
engine's operating point of that moment (:func:`~.diagnostics.operating_point`), so the file holds
the messages the :class:`McapRunWriter` writes when called block by block, in the same order.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import time
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

import numpy as np

from gear_vibration_sim.bag.format import CHUNK_COMPRESSION
from gear_vibration_sim.errors import GearSimError

from .diagnostics import operating_point

if TYPE_CHECKING:
    from gear_vibration_sim.numerics.engine import StreamingEngine
    from gear_vibration_sim.numerics.simulation_block import SimulationBlock

#: Bytes the pipe holds before the engine waits for the writer: a few blocks, so that the
#: writer's chunk flushes do not stall the engine (Linux's unprivileged maximum).
PIPE_BYTES = 1 << 20


class WriterProcessError(GearSimError):
    """The writer process ended before it finished the file."""


class ProcessRunWriter:
    """A :class:`~.run_writer.McapRunWriter` in a child process, fed the blocks through a pipe.

    An exception raised while writing is raised again in the caller's process, by the next
    :meth:`write_block` or by :meth:`close` (an ``OSError`` such as a full disk as an ``OSError``
    with its ``errno`` and text); the blocks sent after it are dropped.

    Attributes
    ----------
    write_s : float
        Wall time the child spent writing the blocks and finishing the file, s (known after
        :meth:`close`).
    send_s : float
        Wall time :meth:`write_block` took in the caller: copying a block into the pipe and
        waiting for room in it, s.
    """

    def __init__(self):
        # A fresh interpreter (forking one with numba's and the BLAS's threads is unsafe), run as
        # a module: multiprocessing's spawn would import the caller's __main__ again.
        blocks_in, blocks_out = os.pipe()
        results_in, results_out = os.pipe()
        try:
            import fcntl
            fcntl.fcntl(blocks_out, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        except (ImportError, AttributeError, OSError):
            pass                          # a smaller pipe only makes the engine wait more often
        self._process = subprocess.Popen(
            [sys.executable, "-m", __name__, str(blocks_in), str(results_out)],
            pass_fds=(blocks_in, results_out), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
        os.close(blocks_in)
        os.close(results_out)
        self._blocks = Connection(blocks_out, readable=False)
        self._results = Connection(results_in, writable=False)
        self._engine: StreamingEngine | None = None
        self._path = ""
        self._report: tuple[str, object] | None = None   # the child's one ("done"|"error", value)
        self._closed = False
        self.write_s = 0.0
        self.send_s = 0.0

    def open(self, path: str | os.PathLike, engine: StreamingEngine, *, frame_id: str = "gearbox",
             namespace: str = "/", start_stamp_ns: int = 0, overwrite: bool = False,
             compression: str = CHUNK_COMPRESSION) -> None:
        """Have the child create ``path``; the arguments are :class:`~.run_writer.McapRunWriter`'s."""
        self._engine = engine
        self._path = os.fspath(path)
        self._send(dict(path=self._path, sample_rate=engine.sample_rate, seed=engine.seed,
                        frame_id=frame_id, namespace=namespace, start_stamp_ns=start_stamp_ns,
                        overwrite=overwrite, compression=compression))

    def write_block(self, block: SimulationBlock) -> None:
        """Send the next block (blocks must be contiguous); raises what writing raised."""
        if self._report is None and self._results.poll():
            self._receive()
        start = time.perf_counter()
        columns = np.ascontiguousarray(block.columns, dtype=np.float64)
        self._send((block.start_index, block.sample_rate, columns.shape, operating_point(self._engine)))
        self._send(columns, raw=True)     # the samples as they are, without pickling them
        self.send_s += time.perf_counter() - start

    def close(self) -> None:
        """Let the child write what it was sent and finish the file (if :meth:`open` was called;
        otherwise it ends without creating anything), wait for it and raise what writing raised.
        A second call does nothing."""
        if self._closed:
            return
        self._closed = True
        if self._engine is None:          # nothing to write: no need to wait for its imports
            self._process.kill()
        try:
            self._blocks.send(None)
        except OSError:
            pass                          # it has ended; its report (or its absence) tells why
        self._blocks.close()
        try:
            if self._report is None:
                self._receive()
        finally:
            self._results.close()
            self._process.wait()

    def _send(self, item: object, raw: bool = False) -> None:
        try:
            if raw:
                self._blocks.send_bytes(item)
            else:
                self._blocks.send(item)
        except OSError:                   # the child has ended: say why it did
            self.close()
            raise self._lost() from None

    def _receive(self) -> None:
        """Take the child's one report and raise the error it carries (once)."""
        try:
            self._report = self._results.recv()
        except EOFError:
            self._report = ("lost", None)
            if self._engine is not None:
                raise self._lost() from None
            return
        kind, value = self._report
        if kind == "done":
            self.write_s = value
        else:
            raise value

    def _lost(self) -> WriterProcessError:
        self._process.wait()
        return WriterProcessError(f"{self._path}: the writer process ended (exit status "
                                  f"{self._process.returncode}) before it finished the file")

    def __enter__(self) -> ProcessRunWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def _serve(blocks: Connection, results: Connection) -> None:
    """The child: imports first, then writes what the pipe brings until ``None`` or its end."""
    # Ctrl-C reaches the whole process group: the parent decides, and close() ends the file.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from gear_vibration_sim.numerics.simulation_block import SimulationBlock

    from .run_writer import EngineInfo, McapRunWriter

    error: BaseException | None = None
    write_s = 0.0
    writer = None
    try:
        settings = blocks.recv()
        if settings is None:
            return
        start = time.perf_counter()
        writer = McapRunWriter(settings.pop("path"),
                               EngineInfo(settings.pop("sample_rate"), settings.pop("seed")),
                               **settings)
        write_s += time.perf_counter() - start
        while (item := blocks.recv()) is not None:
            if error is not None:
                blocks.recv_bytes()       # keep reading, so that the parent never waits
                continue
            start_index, sample_rate, shape, point = item
            columns = np.frombuffer(blocks.recv_bytes(), dtype=np.float64).reshape(shape)
            start = time.perf_counter()
            try:
                writer.write_block(SimulationBlock(start_index, sample_rate, columns,
                                                   np.empty((len(columns), 0))), point)
            except BaseException as caught:
                error = caught
                results.send(("error", _picklable(error)))
            write_s += time.perf_counter() - start
        start = time.perf_counter()
        writer.close()
        write_s += time.perf_counter() - start
        if error is None:
            results.send(("done", write_s))
    except EOFError:
        return                            # the parent has gone; it cleans up after itself
    except BaseException as caught:
        if error is None:
            results.send(("error", _picklable(caught)))


def _picklable(error: BaseException) -> BaseException:
    """``error`` if it survives pickling as itself, else a :class:`GearSimError` with its text
    (or an ``OSError`` with its errno and text)."""
    try:
        copy = pickle.loads(pickle.dumps(error))
        if type(copy) is type(error) and str(copy) == str(error):
            return error
    except Exception:
        pass
    if isinstance(error, OSError):
        return OSError(error.errno, error.strerror, error.filename)
    return GearSimError(f"{type(error).__name__}: {error}")


if __name__ == "__main__":
    _serve(Connection(int(sys.argv[1]), writable=False), Connection(int(sys.argv[2]), readable=False))
    # The file is closed and the parent told: the interpreter's teardown would only delay it.
    os._exit(0)
