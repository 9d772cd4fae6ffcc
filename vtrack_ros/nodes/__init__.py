"""vtrack_ros.nodes."""
