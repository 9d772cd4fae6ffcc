"""The whole loop as separate processes: bridge + vision + controller in lockstep sim time.

The image error of a circling target, recorded by an in-process subscriber, converges; and
the ROS run agrees with the ROS-free simulator of the same settings.
"""

from __future__ import annotations

import numpy as np
import pytest

from vtrack_ros import topics
from vtrack_ros.commands import simulate
from vtrack_ros.core.trajectories import TrajectorySpec
from vtrack_ros.nodes.runtime import seconds
from vtrack_ros.paths import config_path

pytestmark = pytest.mark.ros
DURATION = 6.0


@pytest.mark.timeout(180)
def test_lockstep_loop_tracks_a_circle_like_the_ros_free_simulator(processes, probe_factory):
    probe = probe_factory(record=[topics.IMAGE_ERROR, topics.EFFORT_COMMAND, topics.CLOCK])
    sim = ("--params-file", str(config_path("sim.yaml")))
    processes.node("vision", "--params-file", str(config_path("vision.yaml")))
    processes.node(
        "controller",
        *("--params-file", str(config_path("controller.yaml"))),
        *("-p", "use_sim_time:=true", "-p", "sync_inputs:=true"),
    )
    probe.wait_for_publishers(topics.IMAGE_ERROR, topics.EFFORT_COMMAND)
    bridge = processes.node(
        "sim_bridge", *sim, "-p", "renderer:=fast", "-p", f"duration:={DURATION}"
    )
    probe.spin_while_running(bridge, 150.0)
    assert bridge.returncode == 0, processes.log(bridge)[-2000:]

    errors = probe.got[topics.IMAGE_ERROR]
    t = np.array([seconds(m.header.stamp) for m in errors])
    dy = np.array([[m.vector.x, m.vector.y] for m in errors])
    assert len(t) >= 0.9 * DURATION * 100, "the controller did not track every period"
    late = np.linalg.norm(dy[t >= DURATION / 2], axis=1)
    assert late.max() < 2.0  # px, over the second half

    efforts = np.array([m.effort for m in probe.got[topics.EFFORT_COMMAND]])
    assert np.all(np.isfinite(efforts)) and np.all(np.abs(efforts) <= [1.0, 2.0, 1.0])

    gains, settings = simulate.load_config(None)
    ros_free = simulate.run(
        simulate.SimSettings(
            **{**settings, "duration": DURATION, "settle": DURATION / 2},
            trajectory=TrajectorySpec(kind="circle"),
        ),
        gains,
    ).summary
    rms = float(np.sqrt(np.mean(late**2)))
    reference = ros_free["image_error_rms_px"]
    print(f"RMS over t >= {DURATION / 2:g} s: ROS {rms:.5f} px, ROS-free {reference:.5f} px")
    # rendering and detection add a sub-pixel measurement error the ideal pinhole has not;
    # measured ROS-free 0.14238 px, ROS 0.14242 px alone on a quiet machine, but 0.1663 px
    # once inside the whole suite on a fresh clone and 0.1826 px under a load of 10: the
    # lockstep run is not bit-for-bit repeatable there (|difference| at most 0.0403 px)
    assert rms == pytest.approx(reference, abs=0.08)
