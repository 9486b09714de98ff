"""The example protocols, checked and rehearsed end to end: the app, the simulated robot with
each session's overrides, the questionnaires and the design's ANOVA (a short rehearsal each)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from sqlmodel import Session, col, select

from study_app.db import make_engine
from study_app.design import Design, load_protocol
from study_app.models import Participant, RobotCommand, StudySession
from study_app.resources import protocols_dir

pytestmark = pytest.mark.slow

EXAMPLES = protocols_dir() / "examples"


def _cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "study_app.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


@pytest.mark.parametrize(
    ("name", "participants", "effects"),
    [
        # 3, not 2: one participant's flagged task (it happened once in CI) must still leave
        # two complete participants for the ANOVA
        ("speed_rotation.toml", 3, ["speed", "rotation", "speed:rotation"]),
        ("step_distance_between.toml", 4, ["step_distance", "rotation", "step_distance:rotation"]),
    ],
)
def test_example_is_checked_and_rehearsed(
    tmp_path: Path, name: str, participants: int, effects: list[str]
) -> None:
    path = EXAMPLES / name
    checked = _cli("protocol", "check", str(path), "--json")
    assert checked.returncode == 0, checked.stderr
    design = Design.from_protocol(load_protocol(path).protocol)
    out = tmp_path / "rehearsal"
    result = _cli(
        "rehearse", "--protocol", str(path), "-n", str(participants), "--seed", "2",
        "--out", str(out), "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    n_tasks = len(load_protocol(path).protocol.session.tasks)
    assert len(summary["completed"]) == participants
    assert summary["tasks_run"] == participants * len(design.conditions) * n_tasks
    assert summary["analysis"] is not None, (summary.get("analysis_skipped"), summary)
    for measure in ("warmth", "likeability"):
        analysis = summary["analysis"][measure]
        assert [e for e in effects if e in analysis] == effects
        assert all(analysis[e]["df1"] >= 1 for e in effects)
    assert (out / "report" / "report.md").exists()

    # What the robot was told: each session's label and its levels' overrides.
    engine = make_engine(summary["database"])
    with Session(engine) as db:
        for participant in db.exec(select(Participant)):
            assert set(participant.group_levels) == {f.id for f in design.factors} - {
                f.id for f in load_protocol(path).protocol.within_factors
            }
            sessions = db.exec(
                select(StudySession).where(StudySession.participant_id == participant.id)
            ).all()
            assert sorted(s.condition_label for s in sessions) == sorted(
                c.label for c in design.conditions
            )
            for session in sessions:
                configure = db.exec(
                    select(RobotCommand)
                    .where(RobotCommand.session_id == session.id, RobotCommand.kind == "configure")
                    .order_by(col(RobotCommand.id))
                ).first()
                assert configure is not None and configure.ok
                assert configure.payload["condition"]["overrides"] == design.overrides_for(
                    session.condition_levels
                )
    engine.dispose()
