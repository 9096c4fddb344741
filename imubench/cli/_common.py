"""Shared pieces of the command line: output formats, table printing and error reporting."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from typing import Any

import typer
from tabulate import tabulate


class Format(StrEnum):
    """Output format of table-printing commands; ``json`` prints only JSON on stdout."""

    table = "table"
    json = "json"


FORMAT_OPTION = typer.Option(
    Format.table, "--format", "-f", help="table (human) or json (machine-readable, stdout only)"
)


def emit_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (the only thing printed with ``--format json``)."""
    typer.echo(json.dumps(obj, indent=2, sort_keys=False, default=_jsonable))


def _jsonable(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if hasattr(obj, "__fspath__"):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def table(rows: list[dict[str, Any]], headers: str | list[str] = "keys", floatfmt: str = ".2f",
          disable_numparse: bool = False) -> str:  # fmt: skip
    """A GitHub-style text table of ``rows`` (list of dicts)."""
    if not rows:
        return "(none)"
    return tabulate(rows, headers=headers, tablefmt="github", floatfmt=floatfmt, disable_numparse=disable_numparse)


def resolve_jobs(jobs: int) -> int:
    """A ``--jobs`` value: refused below 1, capped at the CPU count with a note (more processes than cores
    only slow every one of them down)."""
    from imubench.harness import resolve_jobs as resolve

    return resolve(jobs, note=info)


def info(msg: str) -> None:
    """Human progress/info message on stderr (never mixes into JSON on stdout)."""
    typer.echo(msg, err=True)


def fail(msg: str, code: int = 2) -> None:
    """Print an error on stderr and exit with ``code``."""
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def parse_params(items: list[str] | None) -> dict[str, str]:
    """``k=v`` pairs as text; the estimator reads each by its declared type (``imubench.estimators.parameters``:
    ``broad_compat=False`` is false, ``hidden=64`` an int, a value that does not parse a one-line error)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            fail(f"--param expects name=value, got {item!r}")
        out[key] = value
    return out


def parse_scale(value: str | None) -> float | str | None:
    """A scale option: a positive number or the name ``small``."""
    if value is None:
        return None
    if value == "small":
        return value
    try:
        s = float(value)
    except ValueError:
        fail(f"--scale must be a positive number or 'small', got {value!r}")
    if not s > 0:
        fail(f"--scale must be positive, got {value!r}")
    return s


def stderr_is_tty() -> bool:
    return sys.stderr.isatty()
