"""The README stays true: its parameter tables are the nodes' declared parameters, its test
command is what CI runs, and the commands it names exist."""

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


# a measured figure: a number with a unit of the benches' output (px, ms, real-time factor, ×)
FIGURE = re.compile(r"\d+(?:\.\d+)?\s*(?:px\b|ms\b|× real time|x real time)|real-time factor \d")


def _hand_written(text: str) -> str:
    """README text outside the sections that benches and `vtrack params` write."""
    text = re.sub(r"<!-- ([\w-]+):start -->.*?<!-- \1:end -->", "", text, flags=re.S)
    text = re.sub(r"<!-- params:(\w+) -->.*?<!-- /params:\1 -->", "", text, flags=re.S)
    return re.sub(r"```.*?```", "", text, flags=re.S)


def test_no_measured_figure_is_typed_by_hand():
    """Issue 13: every figure in the README comes from a bench's output (its marked sections)
    or is quoted from docs/results.md by reference."""
    found = FIGURE.findall(_hand_written(README))
    assert not found, f"hand-typed figures in README.md: {found}"


def test_the_figure_finder_sees_a_hand_typed_figure():
    sample = "tracks to 0.165 px RMS\n<!-- x:start -->\n0.2 px\n<!-- x:end -->\n"
    assert FIGURE.findall(_hand_written(sample)) == ["0.165 px"]
