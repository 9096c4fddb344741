"""The ``imubench`` command line (typer). One module per command group; this module assembles them."""

from __future__ import annotations

import os
import sys

import typer

from imubench.cli.app import app


def _load_commands() -> None:
    # Imported for their @app.command side effects; each module owns one command group.
    from imubench.cli import board, data, estimators_cmd, home, pose, run, study, train  # noqa: F401


_load_commands()


def main() -> None:
    """Console entry point: an :class:`~imubench.errors.ImubenchError` (anything the user can cause) becomes
    one line on stderr and exit code 2; any other exception is a bug and keeps its traceback."""
    from imubench.errors import ImubenchError
    from imubench.io import install_stop_handler, raise_if_stopped

    # A stopped generation once left a 427 MB .h5.tmp behind; a stop now unwinds and removes it.
    install_stop_handler()
    try:
        app()
    except ImubenchError as err:
        if os.environ.get("IMUBENCH_DEBUG"):
            raise
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    finally:
        raise_if_stopped()  # typer ends with sys.exit(0); a stopped command exits 143 whatever happened on the way


__all__ = ["app", "main"]
