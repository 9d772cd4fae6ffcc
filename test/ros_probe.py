"""An in-process rclpy node in a test's child-process domain: records topics, answers, sets
parameters. Shared by the multi-process tests (``probe_factory`` fixture in conftest.py)."""

from __future__ import annotations

import importlib
import time
from collections import defaultdict
from collections.abc import Callable, Iterable

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from vtrack_ros import topics

BRIDGE_TOPICS = (
    topics.JOINT_STATES,
    topics.IMAGE,
    topics.CAMERA_INFO,
    topics.GROUND_TRUTH,
    topics.CLOCK,
)


def spin_until(executor, condition: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout`` s pass; the condition."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and not condition():
        executor.spin_once(timeout_sec=0.01)
    return condition()


def message_class(type_name: str) -> type:
    """``sensor_msgs/msg/JointState`` -> the message class."""
    package, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Probe:
    """Records every message of ``record`` (topic names of :data:`vtrack_ros.topics.TYPES`).

    ``answer(msg)`` returns the commands (JointState or Float64MultiArray) to send for a joint
    state, or None for none.
    """

    def __init__(
        self,
        domain_id: int,
        answer: Callable | None = None,
        record: Iterable[str] = BRIDGE_TOPICS,
    ) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got: dict[str, list] = defaultdict(list)
        self.answer = answer
        self.cmd = self.node.create_publisher(JointState, topics.EFFORT_COMMAND, 10)
        self.array = self.node.create_publisher(Float64MultiArray, topics.EFFORT_CONTROLLER, 10)
        self.subscriptions = {
            topic: self.node.create_subscription(
                message_class(topics.TYPES[topic]), topic, self._recorder(topic), 100
            )
            for topic in record
        }

    def _recorder(self, topic: str):
        def record(msg) -> None:
            self.got[topic].append(msg)
            if topic == topics.JOINT_STATES and self.answer is not None:
                for command in self.answer(msg) or []:
                    is_array = isinstance(command, Float64MultiArray)
                    (self.array if is_array else self.cmd).publish(command)

        return record

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        return spin_until(self.executor, done, timeout)

    def wait_for_publishers(self, *names: str, timeout: float = 30.0) -> None:
        """Spin until every recorded topic ``names`` has a matched publisher (so none of its
        messages is lost to discovery); raises if one has none by then."""
        subs = [self.subscriptions[n] for n in names]
        self.spin_until(lambda: all(s.get_publisher_count() > 0 for s in subs), timeout)
        missing = [n for n, s in zip(names, subs, strict=True) if s.get_publisher_count() == 0]
        assert not missing, f"no publisher matched on {missing} within {timeout} s"

    def spin_while_running(self, proc, timeout: float) -> None:
        self.spin_until(lambda: proc.poll() is not None, timeout)
        self.spin_until(lambda: False, 0.3)  # what was still in flight

    def set_parameter(self, name: str, value: ParameterValue, node: str = "sim_bridge") -> bool:
        client = self.node.create_client(SetParameters, f"/{node}/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(
            SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        )
        self.spin_until(future.done, 10.0)
        return future.result().results[0].successful

    def set_paused(self, value: bool) -> bool:
        """The bridge's runtime ``paused`` parameter (withholds /joint_states)."""
        return self.set_parameter(
            "paused", ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
