"""vtrack_ros.vision."""
