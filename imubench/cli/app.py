"""The ``imubench`` typer application that every command module registers its commands on (kept apart from the
package's ``__init__``, which imports those modules, so that no module imports its importer)."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="imubench",
    help="Benchmark suite for full-body inertial (MARG) orientation estimation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # usage errors print as plain lines, not a box
)

__all__ = ["app"]
