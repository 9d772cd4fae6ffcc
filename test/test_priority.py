"""``thread_priority`` of the control loop's nodes, in ros2_control's manner: SCHED_FIFO at that
priority where permitted, one warning saying how to permit it where not."""

from __future__ import annotations

import os
import signal
from types import SimpleNamespace
from unittest import mock

import pytest
from test_recorder import _wait

from vtrack_ros.nodes import controller_params, runtime, vision_node
from vtrack_ros.nodes.params import THREAD_PRIORITY


def test_the_loop_nodes_declare_it() -> None:
    assert THREAD_PRIORITY in controller_params.PARAMS
    assert THREAD_PRIORITY in vision_node.PARAMS
    assert (THREAD_PRIORITY.default, THREAD_PRIORITY.min, THREAD_PRIORITY.max) == (0, 0, 99)


def test_zero_leaves_the_scheduler_alone() -> None:
    with mock.patch("os.sched_setscheduler") as setscheduler:
        assert runtime.fifo_priority(0) is None
    setscheduler.assert_not_called()


def test_a_refused_priority_is_one_warning_that_says_how_to_permit_it() -> None:
    """As without CAP_SYS_NICE and with rtprio 0 (we are root here: the refusal is mocked)."""
    refused = PermissionError(1, "Operation not permitted")
    warnings: list[str] = []
    node = SimpleNamespace(
        has_parameter=lambda name: name == "thread_priority",
        get_parameter=lambda name: SimpleNamespace(value=50),
        get_logger=lambda: SimpleNamespace(warning=warnings.append, info=warnings.append),
    )
    with mock.patch("os.sched_setscheduler", side_effect=refused) as setscheduler:
        runtime.apply_thread_priority(node)
    policy, param = setscheduler.call_args.args[1:]
    assert policy == os.SCHED_FIFO and param.sched_priority == 50
    assert len(warnings) == 1, warnings
    text = warnings[0]
    assert "thread_priority 50" in text and "Operation not permitted" in text
    assert "CAP_SYS_NICE" in text and "limits.conf" in text and "rtprio" in text


def test_a_node_without_the_parameter_is_left_alone() -> None:
    node = SimpleNamespace(has_parameter=lambda name: False)
    with mock.patch("os.sched_setscheduler") as setscheduler:
        runtime.apply_thread_priority(node)
    setscheduler.assert_not_called()


@pytest.mark.ros
@pytest.mark.timeout(60)
def test_a_permitted_priority_makes_the_spinning_thread_fifo(processes) -> None:
    """Here (root) SCHED_FIFO is permitted: the vision node's main thread, which spins it,
    runs SCHED_FIFO at the priority asked; it still ends cleanly on SIGINT."""
    proc = processes.node("vision", "-p", "thread_priority:=10")
    _wait(lambda: "SCHED_FIFO" in processes.log(proc), what="the vision node's priority")
    assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
    assert os.sched_getparam(proc.pid).sched_priority == 10
    assert processes.stop(proc, signal.SIGINT) == 0, processes.log(proc)
