"""End to end: a rehearsal drives the real app over HTTP with the simulated robot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.models import (
    AuditEvent,
    CrossingMetrics,
    InterviewNote,
    Participant,
    QuestionnaireResponse,
    RobotCommand,
    TelemetrySample,
)
from study_app.questionnaires.instruments import select_items
from study_app.rehearsal.runner import RehearsalConfig, StudyApi, rehearse
from study_app.rehearsal.server import serve_in_background
from study_app.services import accounts
from study_app.settings import Settings

pytestmark = pytest.mark.slow

ITEMS = [
    (item.id, item.subscale, item.reverse_keyed)
    for item in select_items(subscales=["warmth", "likeability"])
]


def test_rehearsal_with_sensor_faults_keeps_the_analysed_set_balanced(
    app_settings: Settings,
) -> None:
    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        accounts.create_user(db=db, username="rh", password="rehearse-pass-1", role="experimenter")
        db.commit()
    config = RehearsalConfig(participants=4, seed=5, sensor_fault_rate=0.3, max_enrolments=10)
    with (
        serve_in_background(app_settings) as base_url,
        httpx.Client(base_url=base_url, timeout=120) as client,
    ):
        api = StudyApi(client)
        api.login(username="rh", password="rehearse-pass-1")
        outcome = rehearse(api, config=config, items=ITEMS, scale_points=7)

    assert len(outcome.completed) == 4
    assert outcome.excluded, "seed 5 with 30% faults spoils at least one participant"
    with Session(engine) as db:
        people = db.exec(select(Participant).order_by(Participant.enrolment_index)).all()
        completed = [p for p in people if p.status == "completed"]
        excluded = [p for p in people if p.status == "excluded"]
        # Every exclusion is replaced by the next participant enrolled, with the same order:
        # the analysed set holds each Williams order exactly once.
        assert sorted(p.order_index for p in completed) == [0, 1, 2, 3]
        assert sorted(p.order_slot for p in completed) == [0, 1, 2, 3]
        for person in excluded:
            assert "lost track" in (person.exclusion_reason or "")
            replacement = next(
                p
                for p in people
                if p.enrolment_index > person.enrolment_index and p.order_slot == person.order_slot
            )
            assert replacement.condition_order == person.condition_order
        submitted = db.exec(
            select(QuestionnaireResponse).where(QuestionnaireResponse.status == "submitted")
        ).all()
        assert len(submitted) >= 4 * 4
        assert db.exec(select(TelemetrySample)).first() is not None
        assert len(db.exec(select(CrossingMetrics)).all()) == outcome.tasks_run
        acks = db.exec(select(RobotCommand).where(RobotCommand.kind == "configure")).all()
        assert acks and all(command.ok for command in acks)
        finals = db.exec(select(InterviewNote).where(InterviewNote.kind == "final")).all()
        assert len(finals) == 4
        actions = {event.action for event in db.exec(select(AuditEvent))}
        assert {"participant.enrol", "participant.exclude"} <= actions
    engine.dispose()


def test_rehearse_command_prints_the_analysis(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "study_app.cli.main",
            "rehearse",
            "-n",
            "2",
            "--seed",
            "3",
            "--out",
            str(tmp_path / "r"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert len(summary["completed"]) == 2
    assert summary["tasks_run"] == 2 * 4 * 3
    assert set(summary["analysis"]) == {"warmth", "likeability"}
    assert summary["analysis"]["warmth"]["rotation"]["df2"] == 1.0
    again = subprocess.run(
        [
            sys.executable,
            "-m",
            "study_app.cli.main",
            "rehearse",
            "-n",
            "2",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert again.returncode == 2
    assert "--fresh" in again.stderr


def test_a_one_participant_smoke_test_skips_the_analysis_with_a_reason(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "study_app.cli.main",
            "rehearse",
            "-n",
            "1",
            "--seed",
            "4",
            "--out",
            str(tmp_path / "r"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["analysis"] is None
    assert "fewer than two participants" in summary["analysis_skipped"]
    assert "analysis skipped" in result.stderr


def test_the_rehearsal_says_participants_done_and_time_left(capsys) -> None:  # type: ignore[no-untyped-def]
    """In a log (no terminal): one line per completed participant with the time left."""
    from study_app.cli.rehearse import Progress

    with Progress(3, 4) as progress:
        for participant in range(2):
            for position in range(1, 5):
                progress.session_done(f"R01-00{participant + 1}", position)
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("rehearsal: 1 of 3 participants done (R01-001), about ")
    assert lines[1].startswith("rehearsal: 2 of 3 participants done (R01-002), about ")
    assert all(line.endswith(" s left") for line in lines) and len(lines) == 2
    assert progress.left_s() >= 0


def test_the_rehearsals_help_states_a_measured_time() -> None:
    from typer.testing import CliRunner

    from study_app.cli.main import app

    text = CliRunner().invoke(app, ["rehearse", "--help"], terminal_width=200).output
    assert "24 participants took 78 s" in " ".join(text.split()) and "a minute" not in text
