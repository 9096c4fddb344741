"""The ``imubench`` command line (typer). One module per command group; this module assembles them."""

from __future__ import annotations

import os
import signal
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

    # A stop request (SIGTERM: a scheduler, `timeout`, `kill`) unwinds like Ctrl-C, so every atomic write removes
    # its partial file (a stopped generation left a 427 MB .h5.tmp) and every lock is released.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        app()
    except ImubenchError as err:
        if os.environ.get("IMUBENCH_DEBUG"):
            raise
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)


__all__ = ["app", "main"]
