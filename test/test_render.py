"""Figures cannot drift: every rendered block of README.md and docs/*.md is what
`python bench/render.py` makes of its data (docs/data/*.json), no figure with a unit is typed by
hand outside one, and every commit the docs cite is in the history.

Each check is also run on a fixture that must fail: a changed digit inside a block, a figure
typed outside one, a commit that does not exist."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

import render  # noqa: E402  (bench/ is not a package)

# a number (or a range of two), then a unit a measurement is given in; or a measure named
# before its number. A number right after a "/" is a formula's denominator (b·coth(bh/2m)).
_NUM = r"[−+-]?\d+(?:\.\d+)?(?:e[−-]?\d+)?"
_UNIT = (
    r"pixels?|(?:milli|micro)?seconds?|minutes?|hours?|(?:centi|milli)?met(?:re|er)s?|degrees?"
    r"|radians?|percent|newton metres?|times real time"
    r"|px/s²|px/s|px|ms|µs|μs|us|ns|min|s|kHz|MHz|Hz|fps|frames/s|rad/s|rad|deg|°|m/s²|m/s|km|cm"
    r"|mm|N\s?m|N·m|Nm|N|m|kg|g|%|×|x|KiB|MiB|GiB|kB|MB|GB"
)
FIGURE = re.compile(
    rf"(?<![\w./]){_NUM}(?:\s*(?:[–-]|to)\s*{_NUM})?\s?(?:{_UNIT})(?![\w/²])"
    rf"|\b(?:RTF|real-time factor|load average|factor of)\s+{_NUM}"
)

# Figures with a unit that are settings, not measurements: a default, a test's input, a
# physical constant of the model. Each entry is the exact text around the figure in that file;
# a figure outside a rendered block must lie inside one of its file's entries, and every entry
# must occur exactly once there (so the list cannot outlive its text, nor cover a second place).
# A measurement goes to a bench's data.
SETTINGS: dict[str, tuple[str, ...]] = {
    "README.md": (
        "(default: 0.45 m along the optical axis",
        "s_y = ẏ + λ Δy, at 100 Hz.",
        "at 100 Hz a pure sgn chatters",
        "ε = 0.02 rad/s",
        "(pinocchio plant at 1 kHz, controller at 100 Hz)",
        "(25 Hz by default)",
        "at most 1× and",
        "each physics step (1 kHz)",
        "with SIGSTOP for 0.3 s)",
        "(0.2 s)",
        "`joint_state_timeout` (0.1 s)",
        "(the bridge's `command_timeout` is 0.5 s)",
        "wall seconds (1 s)",
        "(section *Accuracy per arm*, 0.5× cell)",
        "run the loop at 1× the bridge",
        "so a 4e-5 kg m² wrist is controlled",
        "in fragments of 64 kB",
    ),
    "docs/demo.md": (
        "# 12 s circle",
        "wall clock (<= 1x)",
        "wall clock at ≤ 1× on sim time",
        "the demo waits (≤ 2 s)",
        "SIGKILL after 10 s",
    ),
    "docs/sim_bridge.md": (
        "holds them still over 2 s",
        "critically damped at ω = 2π·5 rad/s",
        "`physics_rate` (1 kHz default)",
        "the control period (10 ms default:",
        "I_a = J_r N² (0.01 kg m² per",
        "b = 0.02 N m s/rad",
        "from q = (0.05, 0.2, −0.3) over 0.5 s",
        "semi-implicit Euler at 1 ms | below 1e-9 rad |",
        "RK4 at 0.1 ms",
        "| below 2e-3 rad |",
        "| above 0.05 rad |",
        "Scene: a 4 m x 4 m room, 2.5 m high",
        "tiles (8 cm)",
        "(radius 0.01 m,",
        "depths 0.25–0.8 m",
        "within the tolerance of 0.5 px",
        "tolerance of 0.15 px, areas within the tolerance of 1 %",
        "`exposure`, 4 ms by default",
        "`lockstep_timeout` (1 s wall)",
        "clock at ≤ 1×",
        "past 50 ms behind",
        "`command_timeout` (0.5 s)",
        "at 1×. `/diagnostics`",
        "SIGSTOPped for 0.3 s",
        "0.25–0.6 s slipped",
        "the stamps jump by 0.3 s",
        "with 5 ms the joint states",
        "stepped 5 ms with the previous",
        "(and 0.5 s wall,",
        "A 768 kB frame at 100 frames/s",
        "default 512 kB shared-memory",
        "(16 MB segment)",
    ),
}


def outside_blocks(text: str) -> str:
    """``text`` without its rendered blocks and `vtrack params`' tables (both generated and
    compared with their source by tests); line breaks kept, so line numbers stay."""

    def blank(m: re.Match) -> str:
        return "\n" * m[0].count("\n")

    text = render.BLOCK.sub(blank, text)
    return re.sub(r"<!-- params:(\w+) -->.*?<!-- /params:\1 -->", blank, text, flags=re.S)


def typed_figures(text: str, allowed: tuple[str, ...] = ()) -> list[str]:
    """``LINE: figure`` for every figure with a unit outside the blocks and the allowed text."""
    text = outside_blocks(text)
    spans = [(m.start(), m.end()) for a in allowed for m in re.finditer(re.escape(a), text, re.S)]
    return [
        f"{text.count(chr(10), 0, m.start()) + 1}: {m[0]!r}"
        for m in FIGURE.finditer(text)
        if not any(a <= m.start() and m.end() <= b for a, b in spans)
    ]


# a hexadecimal word of 7-40 digits with a letter and a digit; one of decimal digits only
# (a short hash may be) counts when "commit" names it, since docs are full of plain numbers
HEX = re.compile(r"(?<![\w/.-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}(?![\w/-])")
DECIMAL_HASH = re.compile(r"\bcommits? (\d{7,40})(?![\w/.-])")


def cited_commits(text: str) -> set[str]:
    """Every commit hash ``text`` cites."""
    return set(HEX.findall(text)) | set(DECIMAL_HASH.findall(text))


def missing_commits(commits: set[str], repo: Path = ROOT) -> list[str]:
    """Those of ``commits`` that are not commits of ``repo``'s history."""
    out = []
    for c in sorted(commits):
        ok = subprocess.run(
            ["git", "cat-file", "-e", f"{c}^{{commit}}"], cwd=repo, capture_output=True
        )
        if ok.returncode != 0:
            out.append(c)
    return out


def full_history() -> None:
    """Skip unless ROOT is a git checkout with its whole history."""
    probe = subprocess.run(
        ["git", "rev-parse", "--is-shallow-repository"], cwd=ROOT, capture_output=True, text=True
    )
    if probe.returncode != 0:
        pytest.skip("not a git checkout: no history to find the cited commits in")
    if probe.stdout.strip() == "true":
        pytest.skip("shallow clone: cited commits may be older than its history")


def all_texts() -> dict[str, str]:
    """README.md, docs/*.md and the data files, by path relative to the repository."""
    files = [*render.documents(), *sorted(render.DATA.glob("*.json"))]
    return {str(f.relative_to(ROOT)): f.read_text() for f in files}


# ------------------------------------------------------------------------ on the repository
def test_every_rendered_block_is_its_data():
    assert render.stale() == [], "run: python bench/render.py"


def test_every_data_file_is_rendered_somewhere():
    shown = {
        k.partition(":")[0] for d in render.documents() for k in render.block_names(d.read_text())
    }
    unshown = sorted(f.stem for f in render.DATA.glob("*.json") if f.stem not in shown)
    assert not unshown, f"docs/data files no block renders: {unshown}"


def test_no_figure_with_a_unit_is_typed_outside_a_rendered_block():
    found = {
        name: typed_figures(text, SETTINGS.get(name, ()))
        for name, text in all_texts().items()
        if name.endswith(".md")
    }
    found = {k: v for k, v in found.items() if v}
    assert not found, f"measured figures typed by hand (put them in a bench's data): {found}"


def test_every_setting_allowance_occurs_once():
    """An allowance covers one place: gone, it is stale; twice, it could cover a measurement
    typed with the same words elsewhere."""
    texts = {name: outside_blocks(text) for name, text in all_texts().items()}
    wrong = [
        (f, a, texts[f].count(a)) for f, allowed in SETTINGS.items() for a in allowed
        if texts[f].count(a) != 1
    ]  # fmt: skip
    assert not wrong, f"allowances not found exactly once (file, text, count): {wrong}"


def test_every_cited_commit_is_in_the_history():
    full_history()
    cited = {c for text in all_texts().values() for c in cited_commits(text)}
    assert cited, "no commit cited at all: the data files name theirs"
    assert missing_commits(cited) == []


# ---------------------------------------------------------- each check catches its fault
@pytest.fixture
def copy(tmp_path: Path) -> Path:
    """README.md, docs/*.md and docs/data/ copied into a scratch repository layout."""
    (tmp_path / "docs").mkdir()
    for doc in render.documents():
        shutil.copy(doc, tmp_path / doc.relative_to(ROOT))
    shutil.copytree(render.DATA, tmp_path / "docs" / "data")
    return tmp_path


def test_a_changed_digit_inside_a_block_is_caught(copy: Path):
    readme = copy / "README.md"
    text = readme.read_text()
    m = next(render.BLOCK.finditer(text))
    digit = re.search(r"\d", m[3])
    assert digit
    at = m.start(3) + digit.start()
    readme.write_text(text[:at] + str((int(text[at]) + 1) % 10) + text[at + 1 :])
    assert render.stale(copy, copy / "docs" / "data") == [f"README.md: block {m[2]}"]


def test_a_changed_datum_is_caught(copy: Path):
    """The other way round: the data changes (a rerun), the block does not."""
    name = render.block_names((copy / "README.md").read_text())[0].partition(":")[0]
    path = copy / "docs" / "data" / f"{name}.json"
    record = json.loads(path.read_text())
    record["date"] = "2000-01-01 00:00 UTC"
    path.write_text(json.dumps(record))
    assert any(name in s for s in render.stale(copy, copy / "docs" / "data"))


def test_a_block_without_data_is_an_error_naming_it(copy: Path):
    readme = copy / "README.md"
    readme.write_text(
        readme.read_text() + "\n<!-- render:nothing -->\n0.1 px\n<!-- /render:nothing -->\n"
    )
    with pytest.raises(render.RenderError, match=r"nothing\.json: no data for block 'nothing'"):
        render.stale(copy, copy / "docs" / "data")


@pytest.mark.parametrize(
    "typed",
    [
        "tracks to 0.001 px RMS",
        "at 50x real time",
        "21.6× on CPU",
        "90 µs a step",
        "90 μs (Greek mu)",
        "a peak of 0.45 N m",
        "RTF 1.50",
        "real-time factor 2",
        "CPU 35 %",
        "a drift of 1e-9 rad",
        "settles in 0.3 s",
        "0.63–0.73× real time",
        "the camera 0.47\nm above",
        "an error of 0.2 pixels",
        "in 3 seconds",
        "at 2.5 times real time",
    ],
)
def test_a_figure_typed_outside_a_block_is_caught(typed: str):
    readme = (ROOT / "README.md").read_text()
    before = typed_figures(readme, SETTINGS["README.md"])
    after = typed_figures(f"{readme}\nIt now {typed}.\n", SETTINGS["README.md"])
    assert len(after) == len(before) + 1, after[len(before) :]


def test_a_figure_in_an_unrendered_block_is_caught():
    """Only render blocks are exempt: a marker pair of another kind hides nothing."""
    text = "<!-- mine:start -->\n0.001 px RMS at 50x real time\n<!-- mine:end -->\n"
    assert len(typed_figures(text)) == 2


def test_an_allowance_covers_only_its_own_text():
    allowed = ("ε = 0.02 rad/s",)
    assert typed_figures("sat(q̇_r/ε), ε = 0.02 rad/s;", allowed) == []
    assert len(typed_figures("ε = 0.02 rad/s, the error 0.02 rad", allowed)) == 1


def test_a_commit_that_does_not_exist_is_caught():
    full_history()
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    text = f"measured on commit {head}, and on commit f4d878a (run 0.1464803, 1201 messages)"
    cited = cited_commits(text + ", commit 1234567")
    assert cited == {head, "f4d878a", "1234567"}
    assert missing_commits(cited) == ["1234567", "f4d878a"]


def test_a_bench_run_records_what_the_provenance_line_needs(tmp_path: Path):
    import numpy as np
    from results import Run

    run = Run("probe", template="accuracy", command="python bench/probe.py --x 1")
    path = run.write({"a": np.float64(1.5), "b": float("nan"), "c": np.arange(2)}, tmp_path)
    record = json.loads(path.read_text())
    assert record["data"] == {"a": 1.5, "b": None, "c": [0, 1]}  # NaN: not measured
    assert record["name"] == "probe" and record["template"] == "accuracy"
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode == 0:
        assert record["commit"] == head.stdout.strip()
    line = render.provenance(record)
    assert "`docs/data/probe.json`" in line and "`python bench/probe.py --x 1`" in line
    assert record["date"] in line and f"commit {record['commit'][:10]}" in line
