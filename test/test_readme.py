"""The README stays true: its parameter tables are the nodes' declared parameters, its test
command is what CI runs, and the commands it names exist (its figures: test_render.py)."""

from __future__ import annotations

import re
from pathlib import Path

from vtrack_ros.cli import COMMANDS, NODES
from vtrack_ros.nodes.describe import with_tables

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_parameter_tables_match_the_declared_parameters():
    assert with_tables(README) == README, "run: vtrack params --update README.md"
    for node in NODES:
        assert f"<!-- params:{node} -->" in README


def test_quick_start_has_two_commands_and_ci_runs_the_second():
    block = README.split("## Quick start", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    commands = [line for line in block.strip().splitlines() if line.strip()]
    assert len(commands) == 2
    assert "vtrack demo" in commands[0]
    ci = (ROOT / ".ci" / "run").read_text()
    ci_command = ci.strip().splitlines()[-1]
    assert ci_command == commands[1]


def test_every_vtrack_command_named_exists():
    named = set(re.findall(r"`vtrack ([\w-]+)", README))
    assert named <= set(COMMANDS) | {"node"}, named - set(COMMANDS)
