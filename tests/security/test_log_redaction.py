"""No questionnaire token in the server's logs (the token is the participant's credential)."""

from __future__ import annotations

import io
import logging

from study_app.api.log_redaction import ACCESS_LOGGER, redacted
from study_app.app import create_app
from study_app.settings import Settings

TOKEN = "Zq3x-9_Jk0aB7cD1eF2gH3iJ4kL5mN6oP7qR8sT9uV0"


def test_the_apps_access_log_names_no_questionnaire_token(app_settings: Settings) -> None:
    create_app(app_settings)
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    access = logging.getLogger(ACCESS_LOGGER)
    access.addHandler(handler)
    level = access.level
    access.setLevel(logging.INFO)
    try:
        # exactly as uvicorn's protocols write a request's line
        for method, path in [
            ("GET", f"/q/{TOKEN}?lang=ja"),
            ("POST", f"/api/q/{TOKEN}/answers"),
            ("GET", f"/api/q/{TOKEN}"),
            ("GET", "/api/sessions/3/questionnaire"),
        ]:
            access.info('%s - "%s %s HTTP/%s" %d', "127.0.0.1:5123", method, path, "1.1", 200)
    finally:
        access.removeHandler(handler)
        access.setLevel(level)
    written = stream.getvalue()
    assert TOKEN not in written
    assert '"GET /q/[token]?lang=ja HTTP/1.1" 200' in written
    assert '"POST /api/q/[token]/answers HTTP/1.1"' in written
    assert '"GET /api/q/[token] HTTP/1.1"' in written
    assert '"GET /api/sessions/3/questionnaire HTTP/1.1"' in written  # no token: unchanged


def test_only_questionnaire_paths_are_rewritten() -> None:
    assert redacted(f"/api/q/{TOKEN}/submit") == "/api/q/[token]/submit"
    assert redacted(f"during POST /api/q/{TOKEN}/open: x") == "during POST /api/q/[token]/open: x"
    for path in (
        "/static/participant/questionnaire.js",
        "/api/sessions/12/questionnaire/qr.svg",
        "/participants/4",
        "/q",
    ):
        assert redacted(path) == path
