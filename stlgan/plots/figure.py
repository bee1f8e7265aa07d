"""What every figure shares: matplotlib on the Agg backend, the colours, the panel grid, the
formula written under the panels, and atomic saving in a format chosen by the file's suffix."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from stlgan.artifacts import atomic_open
from stlgan.errors import StlganError
from stlgan.formula import to_string
from stlgan.formula.ast import And, Formula

__all__ = [
    "EXPERT_COLOUR",
    "FORMATS",
    "MAX_FORMULA_LINES",
    "NEGATIVE_COLOUR",
    "OTHER_COLOUR",
    "POLICY_COLOUR",
    "check_figure_path",
    "finish",
    "formula_lines",
    "grid_shape",
    "pyplot",
    "save",
]

FORMATS = (".png", ".pdf", ".svg")
EXPERT_COLOUR = "tab:green"
POLICY_COLOUR = "tab:blue"
OTHER_COLOUR = "tab:orange"
NEGATIVE_COLOUR = "tab:purple"


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed); a clear error without matplotlib."""
    try:  # the optional plot extra, loaded only to draw
        import matplotlib
    except ImportError as exc:
        raise StlganError("plotting needs matplotlib: pip install stlgan[plot]") from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # after choosing the backend

    return plt


def check_figure_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if it ends in a supported figure format, else a clear :class:`StlganError`."""
    target = Path(path)
    if target.suffix.lower() not in FORMATS:
        raise StlganError(
            f"{target}: unsupported figure format {target.suffix!r}; use one of {', '.join(FORMATS)}"
        )
    return target


def grid_shape(panels: int, max_cols: int = 4) -> tuple[int, int]:
    """``(rows, cols)`` for ``panels`` panels: the fewest empty cells, then the squarest grid.

    4 panels → 2 × 2, 6 → 2 × 3, 5 → 2 × 3, 3 → 1 × 3, 1 → 1 × 1.
    """
    panels = max(panels, 1)
    if panels <= 3:
        return 1, panels
    best: tuple[int, int, int] | None = None  # (empty cells, rows - cols spread, cols)
    for cols in range(2, max_cols + 1):
        rows = math.ceil(panels / cols)
        key = (rows * cols - panels, abs(rows - cols), -cols)
        if best is None or key < best:
            best = key
    assert best is not None
    cols = -best[2]
    return math.ceil(panels / cols), cols


#: Formula lines drawn under a figure at most (the rest is summarised).
MAX_FORMULA_LINES = 8


def formula_lines(formula: Formula, width: int) -> list[str]:
    """The formula in unicode, wrapped between top-level conjuncts into lines of ~``width`` characters."""
    parts = (
        [to_string(p, "unicode") for p in formula.operands]
        if isinstance(formula, And)
        else [to_string(formula, "unicode")]
    )
    lines: list[str] = []
    for k, part in enumerate(parts):
        piece = part if k == len(parts) - 1 else part + " ∧"
        if lines and len(lines[-1]) + 1 + len(piece) <= width:
            lines[-1] += " " + piece
        else:
            lines.append(piece)
    if len(lines) > MAX_FORMULA_LINES:
        shown = lines[: MAX_FORMULA_LINES - 1]
        rest = sum(line.count(" ∧") + (0 if line.endswith(" ∧") else 1) for line in lines[len(shown) :])
        shown.append(f"… and {rest} more conjuncts")
        lines = shown
    return lines


def finish(
    fig: Any, title: str | None, summary: str | None, formula: Formula | None, formula_label: str = "formula"
) -> None:
    """Title and summary above the panels, the wrapped formula below; panels laid out in between."""
    width_in, height_in = fig.get_size_inches()
    line_in = 0.19  # one line of 8–9 pt text with its leading
    header = [t for t in (title, summary) if t]
    footer = formula_lines(formula, int(width_in * 15)) if formula is not None else []
    top_in = (0.35 if title else 0.0) + (0.25 if summary else 0.0) + (0.05 if header else 0.0)
    bottom_in = (len(footer) + 1) * line_in + 0.1 if footer else 0.0
    fig.set_size_inches(width_in, height_in + top_in + bottom_in)
    total = height_in + top_in + bottom_in
    y = 1.0 - 0.08 / total
    if title:
        fig.text(0.5, y, title, ha="center", va="top", fontsize=12)
        y -= 0.35 / total
    if summary:
        fig.text(0.5, y, summary, ha="center", va="top", fontsize=9.5)
    if footer:
        fig.text(
            0.01,
            (bottom_in - 0.05) / total,
            f"{formula_label}:",
            ha="left",
            va="top",
            fontsize=8.5,
            weight="bold",
        )
        fig.text(
            0.01,
            (bottom_in - 0.05 - line_in) / total,
            "\n".join(footer),
            ha="left",
            va="top",
            fontsize=8,
            linespacing=1.3,
        )
    # h_pad: room between rows, so a title never touches the tick labels of the panel above
    fig.tight_layout(rect=(0.0, bottom_in / total, 1.0, 1.0 - top_in / total), h_pad=3.0)


def save(fig: Any, target: Path) -> Path:
    """Write ``fig`` atomically in the format of ``target``'s suffix, then free it."""
    with atomic_open(target, "wb") as handle:
        fig.savefig(handle, format=target.suffix.lower().lstrip("."), dpi=150)
    pyplot().close(fig)
    return target
