"""The ``vtrack`` command: one entry point for pip users.

``vtrack node NAME --ros-args ...`` starts the same node as ``ros2 run vtrack_ros NAME``;
the other subcommands are ROS-free tools or orchestrate the nodes.
Each subcommand lives in its own module and is imported only when used.
"""

from __future__ import annotations

import importlib
import os
import sys

# subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("vtrack_ros.commands.simulate", "ROS-free closed-loop simulation of the arm"),
    "check-robot": (
        "vtrack_ros.commands.check_robot",
        "what the tools make of a robot description",
    ),
    "demo": ("vtrack_ros.commands.demo", "bridge + vision + controller + recorder over ROS 2"),
    "plot": ("vtrack_ros.analysis.plot", "figure in the manner of the paper's Fig. 3 from a bag"),
    "report": ("vtrack_ros.analysis.report", "metrics of a recorded bag"),
    "video": ("vtrack_ros.analysis.video", "the camera's view of a bag as MP4 or GIF"),
    "params": ("vtrack_ros.nodes.describe", "a node's parameters: defaults, ranges, descriptions"),
}

NODES: dict[str, str] = {
    "controller": "vtrack_ros.nodes.controller_node",
    "vision": "vtrack_ros.nodes.vision_node",
    "sim_bridge": "sim_bridge.node",
    "recorder": "vtrack_ros.nodes.recorder_node",
}


def _usage() -> str:
    lines = ["usage: vtrack COMMAND [ARGS...]", "", "commands:"]
    lines += [f"  {name:<12} {text}" for name, (_, text) in COMMANDS.items()]
    lines.append(f"  {'node':<12} start a node: vtrack node {{{','.join(NODES)}}} [--ros-args ...]")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``vtrack COMMAND ...`` to the command's module ``main(argv)``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    command, rest = argv[0], argv[1:]
    if command == "node":
        if not rest or rest[0] not in NODES:
            print(f"vtrack node: name one of {', '.join(NODES)}", file=sys.stderr)
            return 2
        module = importlib.import_module(NODES[rest[0]])
        return int(module.main([sys.argv[0], *rest[1:]]) or 0)
    if command not in COMMANDS:
        print(f"vtrack: unknown command {command!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[command][0])
    try:
        return int(module.main(rest) or 0)
    except BrokenPipeError:  # the reader went away (`vtrack simulate | head -1`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
