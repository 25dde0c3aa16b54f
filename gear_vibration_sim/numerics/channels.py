"""The signal channels the simulator produces, with their units.

One catalogue serves the engine (column order of its output), the ROS block message (one FLOAT64
field per channel, named ``<name>`` with the unit as suffix) and every reader of recordings, so a
channel's name and unit are defined once.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Channel:
    """One signal channel: field name (unit suffix included), unit and meaning."""

    name: str
    unit: str
    description: str


#: Channels of a sample block, in column order. Displacements are vibratory: the rigid rotation at
#: the nominal speed is not in ``*_theta_rad`` (it is in ``pinion_angle_rad``).
CHANNELS: tuple[Channel, ...] = (
    Channel("sample_index", "1", "index of the sample since the start of the run (contiguity check)"),
    Channel("time_s", "s", "simulated acquisition time of the sample"),
    Channel("pinion_angle_rad", "rad", "nominal pinion rotation angle, wrapped to [0, 2 pi)"),
    Channel("pinion_x_m", "m", "pinion centre displacement, off-line-of-action (friction) direction"),
    Channel("pinion_y_m", "m", "pinion centre displacement along the line of action"),
    Channel("pinion_theta_rad", "rad", "pinion torsional vibration angle"),
    Channel("gear_x_m", "m", "gear centre displacement, off-line-of-action (friction) direction"),
    Channel("gear_y_m", "m", "gear centre displacement along the line of action"),
    Channel("gear_theta_rad", "rad", "gear torsional vibration angle"),
    Channel("pinion_x_acc_m_s2", "m/s^2", "pinion centre acceleration, x"),
    Channel("pinion_y_acc_m_s2", "m/s^2", "pinion centre acceleration, y (line of action)"),
    Channel("pinion_theta_acc_rad_s2", "rad/s^2", "pinion angular acceleration (vibratory)"),
    Channel("gear_x_acc_m_s2", "m/s^2", "gear centre acceleration, x"),
    Channel("gear_y_acc_m_s2", "m/s^2", "gear centre acceleration, y (line of action)"),
    Channel("gear_theta_acc_rad_s2", "rad/s^2", "gear angular acceleration (vibratory)"),
    Channel("mesh_deflection_m", "m", "relative mesh displacement delta along the line of action (eq. 27)"),
    Channel("mesh_force_N", "N", "dynamic mesh force F_pg (eq. 29)"),
    Channel("mesh_stiffness_N_m", "N/m", "current time-varying mesh stiffness k_m"),
)

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in CHANNELS)

#: Velocities of the six coordinates: the engine returns them beside the block's channels
#: (``SimulationBlock.velocities``); a block message does not carry them.
VELOCITY_NAMES: tuple[str, ...] = (
    "pinion_x_vel_m_s", "pinion_y_vel_m_s", "pinion_theta_vel_rad_s",
    "gear_x_vel_m_s", "gear_y_vel_m_s", "gear_theta_vel_rad_s")

#: What the output stage measures (anti-aliased, with noise), in the order the compiled
#: ``kernel.measure`` produces them and ``StreamingEngine.noise_reference`` holds them: every
#: channel but the index, the time, the angle and the stiffness (model state, sampled exactly),
#: then the velocities.
MEASURED_CHANNELS: tuple[str, ...] = tuple(
    name for name in CHANNEL_NAMES
    if name not in ("sample_index", "time_s", "pinion_angle_rad", "mesh_stiffness_N_m")
) + VELOCITY_NAMES
CHANNEL_INDEX: dict[str, int] = {name: i for i, name in enumerate(CHANNEL_NAMES)}

#: What an installation measures, in the order of ``CHANNEL_NAMES``: the acquisition's sample index
#: and time, the shaft angle (the encoder or the tach's interpolation of it) and one accelerometer
#: on each shaft's bearing housing along the line of action, where the mesh force acts (the
#: paper's y direction). The sensor stream (``vibration/sensors``) carries these; the block stream
#: carries the model's whole state. Five float64 channels keep a block of the default rate in one
#: DDS fragment (64 kB).
SENSOR_CHANNELS: tuple[str, ...] = (
    "sample_index", "time_s", "pinion_angle_rad", "pinion_y_acc_m_s2", "gear_y_acc_m_s2")


def channel(name: str) -> Channel:
    """Look a channel up by name; raises ``KeyError`` naming the known channels."""
    try:
        return CHANNELS[CHANNEL_INDEX[name]]
    except KeyError:
        raise KeyError(f"unknown channel {name!r}; known: {', '.join(CHANNEL_NAMES)}") from None
