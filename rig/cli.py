"""The `rig` command line. Each subcommand lives in `rig/commands/<name>.py` and exposes
`register(app)`; heavy imports (numba, scipy, matplotlib) happen inside the command bodies so
that `rig --help` stays instant."""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

import click
import typer
from typer.core import TyperGroup

import rig.commands
from rig.commands._common import describe_error, fail, is_user_error


class RigGroup(TyperGroup):
    """The one place a user error of any command (a bad file, config or address) becomes one
    line on stderr and exit code 2 instead of a traceback; other exceptions are faults of the
    tool and keep theirs."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except Exception as error:
            if not is_user_error(error):
                raise
            fail(describe_error(error))

app = typer.Typer(
    name="rig",
    cls=RigGroup,
    help=(
        "Run, record, simulate and identify the coupled-pendulum parametric rig.\n\n"
        "A lab day on the simulated twins: `rig sim` (start twins), `rig upload`, `rig run`, "
        "`rig replay`, `rig info`, `rig export`, `rig analyze`, `rig identify`."
    ),
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    rich_markup_mode="markdown",
    add_completion=False,
)


def _register_commands() -> None:
    for module in sorted(pkgutil.iter_modules(rig.commands.__path__), key=lambda m: m.name):
        if module.name.startswith("_"):
            continue
        importlib.import_module(f"rig.commands.{module.name}").register(app)


_register_commands()


def main() -> None:
    app()


if __name__ == "__main__":
    main()
