"""Rendering the dashboard's Jinja2 templates with what every page needs.

Every page gets the logged-in user, the CSRF token for its forms, the blind-mode switch and
flash messages; templates live in ``study_app/web/templates/dashboard``.
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from study_app.api._blind import blind_forced, is_blind

TEMPLATES_DIR = Path(__file__).resolve().parent.parent / "web" / "templates"
templates = Jinja2Templates(directory=TEMPLATES_DIR)


def _when(value: datetime | None) -> str:
    """A timestamp as the experimenter reads it: ``2026-12-12 14:03:07`` (UTC)."""
    if value is None:
        return ""
    return value.strftime("%Y-%m-%d %H:%M:%S")


templates.env.filters["when"] = _when

_UNITS = {"m": "m", "s": "s", "mps": "m/s", "deg": "degrees", "rad": "rad", "hz": "Hz"}
_WORDS = {"min": "minimum", "max": "maximum", "t": "time", "avg": "average", "n": "number of"}


def metric_label(name: str) -> str:
    """A metric's name as a page says it: ``min_clearance_m`` -> ``minimum clearance (m)``."""
    parts = name.split("_")
    unit = _UNITS.get(parts[-1]) if len(parts) > 1 else None
    if unit:
        parts = parts[:-1]
    text = " ".join(_WORDS.get(p, p) for p in parts).replace("time cross", "t_cross")
    return f"{text} ({unit})" if unit else text


templates.env.filters["metric_label"] = metric_label


def _kept(form: Any) -> dict[str, dict[str, str]]:
    if isinstance(form, dict) and isinstance(form.get("values"), dict):
        return {str(form.get("name")): {str(k): str(v) for k, v in form["values"].items()}}
    return {}


def flash(request: Request, message: str, *, kind: str = "info") -> None:
    """Show ``message`` on the next page rendered for this browser."""
    messages = list(request.session.get("flash", []))
    messages.append({"kind": kind, "text": message})
    request.session["flash"] = messages[-5:]


def keep_form(request: Request, name: str, values: dict[str, str]) -> None:
    """Keep what was typed into a refused form, for the page it goes back to."""
    request.session["kept_form"] = {"name": name, "values": values}


def render(
    request: Request, name: str, context: dict[str, Any], *, status_code: int = 200
) -> HTMLResponse:
    """Render ``dashboard/<name>`` with the user, CSRF token, blind mode and flash messages."""
    session = request.session
    full = {
        "user": getattr(request.state, "user", None),
        "csrf_token": session.get("csrf", ""),
        "blind": is_blind(request),
        "blind_forced": blind_forced(request),
        "flashes": session.pop("flash", []),
        "kept": _kept(session.pop("kept_form", None)),
        **context,
    }
    response = templates.TemplateResponse(
        request,
        f"dashboard/{name}",
        full,
        status_code=status_code,
        headers={"Cache-Control": "no-store"},
    )
    return response
