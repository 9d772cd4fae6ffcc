"""The whole system as processes, for fault tests and the soak: recorder, vision, controller and
the lockstep bridge, each started with the package's parameter file plus overrides.

:class:`System` takes the ``processes`` fixture (or any :class:`conftest.Processes`), starts
the nodes in the demo's order (recorder, vision, controller; the bridge once the recorder has
matched their publishers, so no period is lost), lets a test act at chosen sim times (pause
the bridge, kill or restart a node) and loads the bag with :mod:`vtrack_ros.analysis.bag`.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from vtrack_ros import topics
from vtrack_ros.analysis.bag import Recording, load
from vtrack_ros.core.robot import RobotModel
from vtrack_ros.demo_nodes import missing_for_start
from vtrack_ros.demo_params import realtime_nice
from vtrack_ros.nodes.runtime import seconds
from vtrack_ros.paths import config_path

PERIOD = 0.01  # s, config/sim.yaml's control_period
CONFIG = {"sim_bridge": "sim.yaml", "vision": "vision.yaml", "controller": "controller.yaml"}
LOCKSTEP = {
    # period 0 once the controller and the recorder are matched: every period is in the bag
    "sim_bridge": {
        "use_sim_time": True,
        "time_mode": "lockstep",
        "renderer": "fast",
        "startup_subscribers": {
            "joint_states": 2,
            "image": 1,
            "camera_info": 3,
            "ground_truth": 1,
        },
    },
    "vision": {"use_sim_time": True},
    # stall_timeout 5 s: the bridge's exit at the end of a run is no stall (1 s, the default,
    # in the test that kills the bridge)
    "controller": {
        "use_sim_time": True,
        "sync_inputs": True,
        "diagnostics_period": 0.1,
        "stall_timeout": 5.0,
    },
    "recorder": {"use_sim_time": True, "poll_period": 0.1, "diagnostics_period": 0.25},
}
ROBOT = RobotModel.from_urdf(str(config_path("arm3dof.urdf")), "camera_optical_frame")


def offsets_csv(path: Path, rows: list[tuple[float, float, float, float]]) -> Path:
    """A ``t,x,y,z`` trajectory file (offsets from the centre with ``trajectory.relative``)."""
    path.write_text("t,x,y,z\n" + "".join(f"{t:.4f},{x},{y},{z}\n" for t, x, y, z in rows))
    return path


class System:
    """One run of the four nodes in lockstep, watched by an in-process node of the domain.

    The watcher publishes nothing: a publisher of effort commands would let the bridge start
    its periods before the controller is there.
    """

    def __init__(self, processes, workdir: Path) -> None:
        self.processes = processes
        self.dir = workdir
        self.bag = workdir / "bag"
        self.procs: dict[str, Any] = {}
        self.params: dict[str, dict[str, Any]] = {}
        self.sim_time = 0.0
        self.status: dict[str, dict[str, str]] = {}  # node's diagnostic name -> last values
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(processes.env["ROS_DOMAIN_ID"]))
        self.node = node = rclpy.create_node("fault_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        node.create_subscription(Clock, topics.CLOCK, self._on_clock, 10)
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, 50)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = max(self.sim_time, seconds(msg.clock))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.status[status.name] = {kv.key: kv.value for kv in status.values}

    def start_node(self, name: str) -> Any:
        """Start (or restart) ``name`` with its config file and this run's overrides."""
        override = self.dir / f"{name}.override.yaml"
        override.write_text(yaml.safe_dump({name: {"ros__parameters": self.params[name]}}))
        files = [str(config_path(CONFIG[name]))] if name in CONFIG else []
        args = [a for f in [*files, str(override)] for a in ("--params-file", f)]
        # realtime: the bridge yields the CPU to the loop, as in the demo (the loop nodes
        # stay at nice 0: these are the test harness's processes)
        realtime = self.params["sim_bridge"].get("time_mode") == "realtime"
        nice = realtime_nice(name, 0) if realtime and name == "sim_bridge" else 0
        self.procs[name] = self.processes.node(name, *args, nice=nice)
        return self.procs[name]

    def start(self, duration: float, **overrides: dict[str, Any]) -> None:
        """Start all nodes; ``overrides``: node name -> parameters beyond :data:`LOCKSTEP`.

        As ``vtrack demo`` does: recorder, vision and controller, then the bridge once the
        recorder has matched their publishers; the bridge begins once it has matched the
        controller and the recorder.
        """
        self.params = {n: {**p, **overrides.get(n, {})} for n, p in LOCKSTEP.items()}
        self.params["sim_bridge"]["duration"] = duration
        self.params["recorder"]["output"] = str(self.bag)
        for name in ("recorder", "vision", "controller"):
            self.start_node(name)
        self.spin_until(lambda: not self.waiting_for(), 60.0, "the nodes to be ready")
        self.start_node("sim_bridge")

    def waiting_for(self) -> list[str]:
        """What is missing for a complete bag (the demo's own start-up rule)."""
        recorder = self.status.get("vtrack/recorder")
        return missing_for_start(self.node, recorder, topics.RECORDED)

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not done():
            for name, proc in self.procs.items():
                code = proc.poll()
                if code not in (None, 0) and name != "sim_bridge":
                    raise AssertionError(f"{name} exited {code}:\n{self.processes.log(proc)}")
            if time.monotonic() > end:
                raise AssertionError(f"timed out waiting for {what}{self._report()}")
            self.executor.spin_once(timeout_sec=0.02)

    def _report(self, lines: int = 15) -> str:
        """The sim time reached and the last lines of each node's log, for a timeout."""
        text = f" (sim time {self.sim_time:.3f} s)"
        for name, proc in self.procs.items():
            tail = self.processes.log(proc).splitlines()[-lines:]
            text += f"\n--- {name} (exit {proc.poll()}), last lines:\n" + "\n".join(tail)
        return text

    def spin_for(self, wall: float) -> None:
        end = time.monotonic() + wall
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def until(self, t: float) -> None:
        """Spin until sim time ``t`` [s]."""
        self.spin_until(lambda: self.sim_time >= t - 1e-9, 120.0, f"sim time {t} s")

    def set_paused(self, value: bool) -> None:
        """The bridge's runtime ``paused`` parameter, by its SetParameters service."""
        client = self.node.create_client(SetParameters, "/sim_bridge/set_parameters")
        assert client.wait_for_service(timeout_sec=10.0)
        flag = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        future = client.call_async(
            SetParameters.Request(parameters=[Parameter(name="paused", value=flag)])
        )
        self.spin_until(future.done, 10.0, "the bridge's answer")
        assert future.result().results[0].successful
        self.node.destroy_client(client)

    def finish(self, timeout: float = 60.0) -> Recording:
        """Wait for the bridge's ``duration``, stop the other nodes (recorder last), load.
        ``timeout`` [s, wall] below the tests' own, so that a run that does not end says how
        far it got (the runs here take 5-12 sim s, well under a minute of wall time)."""
        bridge = self.procs.get("sim_bridge")
        if bridge is not None:
            self.spin_until(lambda: bridge.poll() is not None, timeout, "the bridge to finish")
        self.spin_for(0.5)  # the last period's messages
        for name in ("controller", "vision", "recorder"):
            proc = self.procs[name]
            code = self.processes.stop(proc, signal.SIGINT)
            assert code == 0, f"{name} exited {code}:\n{self.processes.log(proc)}"
            assert "Traceback" not in self.processes.log(proc), self.processes.log(proc)
        return load(self.bag)

    def log(self, name: str) -> str:
        return self.processes.log(self.procs[name])


def hold_torque(
    q: np.ndarray,
    qd: np.ndarray,
    phi: np.ndarray,
    damping: float,
    stiffness: float = 0.0,
    q_hold: np.ndarray | None = None,
) -> np.ndarray:
    """The controller's hold torque (N, 3) for q, q̇ (N, 3) and φ̂ (n_phi,): gravity
    compensation minus damping, plus stiffness toward ``q_hold`` (3,), clipped to the limit."""
    tau = np.array([ROBOT.gravity_regressor(qi) @ phi for qi in q])
    tau = np.clip(tau - damping * qd, -ROBOT.effort_limit, ROBOT.effort_limit)
    if stiffness > 0:
        tau = np.clip(tau + stiffness * (q_hold - q), -ROBOT.effort_limit, ROBOT.effort_limit)
    return tau
