"""`vtrack params NODE`: a node's parameters, their defaults, ranges and descriptions.

Prints a Markdown table made from the node's own :class:`~vtrack_ros.nodes.params.Param`
specs (the README's tables come from here), so what is documented is what is declared.
"""

from __future__ import annotations

import argparse
import importlib

from vtrack_ros.cli import NODES
from vtrack_ros.nodes.params import Param


def _value(value: object) -> str:
    if isinstance(value, str):
        return f"`{value!r}`" if value == "" else f"`{value}`"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, list | tuple):
        return "`[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value) + "]`"
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"


def table(specs: tuple[Param, ...]) -> str:
    """Markdown table: name, default, allowed values, description (runtime-changeable or not)."""
    rows = ["| parameter | default | allowed | description |", "|---|---|---|---|"]
    for p in specs:
        note = " (read-only)" if p.read_only else ""
        rows.append(f"| `{p.name}` | {_value(p.default)} | {p.allowed()} | {p.description}{note} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vtrack params", description=__doc__.splitlines()[0])
    parser.add_argument("node", choices=sorted(NODES))
    args = parser.parse_args(argv)
    print(table(importlib.import_module(NODES[args.node]).PARAMS))
    return 0
