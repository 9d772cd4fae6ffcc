"""A trivial controller for the bridge alone: answers each joint state with zero effort.

The answer is stamped with the joint state's stamp, as the lockstep bridge expects; used by
the bridge's node test and its speed benchmark.
"""

from __future__ import annotations

from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from vtrack_ros import topics


class ZeroResponder(Node):
    """Counts the joint states it answered in ``answered``."""

    def __init__(self, name: str = "zero_responder", context: Context | None = None) -> None:
        super().__init__(name, context=context)
        self.answered = 0
        self.pub = self.create_publisher(JointState, topics.EFFORT_COMMAND, 10)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, 10)

    def _on_state(self, msg: JointState) -> None:
        command = JointState(name=list(msg.name), effort=[0.0] * len(msg.name))
        command.header.stamp = msg.header.stamp
        self.pub.publish(command)
        self.answered += 1
