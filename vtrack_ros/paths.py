"""Where the package's shared files (config/, launch/) are, however it was installed."""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "vtrack_ros"


def share_dir() -> Path:
    """The package's share directory: the source tree, a colcon install or a pip install."""
    source = Path(__file__).resolve().parent.parent
    if (source / "package.xml").is_file() and (source / "config").is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, ValueError):
        pass
    return Path(sys.prefix) / "share" / PACKAGE


def config_path(name: str) -> Path:
    """Path of a file under config/ (e.g. ``arm3dof.urdf``); raises if it does not exist."""
    path = share_dir() / "config" / name
    if not path.is_file():
        raise FileNotFoundError(f"config file {name!r} not found at {path}")
    return path
