"""Crack monitor for the gear vibration simulator: residual-signal indicators, alarms, recording.

The signal-processing modules import no ROS module; the nodes are thin adapters over them.
"""

__version__ = "0.1.0"
