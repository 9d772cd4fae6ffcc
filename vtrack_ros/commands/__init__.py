"""The ``vtrack`` subcommands that orchestrate or wrap the rest: ``simulate`` (the ROS-free loop),
``check-robot`` (what the tools make of a robot description) and ``demo`` (the nodes as
processes, recorded, with its summary and figure); :mod:`vtrack_ros.cli` dispatches to them."""
