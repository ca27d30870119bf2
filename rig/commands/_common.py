"""Helpers shared by the command modules: the one place user errors become one-line messages,
and the one check that no earlier output is overwritten without --force."""

from __future__ import annotations

import fnmatch
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape

console = Console(stderr=True)

EXIT_BAD_INPUT = 2
# The commands that drive the rig (`rig run`, `rig campaign`): refused before anything was
# done (2, as bad input), or stopped by a signal (128 + N, the data kept).
EXIT_REFUSED = EXIT_BAD_INPUT
EXIT_BY_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}

# A flag takes no value: an empty metavar keeps the help from showing one (`<bool>`).
FLAG = ""
# `--force` as every command that writes spells it.
Force = Annotated[
    bool, typer.Option("--force", metavar=FLAG, help="replace the output of an earlier run")
]


# The project's error types that mean the input (a recording, an instrument's address, the
# thermal budget) is not usable as given, rather than a fault of the tool, by module. An error
# of a type can only exist once its module is loaded, so they are looked up, not imported: a
# failing `rig info` does not wait for numba.
_PROJECT_ERRORS = (
    ("rig.recording.reader", "RecordingError"),
    ("rig.recording.recover", "RecoveryError"),
    ("drivers.interfaces", "InstrumentError"),
    ("rig.session.guardian", "GuardianError"),
    ("rig.session.thermal", "ThermalBudgetError"),
    ("rig.session.thermal", "SessionLockedError"),
    ("sim_devices.twin_rig", "TwinError"),
)


def _is_project_error(error: BaseException, module_name: str, name: str) -> bool:
    module = sys.modules.get(module_name)
    return module is not None and isinstance(error, getattr(module, name))


def is_user_error(error: BaseException) -> bool:
    """ValueError (ConfigError, WaveformError, pydantic's errors...), OSError (missing files,
    ports that cannot be opened, timeouts) and the project's own error types."""
    return isinstance(error, ValueError | OSError) or any(
        _is_project_error(error, module_name, name) for module_name, name in _PROJECT_ERRORS
    )


def describe_error(error: BaseException) -> str:
    """The error's message on one line (a config error keeps its line per bad field), with an
    OSError put as `file: what is wrong`."""
    if isinstance(error, OSError) and error.strerror and error.filename is not None:
        return f"{error.filename}: {error.strerror[0].lower()}{error.strerror[1:]}"
    text = str(error) or type(error).__name__
    if _is_project_error(error, "rig.config.loading", "ConfigError"):
        return text
    return " ".join(text.split())  # e.g. a library's reason that spans lines


def say(message: str, style: str | None = None, label: str | None = None) -> None:
    """Print a message to stderr as it is: brackets in it (units such as [kg]) are text, not
    markup; `label` goes first in `style`."""
    text = escape(message)
    if label is not None:
        text = f"[{style}]{escape(label)}:[/] {text}" if style else f"{escape(label)}: {text}"
    elif style:
        text = f"[{style}]{text}[/]"
    console.print(text, soft_wrap=True, highlight=False)


def fail(message: str, code: int = EXIT_BAD_INPUT, label: str = "error") -> NoReturn:
    """Say what is wrong in one message and leave with `code` (2: bad input)."""
    say(message, "bold red", label)
    raise typer.Exit(code)


def refuse_existing_file(path: Path, force: bool) -> None:
    """Refuse to replace an existing file unless `force`; checked before the work, so a
    long run does not end in a refusal. The writer then replaces the old file only once the
    new one is complete."""
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory; name the file to write")
    if path.exists() and not force:
        raise FileExistsError(f"{path} already exists; choose another name or add --force")


def refuse_existing_outputs(directory: Path, patterns: Iterable[str], force: bool) -> None:
    """Refuse to write into `directory` if it holds files this command writes (names matching
    `patterns`), unless `force`: they are an earlier run's output."""
    if directory.exists() and not directory.is_dir():
        raise NotADirectoryError(f"{directory} is a file; the output is a folder")
    if force or not directory.is_dir():
        return
    patterns = tuple(patterns)
    earlier = sorted(
        entry.name for entry in directory.iterdir()
        if any(fnmatch.fnmatch(entry.name, pattern) for pattern in patterns)
    )
    if earlier:
        more = f" and {len(earlier) - 4} more" if len(earlier) > 4 else ""
        shown = ", ".join(earlier[:4]) + more
        raise FileExistsError(
            f"{directory} already holds {shown} from an earlier run; choose another folder "
            "or add --force to replace them"
        )
