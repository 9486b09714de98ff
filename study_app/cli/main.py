"""Entry point of the ``study-app`` console script: collects the commands of this package.

Every error reads the same, ``study-app: error: ...`` on stderr (exit 2 for bad input, 1 for a
failure); help is plain text wrapped to the terminal's width; ``--version`` prints the version.
"""

from __future__ import annotations

import importlib
import pkgutil
import shutil
import sys

import typer

try:  # recent Typer carries its own copy of click; its errors are of that copy's types
    from typer._click import exceptions as click_errors
except ImportError:  # pragma: no cover - older Typer on the real click
    from click import exceptions as click_errors  # type: ignore[no-redef]

import study_app.cli as cli_package
from study_app import __version__
from study_app.cli._common import EXIT_BAD_INPUT, EXIT_FAILURE

app = typer.Typer(
    name="study-app",
    help=(
        "Run HRI studies of social robot navigation: serve the study app, simulate the "
        "step-slide-rotate robot, schedule counterbalanced sessions, analyse the results."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain click output: one error style with our own messages, no boxes.
    rich_markup_mode=None,
    # Wrap help at the terminal's width, not at 80 columns (click's default cap).
    context_settings={"max_content_width": max(80, shutil.get_terminal_size().columns)},
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"study-app {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the version and exit.",
    ),
) -> None:
    """Run HRI studies of social robot navigation: serve the study app, simulate the
    step-slide-rotate robot, schedule counterbalanced sessions, analyse the results."""


def _register_commands() -> None:
    for module_info in sorted(pkgutil.iter_modules(cli_package.__path__), key=lambda m: m.name):
        if module_info.name == "main" or module_info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{cli_package.__name__}.{module_info.name}")
        module.register(app)


_register_commands()


def main(argv: list[str] | None = None) -> int:
    """Run the command line; the exit code (0 ok, 1 failure, 2 bad input)."""
    command = typer.main.get_command(app)
    try:
        result = command.main(args=argv, prog_name="study-app", standalone_mode=False)
    except click_errors.UsageError as error:
        if type(error).__name__ == "NoArgsIsHelpError":  # bare `study-app` (or a group)
            typer.echo(error.format_message())
            return 0
        where = error.ctx.command_path if error.ctx is not None else "study-app"
        typer.echo(f"study-app: error: {error.format_message()}", err=True)
        typer.echo(f"(see '{where} --help')", err=True)
        return EXIT_BAD_INPUT
    except click_errors.ClickException as error:
        typer.echo(f"study-app: error: {error.format_message()}", err=True)
        return error.exit_code
    except typer.Abort:
        typer.echo("study-app: aborted", err=True)
        return EXIT_FAILURE
    return result if isinstance(result, int) else 0


def run() -> None:
    """The console script."""
    sys.exit(main())


if __name__ == "__main__":
    run()
