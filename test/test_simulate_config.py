"""`vtrack simulate --config` reads the controller node's own parameter spec: every parameter
`vtrack params controller` lists is accepted, checked as the node checks it, and those the
simulation does not use are named in one line."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from vtrack_ros.commands import simulate
from vtrack_ros.nodes import describe
from vtrack_ros.nodes.controller_params import PARAMS

# valid values other than the defaults, for parameters a default would not exercise
CHANGED = {
    "state_decimation": 2, "markers_decimation": 2, "executor": "single_threaded",
    "publish_markers": False, "prediction_measured": True, "max_prediction": 0.02,
    "q_posture": [0.0, 0.1, 0.0], "lam": 15.0, "rate_window": 0.08, "K4": [4.0, 6.0],
}  # fmt: skip


def listed(capsys) -> list[str]:
    """The parameter names of the table `vtrack params controller` prints."""
    assert describe.main(["controller"]) == 0
    return re.findall(r"^\| `(\w+)` \|", capsys.readouterr().out, flags=re.MULTILINE)


def write(path: Path, values: dict) -> Path:
    path.write_text(yaml.safe_dump({"controller": {"ros__parameters": values}}))
    return path


def test_every_controller_parameter_goes_through_simulate_config(tmp_path, capsys) -> None:
    names = listed(capsys)
    assert "state_decimation" in names and len(names) == len(PARAMS)
    default = {p.name: list(p.default) if isinstance(p.default, tuple) else p.default
               for p in PARAMS}  # fmt: skip
    config = write(tmp_path / "all.yaml", {n: CHANGED.get(n, default[n]) for n in names})

    assert simulate.main(["--config", str(config), "--duration", "0.3"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"vtrack simulate: {config}: ignoring "), err
    ignored = set(err[0].split("ignoring ")[1].split(" (")[0].split(", "))
    used = {"lam", "K4", "rate_window", "rate_estimator", "controller_type", "prediction"}
    assert "state_decimation" in ignored and "executor" in ignored and not used & ignored

    gains, sim = simulate.load_config(config)  # the values used, not the defaults
    assert gains.lam == 15.0 and tuple(gains.K4) == (4.0, 6.0) and sim["rate_window"] == 0.08


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [("state_decimation", 0, r"in \[1, 1000\]"), ("executor", "fast", "one of events"),
     ("lam", -1.0, r"in \(0, inf\]"), ("publish_markers", "yes", "a boolean")],
)  # fmt: skip
def test_a_value_the_node_would_refuse_is_refused_naming_file_and_key(
    tmp_path, capsys, key: str, value: object, allowed: str
) -> None:
    config = write(tmp_path / "bad.yaml", {key: value})
    assert simulate.main(["--config", str(config), "--duration", "0.1"]) == 2
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and str(config) in out[0] and f"parameter '{key}'" in out[0], out
    assert re.search(allowed, out[0]), out


def test_the_shipped_config_loads_silently(capsys) -> None:
    """The default file (node-only entries included) prints nothing on loading."""
    simulate.load_config(None)
    assert capsys.readouterr().err == ""


def test_simulate_and_the_parameter_spec_load_without_ros() -> None:
    """The spec the node declares is read by `vtrack simulate` without importing rclpy."""
    code = (
        "import sys, vtrack_ros.commands.simulate, vtrack_ros.nodes.controller_params\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rcl_interfaces')))"
    )
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert out.stdout.strip() == "[]", out.stderr


def test_the_configs_law_runs_unless_the_command_line_names_one(tmp_path) -> None:
    config = write(tmp_path / "law.yaml", {"controller_type": "no_adaptation"})
    for extra, law in (([], "no_adaptation"), (["--controller", "paper"], "paper")):
        out = tmp_path / law
        args = ["--config", str(config), "--duration", "0.2", "--out", str(out), *extra]
        assert simulate.main(args) == 0
        summary = yaml.safe_load((out / "summary.json").read_text())
        assert summary["controller"] == law
