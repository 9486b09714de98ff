"""Small helpers shared by the commands: errors on stderr with the right exit code, JSON out."""

from __future__ import annotations

import json
import sys
from typing import Any, NoReturn

import typer

from study_app.json_values import json_safe

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


def fail(message: str, *, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``message`` on stderr as ``study-app: error: ...`` and exit with ``code``."""
    typer.echo(f"study-app: error: {message}", err=True)
    raise typer.Exit(code)


def print_json(payload: Any) -> None:
    """One JSON document on stdout, nothing else (undefined numbers as null)."""
    sys.stdout.write(json.dumps(json_safe(payload), ensure_ascii=False, allow_nan=False) + "\n")
