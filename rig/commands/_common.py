"""Helpers shared by the command modules: turning config errors into clean CLI failures."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import typer
from rich.console import Console

from rig.config.loading import ConfigError

console = Console(stderr=True)


@contextmanager
def user_errors() -> Iterator[None]:
    """Show expected user mistakes (bad config, missing file) as one red line, exit code 2."""
    try:
        yield
    except (ConfigError, FileNotFoundError, FileExistsError, ValueError) as error:
        console.print(f"[bold red]error:[/] {error}")
        raise typer.Exit(code=2) from error
