"""`vtrack params NODE`: a node's parameters, their defaults, ranges and descriptions.

Prints a Markdown table made from the node's own :class:`~vtrack_ros.nodes.params.Param`
specs (the README's tables come from here), so what is documented is what is declared.
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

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


def node_table(node: str) -> str:
    return table(importlib.import_module(NODES[node]).PARAMS)


def with_tables(text: str) -> str:
    """``text`` with every ``<!-- params:NODE -->`` ... ``<!-- /params:NODE -->`` block
    replaced by the node's current table."""

    def fill(m: re.Match) -> str:
        return f"{m.group(1)}\n{node_table(m.group(2))}\n{m.group(3)}"

    pattern = r"(<!-- params:(\w+) -->).*?(<!-- /params:\2 -->)"
    return re.sub(pattern, fill, text, flags=re.DOTALL)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="vtrack params", description=__doc__.splitlines()[0])
    parser.add_argument("node", nargs="?", choices=sorted(NODES))
    parser.add_argument("--update", metavar="FILE", help="refresh the tables in a Markdown file")
    args = parser.parse_args(argv)
    if args.update:
        path = Path(args.update)
        path.write_text(with_tables(path.read_text()))
    elif args.node:
        print(node_table(args.node))
    else:
        parser.error("name a node or --update FILE")
    return 0
