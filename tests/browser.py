"""What the real-browser tests share: Debian's Chromium, how to start it, where pictures go.

Screenshots go to ``artifacts/screenshots/`` (ignored by git) unless
``STUDY_APP_SCREENSHOT_DIR`` names another folder; ``STUDY_APP_SCREENSHOT_DIR=docs/screenshots``
refreshes the README's pictures.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from study_app.settings import PROJECT_DIR

CHROMIUM = "/usr/bin/chromium"
# As root Chromium needs --no-sandbox; the background-networking flags keep it from calling
# home on a machine whose network is closed.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
# The paper's items in published order (the page shows them shuffled).
WARMTH = ["feeling", "happy", "organic", "compassionate", "social", "emotional"]
LIKEABILITY = [
    "dislike_like",
    "unfriendly_friendly",
    "unkind_kind",
    "unpleasant_pleasant",
    "awful_nice",
]
ITEM_IDS = [f"warmth_{w}" for w in WARMTH] + [f"likeability_{w}" for w in LIKEABILITY]


def screenshot_dir() -> Path:
    folder = Path(
        os.environ.get("STUDY_APP_SCREENSHOT_DIR", PROJECT_DIR / "artifacts" / "screenshots")
    )
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def require_chromium() -> None:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium (CI installs it)")


def launch_chromium(playwright: Any) -> Any:
    """Debian's Chromium, headless, through Playwright (never a downloaded browser)."""
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)


def log_in(page: Any, base_url: str, *, password: str, username: str = "alice") -> None:
    """Log in through the dashboard's login form and wait for the overview."""
    page.goto(f"{base_url}/login")
    page.fill("input[name=username]", username)
    page.fill("input[name=password]", password)
    page.click("button[type=submit]")
    page.wait_for_url(f"{base_url}/")


def lab_database(folder: Path, *, admin: bool = False, analyst: str | None = None) -> str:
    """A SQLite database in ``folder`` built by the migrations, with the paper's study and the
    experimenter ``alice`` (an admin if ``admin``) and optionally an analyst; its URL."""
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.migrate import upgrade
    from study_app.protocol import load_protocol
    from study_app.services import accounts
    from study_app.services.studies import ensure_study
    from study_app.settings import DEFAULT_PROTOCOL_PATH
    from tests.dashboard.conftest import PASSWORD

    database_url = f"sqlite:///{folder / 'study.db'}"
    upgrade(database_url)
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        alice = accounts.create_user(
            db=db, username="alice", password=PASSWORD, role="experimenter"
        )
        alice.is_admin = admin
        if analyst:
            accounts.create_user(db=db, username=analyst, password=PASSWORD, role="analyst")
        db.commit()
    engine.dispose()
    return database_url
