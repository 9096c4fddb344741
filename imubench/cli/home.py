"""``imubench home``: what the data home holds, how large each part is, and clearing a part on purpose."""

from __future__ import annotations

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, info, table
from imubench.cli.app import app
from imubench.paths import AREAS, area, area_usage, clear_area, data_home

CLEAR_HELP = f"delete this area (repeatable): {', '.join(AREAS)}"


def _size(n: int) -> str:
    """Bytes in decimal units: ``512 B``, ``3.0 kB``, ``1.9 GB``."""
    if n < 1000:
        return f"{n} B"
    for unit, scale in (("kB", 1e3), ("MB", 1e6)):
        if n < 1000 * scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n / 1e9:.1f} GB"


@app.command()
def home(
    clear: list[str] = typer.Option([], "--clear", help=CLEAR_HELP),
    yes: bool = typer.Option(False, "--yes", "-y", help="clear without asking"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """The data home ($IMUBENCH_HOME): each area's size and file count, and --clear AREA to delete one.

    Only `cache` is rebuilt without loss (it holds the jobs of runs not yet scored; finished jobs live in the
    results' predictions files); the other areas hold datasets, trained weights, study cells and results
    (predictions included) that take time or a download to make again.
    """
    root = data_home()
    chosen = {name: area(name) for name in clear}  # every name checked before anything is deleted
    for name, what in chosen.items():
        if not yes and not what.recomputable:
            typer.confirm(f"delete {root / name} ({what.holds})? It is not rebuilt without cost", abort=True)
        info(f"cleared {name}: {_size(clear_area(name))} freed")
    rows = area_usage()
    if fmt is Format.json:
        emit_json({"home": str(root), "areas": rows})
        return
    typer.echo(f"data home: {root}")
    typer.echo(table([{"area": r["name"], "size": _size(r["bytes"]), "files": r["files"],
                       "rebuilt without loss": "yes" if r["recomputable"] else "no", "holds": r["holds"]}
                      for r in rows], disable_numparse=True))  # fmt: skip
    typer.echo(f"total: {_size(sum(r['bytes'] for r in rows))}")
