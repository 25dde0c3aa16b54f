"""``diagnostic_msgs`` as the project publishes them: the simulator's and the monitor's statuses.

Numbers are written as text that plotting tools read as numbers: 6 significant digits, integers
in full, booleans as 0/1, NaN as ``nan`` (:func:`diagnostic_text`). :data:`LEVELS` maps the
0-3 severity of a status (OK, WARN, ERROR, STALE) to ``DiagnosticStatus.level``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from .stamps import time_msg

if TYPE_CHECKING:
    from gear_vibration_sim.numerics.engine import StreamingEngine

LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
          3: DiagnosticStatus.STALE}


def diagnostic_name(gearbox_name: str) -> str:
    """``DiagnosticStatus.name`` of a simulated gearbox."""
    return f"gear_vibration_sim: {gearbox_name}"


def operating_point(engine: StreamingEngine) -> dict[str, float | int]:
    """The engine's current settings as diagnostic values (crack angle 0 and tooth -1 when
    healthy: there is no crack to describe)."""
    crack = engine.crack
    return {
        "sample_rate_hz": engine.sample_rate,
        "speed_rpm": engine.speed_rpm,
        "torque_Nm": engine.torque_Nm,
        "crack_depth_mm": 0.0 if crack is None else crack.depth_mm,
        "crack_angle_deg": 0.0 if crack is None else crack.angle_deg,
        "cracked_tooth": -1 if crack is None else crack.tooth,
        "noise_std": engine.noise_std,
    }


def true_state(engine: StreamingEngine, seed: int | None) -> dict[str, float | int]:
    """What the simulator is doing, as the ``sim/truth`` topic states it: the crack (depth 0,
    angle 0 and tooth -1 when healthy), the speed and torque set points, the noise level and the
    seed (-1 if the run has none)."""
    point = operating_point(engine)
    return {key: point[key] for key in ("crack_depth_mm", "crack_angle_deg", "cracked_tooth",
                                        "speed_rpm", "torque_Nm", "noise_std")} | {
        "seed": -1 if seed is None else int(seed)}


class TruthTracker:
    """When the ``sim/truth`` topic publishes, and what: one builder for the node and the writer.

    The state is compared with the last one published at every point where it may have changed
    (before each block, after each crack schedule step); a new state is stamped with the sample
    it took effect at and keeps that stamp when it is repeated once a second.

    Parameters
    ----------
    gearbox_name : str
        ``hardware_id`` and part of the status name.
    seed : int or None
        The run's seed (stated in every message).
    """

    def __init__(self, gearbox_name: str, seed: int | None):
        self._gearbox_name = gearbox_name
        self._seed = seed
        self._state: dict[str, float | int] | None = None
        self._latest: DiagnosticArray | None = None

    def observe(self, engine: StreamingEngine, sample_index: int,
                stamp_ns: int) -> DiagnosticArray | None:
        """The message of the engine's state if it differs from the last one published.

        Parameters
        ----------
        engine : StreamingEngine
            Its state from sample ``sample_index`` on.
        sample_index : int
            First sample simulated in this state.
        stamp_ns : int
            That sample's stamp, ns (the message's ``header.stamp``).
        """
        state = true_state(engine, self._seed)
        if state == self._state:
            return None
        self._state = state
        self._latest = diagnostics_message(stamp_ns, self._gearbox_name, DiagnosticStatus.OK,
                                           "true state", state | {"sample_index": sample_index})
        return self._latest

    @property
    def latest(self) -> DiagnosticArray | None:
        """The last message of :meth:`observe` (``None`` before the first), for the 1 Hz repeat."""
        return self._latest


def diagnostics_message(stamp_ns: int, gearbox_name: str, level: bytes, message: str,
                        values: Mapping[str, float | int | str]) -> DiagnosticArray:
    """A ``DiagnosticArray`` with the one status of a simulated gearbox.

    Parameters
    ----------
    stamp_ns : int
        Header stamp, ns.
    gearbox_name : str
        ``hardware_id`` and part of the status name.
    level : bytes
        ``DiagnosticStatus.OK``, ``WARN``...
    message : str
        One-line summary.
    values : mapping
        Key-value pairs; numbers are written with 6 significant digits (integers in full).
    """
    status = DiagnosticStatus(
        level=level, name=diagnostic_name(gearbox_name), message=message,
        hardware_id=gearbox_name,
        values=key_values(values))
    return DiagnosticArray(header=Header(stamp=time_msg(stamp_ns)), status=[status])


def diagnostic_text(value: Any) -> str:
    """A KeyValue's text for ``value`` (see the module docstring)."""
    if isinstance(value, (bool, np.bool_)):
        return str(int(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    return str(value)


def key_values(values: Mapping[str, Any]) -> list[KeyValue]:
    """KeyValues of ``values`` in order, as :func:`diagnostic_text` writes them."""
    return [KeyValue(key=key, value=diagnostic_text(value)) for key, value in values.items()]


def status_values(msg: DiagnosticArray, name: str, hardware_id: str) -> dict[str, str] | None:
    """The KeyValues of the status ``name`` of ``hardware_id`` in ``msg``, if it holds one."""
    for status in msg.status:
        if status.name == name and status.hardware_id == hardware_id:
            return {kv.key: kv.value for kv in status.values}
    return None
