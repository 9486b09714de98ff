"""The results pages: scores per session and the analysis report of the data so far."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from study_app.settings import Settings
from tests.dashboard.conftest import answer_questionnaire, enrol, login, run_tasks


@pytest.fixture
def light_robot_client(app_settings: Settings, users: None) -> Iterator[Any]:
    """``fast_client`` with the simulated robot on the light model of its perception
    (``perception.level = "model"``): the report's test runs 36 crossings, and on the LiDAR
    pipeline each took ~0.4 s of particle filter and ray casting to the model's ~0.07 s. What
    it checks is the report of the stored data, not how the robot saw the person; the LiDAR
    pipeline behind the app is run by the session tests (``test_sessions.py``)."""
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from study_app.robot.link.client import InProcessRobot
    from study_app.robot.params import PerceptionParams, RobotParams
    from study_app.robot.world import load_world

    robot = InProcessRobot(
        world=load_world("senft2020_store"),
        params=RobotParams(perception=PerceptionParams(level="model")),
        realtime=False,
        seed=0,
    )
    with TestClient(create_app(app_settings, robot_client=robot)) as test_client:
        yield test_client


def test_the_report_of_an_empty_study_says_so(fast_client: Any) -> None:
    login(fast_client, "bob")
    page = fast_client.get("/results/report")
    assert page.status_code == 200
    assert "Participants analysed" in page.text
    assert "not tested (no data)" in page.text


def test_blind_mode_keeps_the_report_and_the_exports_closed(fast_client: Any) -> None:
    login(fast_client, "alice", blind=True)
    page = fast_client.get("/results/report")
    assert "switch blind mode off" in page.text
    assert "rotation=on,slide=on" not in page.text
    assert fast_client.get("/api/exports.zip").status_code == 403


@pytest.mark.slow
def test_the_report_of_three_complete_participants(
    light_robot_client: Any, app_settings: Settings
) -> None:
    fast_client = light_robot_client
    headers = login(fast_client, "alice")
    for code in ("P01", "P02", "P03"):
        participant = enrol(fast_client, headers, code)
        for summary in participant["sessions"]:
            state = run_tasks(fast_client, headers, summary["id"])
            answer_questionnaire(
                app_settings.database_url, fast_client, state["questionnaire"]["url"]
            )
            fast_client.post(
                f"/api/sessions/{summary['id']}/finish", json={"note": "ok"}, headers=headers
            )
        done = fast_client.post(
            f"/api/participants/{participant['id']}/complete",
            json={"final_interview": "they differed"},
            headers=headers,
        )
        assert done.status_code == 200, done.text
    results = fast_client.get("/results")
    assert results.text.count("rotation=on,slide=on") >= 3
    from analysis.report_cache import REPORT_FRAGMENTS

    before = REPORT_FRAGMENTS.info()
    report = fast_client.get("/results/report")
    assert report.status_code == 200
    assert "No report yet" not in report.text, report.text[:2000]
    assert "Participants analysed: 3" in report.text
    # A second view of the same data is the cached report, not a new analysis.
    again = fast_client.get("/results/report")
    after = REPORT_FRAGMENTS.info()
    assert after.misses == before.misses + 1 and after.hits == before.hits + 1
    assert again.text.count("<svg") == report.text.count("<svg")
    # An exclusion changes the data: a new report, which says so.
    excluded = fast_client.post(
        f"/api/participants/{participant['id']}/exclude",
        json={"reason": "sensor problems"},
        headers=headers,
    )
    assert excluded.status_code == 200, excluded.text
    report = fast_client.get("/results/report")
    assert REPORT_FRAGMENTS.info().misses == after.misses + 1
    assert "Participants analysed: 2" in report.text
    assert "sensor problems" in report.text
    exports = fast_client.get("/api/exports.zip")
    assert exports.status_code == 200
    import io
    import zipfile

    names = zipfile.ZipFile(io.BytesIO(exports.content)).namelist()
    assert {"scores_long.csv", "scores_wide.sav", "codebook.md", "crossings.csv"} <= set(names)
    assert "data:image/svg+xml;base64," in report.text and "warmth" in report.text.lower()
