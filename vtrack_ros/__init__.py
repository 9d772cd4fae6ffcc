"""vtrack_ros: eye-in-hand visual tracking of a moving object (Wang, Liu & Chen, 2010)."""

__version__ = "0.1.0"
