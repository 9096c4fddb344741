"""``imubench estimators``: the registry as a table."""

from __future__ import annotations

import typer

from imubench.cli._common import FORMAT_OPTION, Format, emit_json, table
from imubench.cli.app import app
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
        rows.append({**est.to_dict(), "params": defaults})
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
                    "parameters": ", ".join(f"{k}={_value(v)}" for k, v in r["params"].items()),
                    "reference": r["reference"],
                }
                for r in rows
            ],
            disable_numparse=True,  # versions are names ("1.0", "2"), not numbers to reformat as 1.00
        )
    )


def _value(v: object) -> str:
    """A default as a user would type it: the shortest text that reads back as the same float (0.64, not
    0.6400000000000001: 0.8² computed in the source)."""
    if isinstance(v, float):
        text = f"{v:.12g}"
        return text + ".0" if text.lstrip("-").isdigit() else text
    return str(v)


@app.command()
def check(
    estimator: str = typer.Argument(..., help="registered estimator name, module:Class or path/to/file.py:Class"),
    dataset: str | None = typer.Option(None, "--dataset", "-d", help="dataset to check on (default: built-in)"),
    param: list[str] = typer.Option(None, "--param", "-p", help="estimator parameter name=value (repeatable)"),
    fmt: Format = FORMAT_OPTION,
) -> None:
    """Run the conformance suite (shape, unit norm, estimate == step, causality, determinism, no leaks)."""
    from imubench.cli._common import parse_params
    from imubench.estimators import make_estimator
    from imubench.estimators.checks import check_estimator

    report = check_estimator(make_estimator(estimator, **parse_params(param)), dataset, raise_on_failure=False)
    if fmt is Format.json:
        emit_json(report.to_dict())
    else:
        typer.echo(str(report))
    if not report.passed:
        raise typer.Exit(1)
