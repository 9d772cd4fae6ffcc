"""``colcon build`` installs what ``ros2 run`` and ``ros2 launch`` rely on.

Builds the repository with the venv's colcon (requirements-test.txt installs it: missing colcon
is a failure, not a skip) into a temporary build/install base and checks the ament_python
layout: ``lib/vtrack_ros/<executable>``, the ament index marker, package.xml, the config and
launch files; then starts installed executables with only the install on the paths.
"""

from __future__ import annotations

import ast
import os
import py_compile
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "vtrack_ros"
EXECUTABLES = ("controller", "vision", "sim_bridge", "recorder", "vtrack")
CONFIG = ("sim.yaml", "vision.yaml", "controller.yaml", "arm3dof.urdf", "fastdds.xml")


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The install prefix of vtrack_ros after one colcon build of the repository."""
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.is_file(), f"{colcon} missing: pip install -r requirements-test.txt"
    base = tmp_path_factory.mktemp("colcon")
    cmd = [
        str(colcon),
        "--log-base", str(base / "log"),
        "build",
        "--base-paths", str(ROOT),
        "--build-base", str(base / "build"),
        "--install-base", str(base / "install"),
    ]  # fmt: skip
    done = subprocess.run(cmd, cwd=base, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    return base / "install" / PACKAGE


def installed_env(prefix: Path) -> dict[str, str]:
    """What sourcing the install's setup script sets up for Python packages, nothing else."""
    site = next(prefix.glob("lib/python3*/site-packages"))
    env = dict(os.environ)
    env["PYTHONPATH"] = str(site)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    return env


def installed_python(
    code: str, install: Path, cwd: Path, timeout: float
) -> subprocess.CompletedProcess:
    """``python -c code`` against the install (not the source tree); asserts it succeeded."""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        env=installed_env(install),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr
    return done


def test_executables_where_ros2_run_finds_them(install: Path) -> None:
    for name in EXECUTABLES:
        exe = install / "lib" / PACKAGE / name
        assert exe.is_file(), f"{exe} missing"
        assert os.access(exe, os.X_OK), f"{exe} not executable"


def test_ament_index_and_share_files(install: Path) -> None:
    marker = install / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()
    share = install / "share" / PACKAGE
    assert (share / "package.xml").read_text() == (ROOT / "package.xml").read_text()
    for name in CONFIG:
        assert (share / "config" / name).is_file(), name
    assert (share / "config" / "trajectories" / "wave.csv").is_file()
    assert (share / "launch" / "tracking.launch.py").is_file()


def test_launch_file_compiles_and_names_what_is_installed(install: Path, tmp_path: Path) -> None:
    launch = install / "share" / PACKAGE / "launch" / "tracking.launch.py"
    py_compile.compile(str(launch), cfile=str(tmp_path / "launch.pyc"), doraise=True)
    tree = ast.parse(launch.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    executables = {
        kw.value.value
        for call in calls
        for kw in call.keywords
        if kw.arg == "executable" and isinstance(kw.value, ast.Constant)
    }
    assert executables == {"controller", "vision", "sim_bridge", "recorder"}
    for name in executables:
        assert (install / "lib" / PACKAGE / name).is_file()
    files = {
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str)
        and n.value.endswith((".yaml", ".xml"))
    }  # fmt: skip
    assert files >= {"sim.yaml", "vision.yaml", "controller.yaml", "fastdds.xml"}
    for name in files:
        assert (install / "share" / PACKAGE / "config" / name).is_file(), name


def test_installed_package_finds_its_share_directory(install: Path, tmp_path: Path) -> None:
    code = (
        "from vtrack_ros import paths; print(paths.__file__); print(paths.config_path('sim.yaml'))"
    )
    done = installed_python(code, install, tmp_path, timeout=60)
    module, config = done.stdout.split()
    assert Path(module).is_relative_to(install)  # the installed copy, not the source tree
    assert Path(config) == install / "share" / PACKAGE / "config" / "sim.yaml"


def test_installed_package_loads_every_shipped_robot(install: Path, tmp_path: Path) -> None:
    """``vtrack demo --robot NAME`` from an install: config/robots/ is there and each loads."""
    code = (
        "from vtrack_ros.core.description import load_description, shipped_robots\n"
        "for name in shipped_robots(): print(name, load_description(name).urdf_path.name)"
    )
    done = installed_python(code, install, tmp_path, timeout=120)
    shipped = sorted(p.stem for p in (ROOT / "config" / "robots").glob("*.yaml"))
    assert [line.split()[0] for line in done.stdout.splitlines()] == shipped


@pytest.mark.timeout(60)
def test_installed_node_starts_and_checks_its_parameters(install: Path, tmp_path: Path) -> None:
    """``ros2 run vtrack_ros vision`` with a bad parameter: the node runs and names it."""
    exe = install / "lib" / PACKAGE / "vision"
    done = subprocess.run(
        [str(exe), "--ros-args", "-p", "method:=no_such_method"],
        cwd=tmp_path,
        env=installed_env(install),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "method" in done.stderr
