"""``imubench estimators``: the registry as a table."""

from __future__ import annotations

import typer

from imubench.cli import app
from imubench.cli._common import FORMAT_OPTION, Format, emit_json, table
from imubench.estimators import list_estimators


@app.command()
def estimators(
    family: str | None = typer.Option(None, help="only this family: classical, nn, hybrid, peer, user"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """List registered estimators with version, family, defaults and reference."""
    rows = []
    for est in list_estimators(family):
        try:
            defaults = est.default_params()
        except Exception as err:  # noqa: BLE001 - a broken plugin is listed, not fatal
            defaults = {"error": str(err)}
        rows.append({**est.as_dict(), "params": defaults})
    if fmt is Format.json:
        emit_json(rows)
        return
    typer.echo(
        table(
            [
                {
                    "name": r["name"],
                    "version": r["version"],
                    "family": r["family"],
                    "parameters": ", ".join(f"{k}={v}" for k, v in r["params"].items()),
                    "reference": r["reference"],
                }
                for r in rows
            ]
        )
    )
