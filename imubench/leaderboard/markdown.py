"""The cells of the board's markdown tables: escaped text (:func:`md_cell`) and numbers (:func:`number_cell`), one
helper each for every table the board and the studies print."""

from __future__ import annotations

import re
from typing import Any


def md_cell(text: Any) -> str:
    """``text`` safe inside one Markdown table cell: no line breaks or control characters, ``|`` and the
    characters Markdown or HTML would interpret escaped. Every cell the renderers emit goes through it."""
    t = re.sub(r"[\x00-\x1f\x7f]+", " ", str(text))
    t = t.replace("\\", "\\\\").replace("|", "\\|").replace("`", "\\`")
    return t.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def number_cell(x: Any, digits: int = 2, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (and its sign with ``signed``); ``—`` when it is missing (None or not a
    number: a failed cell, a field a file lacks)."""
    if x is None or not isinstance(x, int | float):
        return "—"
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


__all__ = ["md_cell", "number_cell"]
