"""Small helpers shared by the commands: errors on stderr with the right exit code, JSON out."""

from __future__ import annotations

import json
import math
import sys
from typing import Any, NoReturn

import typer

EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


def fail(message: str, *, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print ``message`` on stderr as ``study-app: error: ...`` and exit with ``code``."""
    typer.echo(f"study-app: error: {message}", err=True)
    raise typer.Exit(code)


def _finite(value: Any) -> Any:
    """NaN and infinity are not JSON (a statistic that is undefined, e.g. with N = 2): null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def print_json(payload: Any) -> None:
    """One JSON document on stdout, nothing else (undefined numbers as null)."""
    sys.stdout.write(json.dumps(_finite(payload), ensure_ascii=False, allow_nan=False) + "\n")
