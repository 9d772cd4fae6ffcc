"""vtrack_ros.core."""
