"""Helpers for tests that run real ROS 2 processes and talk DDS between them.

* One ROS domain per test session (per pytest-xdist worker), ``100 + pid % 100`` unless
  ``GEAR_TEST_DOMAIN_ID`` is set, with discovery limited to this machine, so sessions of other
  people on other domains never see our nodes.
* :class:`RosProcess` starts a program (``sys.executable -m module`` or a path) with that
  environment, its output in files, and stops it with a signal.
* :class:`TopicRecorder` subscribes in a *separate process* (this file run as a script) and
  appends every message it receives, serialized, with its receive time, to a file that the test
  reads while the recorder runs.
* :class:`ParameterClient` sets parameters of a remote node through its parameter services, from
  the test process, on its own rclpy context (no signal handlers).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

DOMAIN_ID_VARIABLE = "GEAR_TEST_DOMAIN_ID"
#: Record header: topic number, receive time (ns, system clock), payload length.
_RECORD = struct.Struct("<HqI")
_READY_LINE = "recorder ready"


def session_domain_id() -> int:
    """ROS domain of this test session (constant for the process): ``GEAR_TEST_DOMAIN_ID``, or
    ``100 + pid % 100``; pytest-xdist's worker N adds N to the first run's number, so that each
    worker has its own domain (a test counting ``/diagnostics`` sees only its own nodes)."""
    configured = os.environ.get(DOMAIN_ID_VARIABLE)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")          # "gw0", "gw1", ... under xdist
    if configured:
        base = int(configured)
    elif worker:
        base = 100 + int(os.environ["PYTEST_XDIST_TESTRUNUID"], 16) % 100   # shared by the workers
    else:
        base = 100 + os.getpid() % 100
    return base + (int(worker[2:]) if worker else 0)


def ros_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with the session's domain, local-only
    discovery and unbuffered Python output."""
    env = dict(os.environ if base is None else base)
    env.update({"ROS_DOMAIN_ID": str(session_domain_id()), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_STATIC_PEERS", None)
    return env


class RosProcess:
    """A child process whose stdout and stderr go to files.

    Parameters
    ----------
    command : sequence of str
        The program and its arguments.
    env : mapping, optional
        Environment (default :func:`ros_environment`).
    """

    def __init__(self, command: Sequence[str], env: Mapping[str, str] | None = None):
        self.command = list(command)
        self._output_dir = tempfile.TemporaryDirectory(prefix="ros_process_")
        directory = Path(self._output_dir.name)
        self._stdout_path, self._stderr_path = directory / "stdout", directory / "stderr"
        with open(self._stdout_path, "wb") as stdout, open(self._stderr_path, "wb") as stderr:
            self.process = subprocess.Popen(self.command, env=dict(env or ros_environment()),
                                            stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr)

    @classmethod
    def python_module(cls, module: str, args: Sequence[str] = (),
                      env: Mapping[str, str] | None = None) -> RosProcess:
        """``sys.executable -m module args...``."""
        return cls([sys.executable, "-m", module, *args], env)

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def stdout(self) -> str:
        return self._stdout_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        return self._stderr_path.read_text(errors="replace")

    def running(self) -> bool:
        return self.process.poll() is None

    def wait_for_output(self, text: str, timeout_s: float, *, stream: str = "stderr") -> None:
        """Wait until ``text`` appears in stdout or stderr (ROS logging goes to stderr)."""
        deadline = time.monotonic() + timeout_s
        while text not in getattr(self, stream):
            if not self.running():
                raise AssertionError(f"{self.command} exited with {self.process.returncode} before "
                                     f"printing {text!r}; stderr:\n{self.stderr}")
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.command} did not print {text!r} in {timeout_s} s; "
                                     f"stderr:\n{self.stderr}")
            time.sleep(0.05)

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Send ``sig`` and wait; kill after ``timeout_s``. Returns the exit code."""
        if self.running():
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode

    def close(self) -> None:
        """Stop (SIGINT, then kill) and remove the output files."""
        self.stop()
        self._output_dir.cleanup()

    def __enter__(self) -> RosProcess:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


@dataclass(frozen=True)
class ReceivedMessage:
    """A message the recorder received: topic, system time at receipt (ns) and the message."""

    topic: str
    receive_ns: int
    msg: Any


def _message_class(type_name: str) -> type:
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class TopicRecorder:
    """Record topics in a separate process, to a file the test reads.

    Parameters
    ----------
    topics : mapping of str to str
        Absolute topic name -> ``pkg/msg/Type``.
    qos : {"reliable", "latched", "sensor_data"}
        Reliable keep-last 1000; the same, transient local (it gets a latched topic's last
        message however late it matches the publisher, but matches only transient-local
        publishers); or rclpy's ``qos_profile_sensor_data`` (best effort, depth 5).
    env : mapping, optional
        Environment of the recorder process (default :func:`ros_environment`).
    """

    def __init__(self, topics: Mapping[str, str], *, qos: str = "reliable",
                 env: Mapping[str, str] | None = None):
        self.topics = dict(topics)
        self._names = list(self.topics)
        self._classes = {name: _message_class(type_name) for name, type_name in self.topics.items()}
        self._file = tempfile.NamedTemporaryFile(prefix="recording_", suffix=".bin", delete=False)
        self._file.close()
        self.path = Path(self._file.name)
        self._records: list[tuple[int, int, bytes]] = []
        self._offset = 0
        self._decoded: dict[str, list[ReceivedMessage]] = {name: [] for name in self._names}
        args = ["record", str(self.path), qos] + [f"{n}={t}" for n, t in self.topics.items()]
        self.process = RosProcess([sys.executable, str(Path(__file__).resolve()), *args], env)
        self.process.wait_for_output(_READY_LINE, 20.0, stream="stdout")

    def _read_new(self) -> None:
        from rclpy.serialization import deserialize_message
        data = self.path.read_bytes()[self._offset:]
        position = 0
        while position + _RECORD.size <= len(data):
            topic_number, receive_ns, length = _RECORD.unpack_from(data, position)
            end = position + _RECORD.size + length
            if end > len(data):
                break               # the recorder is still writing this record
            name = self._names[topic_number]
            msg = deserialize_message(data[position + _RECORD.size:end], self._classes[name])
            self._decoded[name].append(ReceivedMessage(name, receive_ns, msg))
            position = end
        self._offset += position

    def messages(self, topic: str) -> list[ReceivedMessage]:
        """Everything received on ``topic`` so far, in order of receipt."""
        self._read_new()
        return list(self._decoded[topic])

    def wait_until(self, topic: str, condition: Callable[[list[ReceivedMessage]], bool],
                   timeout_s: float) -> list[ReceivedMessage]:
        """Poll until ``condition(messages(topic))`` holds; returns those messages."""
        deadline = time.monotonic() + timeout_s
        while True:
            received = self.messages(topic)
            if condition(received):
                return received
            if not self.process.running():
                raise AssertionError(f"recorder exited: {self.process.stderr}")
            if time.monotonic() > deadline:
                raise AssertionError(f"{topic}: condition not met within {timeout_s} s "
                                     f"({len(received)} messages received)")
            time.sleep(0.05)

    def wait_for(self, topic: str, count: int, timeout_s: float) -> list[ReceivedMessage]:
        """Wait until ``count`` messages of ``topic`` have been received."""
        return self.wait_until(topic, lambda received: len(received) >= count, timeout_s)

    def close(self) -> None:
        """Stop the recorder and delete its file (messages read so far stay available)."""
        self._read_new()
        self.process.close()
        self.path.unlink(missing_ok=True)

    def __enter__(self) -> TopicRecorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class ParameterClient:
    """Set and get a remote node's parameters over its services (real DDS), in this process; it
    can also publish ``/clock``.

    Parameters
    ----------
    node_name : str
        Fully qualified name of the remote node, e.g. ``/gearbox1/sim``.
    """

    def __init__(self, node_name: str):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.signals import SignalHandlerOptions

        self._context = Context()
        rclpy.init(context=self._context, domain_id=session_domain_id(),
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node(f"test_parameter_client_{os.getpid()}", context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._client = AsyncParameterClient(self._node, node_name)
        self._clock_publisher = None
        if not self._client.wait_for_services(timeout_sec=20.0):
            self.close()
            raise AssertionError(f"parameter services of {node_name} not found")

    def _wait(self, future: Any, timeout_s: float) -> Any:
        self._executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise AssertionError("parameter service did not answer in time")
        return future.result()

    def set(self, values: Mapping[str, Any], *, atomically: bool = False,
            timeout_s: float = 10.0) -> list[Any]:
        """Set parameters (one request); returns one SetParametersResult per parameter, or a
        single one in a list when ``atomically``."""
        from rclpy.parameter import Parameter
        parameters = [Parameter(name, value=value) for name, value in values.items()]
        if atomically:
            return [self._wait(self._client.set_parameters_atomically(parameters), timeout_s).result]
        return list(self._wait(self._client.set_parameters(parameters), timeout_s).results)

    def get(self, names: Sequence[str], timeout_s: float = 10.0) -> dict[str, Any]:
        """Current values of ``names``."""
        from rclpy.parameter import parameter_value_to_python
        response = self._wait(self._client.get_parameters(list(names)), timeout_s)
        return {name: parameter_value_to_python(value) for name, value in zip(names, response.values)}

    def topic_names(self) -> set[str]:
        """Topics this machine's graph (our domain) knows, as seen from the client's node."""
        return {name for name, _ in self._node.get_topic_names_and_types()}

    def publisher_qos(self, topic: str) -> list[Any]:
        """QoS profiles of the publishers of ``topic`` as the graph reports them."""
        return [info.qos_profile for info in self._node.get_publishers_info_by_topic(topic)]

    def publish_clock(self, stamp_ns: int) -> None:
        """Publish ``/clock`` (for nodes running with ``use_sim_time``)."""
        from rosgraph_msgs.msg import Clock
        if self._clock_publisher is None:
            from rclpy.qos import QoSProfile
            self._clock_publisher = self._node.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        self._clock_publisher.publish(msg)

    def close(self) -> None:
        import rclpy
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)

    def __enter__(self) -> ParameterClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# --- the recorder process ------------------------------------------------------------------------

def _record(path: str, qos_name: str, topic_specs: Sequence[str]) -> int:
    """Subscribe to ``name=pkg/msg/Type`` topics and append every message to ``path``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from rclpy.signals import SignalHandlerOptions

    qos = {"sensor_data": qos_profile_sensor_data,
           "latched": QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL),
           }.get(qos_name, QoSProfile(depth=1000))
    # Our signal handlers only ask the loop to stop, so a message is never cut mid-write.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop_requested = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop_requested.append(True))
    node = rclpy.create_node(f"test_recorder_{os.getpid()}")
    # Every write goes straight to the file, so the test can read it while we record.
    out = open(path, "ab", buffering=0)

    def recorder(number: int) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            out.write(_RECORD.pack(number, time.time_ns(), len(data)) + data)
        return on_message

    for number, spec in enumerate(topic_specs):
        name, type_name = spec.split("=", 1)
        node.create_subscription(_message_class(type_name), name, recorder(number), qos, raw=True)
    # rclpy 7.1.6's EventsExecutor never returns from spin_once() on SIGINT here: use the default.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(_READY_LINE, flush=True)
    while not stop_requested:
        executor.spin_once(timeout_sec=0.1)
    out.close()
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown()
    return 0


def _main() -> int:
    parser = argparse.ArgumentParser(description="recorder process of tests/ros_harness.py")
    commands = parser.add_subparsers(dest="command", required=True)
    record = commands.add_parser("record")
    record.add_argument("path")
    record.add_argument("qos", choices=["reliable", "latched", "sensor_data"])
    record.add_argument("topics", nargs="+", metavar="NAME=pkg/msg/Type")
    args = parser.parse_args()
    return _record(args.path, args.qos, args.topics)


if __name__ == "__main__":
    sys.exit(_main())
