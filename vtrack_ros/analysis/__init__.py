"""vtrack_ros.analysis."""
