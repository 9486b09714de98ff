"""In Chromium: the pages work under their Content-Security-Policy, and a tablet shows the answer
the server kept when another device changed it.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.browser import ITEM_IDS
from tests.dashboard.conftest import PASSWORD, add_user
from tests.questionnaires.test_browser import _choose, _server_answers, server

__all__ = ["server"]  # the module-scoped uvicorn fixture of the questionnaire browser test

pytestmark = [pytest.mark.browser, pytest.mark.slow]

# Collects what Chromium reports as blocked by the CSP (and any script error).
WATCH_CSP = """
window.__violations = [];
document.addEventListener("securitypolicyviolation", function (e) {
  window.__violations.push(e.violatedDirective + " " + e.blockedURI);
});
"""


def _page(browser: Any) -> tuple[Any, Any, list[str]]:
    context = browser.new_context(viewport={"width": 768, "height": 1024}, locale="en-US")
    context.add_init_script(WATCH_CSP)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on(
        "console",
        lambda message: (
            errors.append(message.text) if "Content Security Policy" in message.text else None
        ),
    )
    return context, page, errors


def test_the_tablet_shows_the_answer_kept_after_another_device_changed_it(
    server: tuple[str, str, list[Any]], browser: Any
) -> None:
    base_url, _database_url, links = server
    token = links[2].token
    context, page, errors = _page(browser)
    page.goto(f"{base_url}/q/{token}?lang=en")
    first, second = ITEM_IDS[0], ITEM_IDS[1]
    _choose(page, first, 6)
    page.locator("#status.status-saved").wait_for(timeout=10_000)
    assert _server_answers(base_url, token)[first] == 6
    # a second tablet (another client id, its clock from zero) changes the answer to 2
    other = page.request.post(
        f"{base_url}/api/q/{token}/answers",
        data={"item_id": first, "value": 2, "elapsed_ms": 10, "client_id": "tablet-2",
              "client_seq": 1},
    )  # fmt: skip
    assert other.ok and other.json()["kept"] is True
    # this tablet answers the next item; the answer's sequence shows another device wrote
    _choose(page, second, 4)
    page.locator("#status.status-replaced").wait_for(timeout=10_000)
    assert "another device" in page.locator("#status").inner_text()
    assert page.locator(f'input[name="{first}"][value="2"]').is_checked()
    assert page.locator(f"#item-{first}.is-replaced").count() == 1
    assert _server_answers(base_url, token) == {first: 2, second: 4}
    assert page.evaluate("window.__violations") == []
    assert errors == []
    context.close()


def test_dashboard_pages_run_under_their_csp(
    server: tuple[str, str, list[Any]], browser: Any
) -> None:
    base_url, database_url, _links = server
    add_user(database_url, "carol", "experimenter")
    context, page, errors = _page(browser)
    page.goto(f"{base_url}/login")
    page.fill('input[name="username"]', "carol")
    page.fill('input[name="password"]', PASSWORD)
    page.click('button[type="submit"]')
    page.wait_for_url(f"{base_url}/")
    for path in ("/", "/participants", "/live", "/audit", "/observations", "/results"):
        page.goto(base_url + path)
        page.wait_for_load_state("networkidle")
        assert page.evaluate("window.__violations") == [], path
    # the status script ran and its WebSocket got the robot's status (connect-src 'self')
    page.goto(base_url + "/live")
    page.locator("#robot-badge.badge-ok").wait_for(timeout=15_000)
    assert page.evaluate("window.__violations") == []
    assert errors == []
    context.close()
