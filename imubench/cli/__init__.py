"""The ``imubench`` command line (typer). One module per command group; this module assembles them."""

from __future__ import annotations

import os
import sys

import typer

app = typer.Typer(
    name="imubench",
    help="Benchmark suite for full-body inertial (MARG) orientation estimation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _load_commands() -> None:
    # Imported for their @app.command side effects; each module owns one command group.
    from imubench.cli import board, data, estimators_cmd, run, study  # noqa: F401


_load_commands()


def main() -> None:
    """Console entry point: known errors become one clear line on stderr and exit code 2."""
    from imubench.data.format import DatasetFormatError
    from imubench.harness import EvaluationError, StreamMismatchError

    try:
        app()
    except (KeyError, ValueError, FileNotFoundError, DatasetFormatError, TypeError, EvaluationError,
            StreamMismatchError) as err:  # fmt: skip
        if os.environ.get("IMUBENCH_DEBUG"):
            raise
        msg = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
        typer.echo(f"error: {msg}", err=True)
        sys.exit(2)


__all__ = ["app", "main"]
