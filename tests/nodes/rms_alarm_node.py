"""A small external detector node for the ROS scoring path (tests/test_ros_scoring.py).

It keeps only to the contract of ``gear_monitor.nodes.alarm_listener``: it subscribes to
``vibration/block`` and publishes ``diagnostic_msgs/DiagnosticArray`` on ``monitor/alarm``, one
message per block, stamped with the block's stamp, level OK/WARN/ERROR from the z-score of the
block's RMS of the pinion y acceleration against its first ``LEARN_BLOCKS`` blocks, key ``score``.
"""

from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from gear_vibration_sim.messages.block_msg import msg_to_block

LEARN_BLOCKS = 20
K_WARN, K_ERROR = 4.0, 8.0


class RmsAlarmNode(Node):
    def __init__(self):
        super().__init__("rms_alarm")
        self._learned: list[float] = []
        self._alarm = self.create_publisher(DiagnosticArray, "monitor/alarm", 100)
        self.create_subscription(PointCloud2, "vibration/block", self._on_block, 100)

    def _on_block(self, msg: PointCloud2) -> None:
        rms = float(np.sqrt(np.mean(msg_to_block(msg).column("pinion_y_acc_m_s2") ** 2)))
        if len(self._learned) < LEARN_BLOCKS:
            self._learned.append(rms)
            return
        score = (rms - np.mean(self._learned)) / np.std(self._learned, ddof=1)
        level = (DiagnosticStatus.ERROR if score >= K_ERROR else DiagnosticStatus.WARN if score >= K_WARN
                 else DiagnosticStatus.OK)
        status = DiagnosticStatus(level=level, name="rms_alarm", message="",
                                  values=[KeyValue(key="score", value=f"{score:.6g}")])
        self._alarm.publish(DiagnosticArray(header=msg.header, status=[status]))


def main() -> None:
    rclpy.init()
    node = RmsAlarmNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
