"""Number formats the templates share (a missing figure prints as a dash)."""

from __future__ import annotations

import math
import textwrap


def num(x: float | None, digits: int = 2) -> str:
    """``x`` with ``digits`` decimals, ``—`` when not measured."""
    return "—" if x is None else f"{x:.{digits}f}"


def sig(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures, ``–`` when not measured."""
    return "–" if x is None else f"{x:.{digits}g}"


def mm(x: float | None) -> str:
    """Metres as millimetres, one decimal."""
    return "—" if x is None else f"{x * 1000:.1f}"


def yes(flag: bool | None) -> str:
    return "—" if flag is None else ("yes" if flag else "**no**")


def diverged(flag: bool) -> str:
    return "**yes**" if flag else "no"


def rms(row: dict) -> float:
    """A run's RMS image error, infinite when it diverged or never settled."""
    v = row["image_error_rms_px"]
    return math.inf if row["diverged"] or v is None else v


def fill(text: str) -> str:
    """A paragraph wrapped at 96 columns (inline code kept whole)."""
    return textwrap.fill(" ".join(text.split()), 96, break_on_hyphens=False, break_long_words=False)
