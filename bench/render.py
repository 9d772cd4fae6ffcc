"""Render every figure of README.md and docs/*.md from the benches' data (docs/data/*.json).

    python bench/render.py                 # rewrite every rendered block from its data
    python bench/render.py --check         # exit 1 (and name them) if a block is not its data
    python bench/render.py --run [NAME...] # first rerun the benches of those data files (all
                                           # when none is named) on the current tree

A block is ``<!-- render:NAME -->`` … ``<!-- /render:NAME -->`` in README.md or docs/*.md; its
text is ``bench/templates/TEMPLATE.py``'s ``render(record)`` of docs/data/NAME.json (TEMPLATE
is the record's ``template``; ``render:NAME:TEMPLATE`` … ``/render:NAME:TEMPLATE`` gives the
same data another text, e.g. a short table for the README), then one line saying which data
file it is and how,
when, where and on which commit it was measured. A bench writes its data with
``results.Run`` and its ``command`` reruns it; the same command may write several files
(it runs once).
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

from provenance import ROOT

DATA = ROOT / "docs" / "data"
# <!-- render:NAME --> or <!-- render:NAME:TEMPLATE --> (another text of the same data)
# its text (group 3) is whole lines, each ending in a newline, or nothing
BLOCK = re.compile(
    r"(<!-- render:([\w.-]+(?::[\w.-]+)?) -->\n)((?:.*?\n)??)(<!-- /render:\2 -->)", re.S
)


class RenderError(Exception):
    """A block that cannot be rendered: its data or template is missing or broken."""


def documents(root: Path = ROOT) -> list[Path]:
    """The files that may hold rendered blocks: README.md and docs/*.md."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def load(name: str, data: Path = DATA) -> dict:
    path = data / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise RenderError(f"{path}: no data for block '{name}'; run its bench") from None
    except json.JSONDecodeError as e:
        raise RenderError(f"{path}: not JSON ({e}); rerun its bench") from None


def provenance(record: dict) -> str:
    """The line under every block: data file, command, date, machine, load, commit."""
    m, load_ = record["machine"], record["load"]
    changed = record.get("changed") or []
    code = f"commit {record['commit'][:10]}"
    if changed:
        code += f" + uncommitted changes to {', '.join(changed)}"
    if record.get("commit_end"):
        code += f" (HEAD was {record['commit_end'][:10]} at the end)"
    return (
        f"<sub>Data `docs/data/{record['name']}.json`: `{record['command']}` on "
        f"{record['date']}, {m['cpu']}, {m['cores']} cores, load average {load_['start']} at "
        f"the start, {load_['end']} at the end, {record['wall_s']:.0f} s wall, {code}.</sub>"
    )


def block_text(key: str, data: Path = DATA) -> str:
    """What the block ``NAME[:TEMPLATE]`` holds: the template's text of docs/data/NAME.json
    (by default the template the record names), then its provenance."""
    name, _, template = key.partition(":")
    record = load(name, data)
    template = template or record.get("template", name)
    try:
        module = importlib.import_module(f"templates.{template}")
    except ModuleNotFoundError:
        raise RenderError(
            f"{data / name}.json: template '{template}' not found (bench/templates/{template}.py)"
        ) from None
    try:
        text = module.render(record).rstrip()
    except (KeyError, TypeError, ValueError) as e:
        raise RenderError(
            f"{data / name}.json does not fit template '{template}' ({type(e).__name__}: {e}); "
            "rerun its bench"
        ) from None
    return f"{text}\n\n{provenance(record)}\n"


def render_text(text: str, data: Path = DATA) -> str:
    """``text`` with every rendered block replaced by what its data says."""
    return BLOCK.sub(lambda m: m[1] + block_text(m[2], data) + m[4], text)


def block_names(text: str) -> list[str]:
    return [m[2] for m in BLOCK.finditer(text)]


def block_names_same(old: str, new: str) -> set[str]:
    """The blocks whose text is the same in ``old`` and ``new``."""
    before = {m[2]: m[3] for m in BLOCK.finditer(old)}
    return {m[2] for m in BLOCK.finditer(new) if before.get(m[2]) == m[3]}


def stale(root: Path = ROOT, data: Path = DATA) -> list[str]:
    """``FILE: block NAME`` for every block whose text is not its data's (empty: all fresh)."""
    out = []
    for doc in documents(root):
        text = doc.read_text()
        for m in BLOCK.finditer(text):
            if m[3] != block_text(m[2], data):
                out.append(f"{doc.relative_to(root)}: block {m[2]}")
    return out


def rerun(names: list[str], data: Path = DATA) -> int:
    """Run the commands that wrote these data files (each once); the number that failed."""
    commands = dict.fromkeys(load(n.partition(":")[0], data)["command"] for n in names)
    failed = 0
    for command in commands:
        argv = shlex.split(command)
        if argv[0] == "python":
            argv[0] = sys.executable
        print(f"$ {command}", flush=True)
        if subprocess.run(argv, cwd=ROOT, check=False).returncode != 0:
            print(f"FAILED: {command}", file=sys.stderr)
            failed += 1
    return failed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="only say which blocks are stale")
    p.add_argument("--run", nargs="*", metavar="NAME", help="rerun these benches first")
    args = p.parse_args(argv)
    try:
        failed = 0
        if args.run is not None:
            failed = rerun(args.run or sorted(f.stem for f in DATA.glob("*.json")))
        if args.check:
            old = stale()
            print("\n".join(old) or "every rendered block is its data")
            return 1 if old else 0
        for doc in documents():
            text = doc.read_text()
            new = render_text(text)
            if new != text:
                changed = [k for k in block_names(text) if k not in block_names_same(text, new)]
                doc.write_text(new)
                print(f"rendered {doc.relative_to(ROOT)}: {', '.join(changed)}")
    except RenderError as e:
        print(f"render: {e}", file=sys.stderr)
        return 2
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
