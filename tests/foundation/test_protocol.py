"""Protocol files: the paper's loads; bad ones are refused with the key and the problem named."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from study_app.protocol import ProtocolError, load_protocol, parse_protocol
from study_app.settings import DEFAULT_PROTOCOL_PATH

PAPER_TEXT = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")


def test_paper_protocol_loads_with_its_hash() -> None:
    loaded = load_protocol(DEFAULT_PROTOCOL_PATH)
    protocol = loaded.protocol
    assert [f.id for f in protocol.factors] == ["rotation", "slide"]
    assert [t.aisle for t in protocol.session.tasks] == ["left", "right", "left"]
    assert protocol.questionnaire.scale_points == 7
    assert protocol.measures == ("warmth", "likeability")
    assert protocol.counterbalancing.scheme == "williams"
    assert protocol.robot.planner.t_cross_threshold_s == 1.8
    assert protocol.robot.planner.step_start_distance_m == 4.0
    assert [p.id for p in protocol.predictions] == ["P1", "P2", "P3", "P4"]
    assert loaded.sha256 == hashlib.sha256(PAPER_TEXT.encode()).hexdigest()


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("target_n = 24", "target_n = 24\ncolour = 'red'", r"study\.colour: unknown key"),
        ("target_n = 24", 'target_n = "many"', r"study\.target_n: .*integer"),
        (
            'aisle = "right"',
            'aisle = "middle"',
            r"session\.tasks\[1\]\.aisle: aisle 'middle' does "
            r"not exist in map 'senft2020_store' \(its aisles: left, right\)",
        ),
        ("scale_points = 7", "scale_points = 1", r"questionnaire\.scale_points: .*greater than"),
        ('subscales = ["warmth"]', 'subscales = ["warmness"]', r"has no subscale \['warmness'\]"),
        (
            "t_cross_threshold_s = 1.8",
            "t_cross_threshold_s = -1",
            r"robot\.planner\.t_cross_threshold_s: .*greater than 0",
        ),
        (
            "t_cross_threshold_s = 1.8",
            "t_cross_treshold_s = 1.8",
            r"robot\.planner\.t_cross_treshold_s: unknown key",
        ),
        ('effect = "slide"', 'effect = "speed"', r"effect 'speed' is not one of"),
        (
            'robot_waits_at = "top_of_right_aisle"',
            'robot_waits_at = "roof"',
            r"session\.tasks\[1\]\.robot_waits_at: place 'roof' does not exist",
        ),
    ],
)
def test_bad_protocol_names_key_and_problem(old: str, new: str, expected: str) -> None:
    assert old in PAPER_TEXT
    with pytest.raises(ProtocolError, match=expected):
        parse_protocol(PAPER_TEXT.replace(old, new, 1), source="bad.toml")


def test_missing_section_is_named() -> None:
    text = PAPER_TEXT.replace("[interviews]", "[interviews_]")
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="bad.toml")
    message = str(info.value)
    assert "interviews: required key is missing" in message
    assert "interviews_: unknown key" in message


def test_not_toml_is_refused() -> None:
    with pytest.raises(ProtocolError, match="not valid TOML"):
        parse_protocol("[study\nname=", source="broken.toml")


def test_unreadable_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ProtocolError, match="cannot read protocol file .*nope.toml"):
        load_protocol(tmp_path / "nope.toml")


def test_db_init_with_bad_protocol_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_TEXT.replace('aisle = "right"', 'aisle = "middle"'), encoding="utf-8")
    database = tmp_path / "study.db"
    result = subprocess.run(
        [sys.executable, "-m", "study_app.cli.main", "db", "init", "--protocol", str(bad)],
        capture_output=True,
        text=True,
        env={"STUDY_APP_DATABASE_URL": f"sqlite:///{database}", "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert result.returncode == 2, result.stderr
    assert "session.tasks[1].aisle" in result.stderr
    assert not database.exists()


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('id = "slide"', 'id = "speed"', r"factors must be the robot's switches"),
        (
            'levels = ["on", "off"]\nlevel_labels = { on = "keeps',
            'levels = ["on", "off", "half"]\nlevel_labels = { on = "keeps',
            r"factor 'slide' must have the levels 'on' and 'off'",
        ),
    ],
)
def test_factors_the_robot_cannot_show_are_refused(old: str, new: str, expected: str) -> None:
    assert old in PAPER_TEXT
    with pytest.raises(ProtocolError, match=expected):
        parse_protocol(PAPER_TEXT.replace(old, new, 1), source="bad.toml")


def test_a_running_study_survives_a_changed_bundled_protocol(tmp_path: Path) -> None:
    """A study made with an earlier version's bundled protocol keeps being served (with the
    text it stored) when nobody names a protocol; naming a changed text is still refused."""
    from sqlalchemy import create_engine, text

    database = tmp_path / "study.db"
    env = {"STUDY_APP_DATABASE_URL": f"sqlite:///{database}", "PATH": "/usr/bin:/bin"}

    def db_init(*extra: str) -> subprocess.CompletedProcess[str]:
        command = [sys.executable, "-m", "study_app.cli.main", "db", "init", *extra]
        return subprocess.run(command, capture_output=True, text=True, env=env, check=False)

    assert db_init().returncode == 0
    # as if an earlier release had shipped another text: the stored study no longer matches
    engine = create_engine(f"sqlite:///{database}")
    with engine.begin() as connection:
        connection.execute(
            text("UPDATE study SET protocol_text = protocol_text || :tail, protocol_sha256 = :h"),
            {"tail": "\n# v0", "h": "0" * 64},
        )
    engine.dispose()
    kept = db_init()
    assert kept.returncode == 0, kept.stderr
    assert "protocol 000000000000" in kept.stderr  # the stored study, not a new one
    named = db_init("--protocol", str(DEFAULT_PROTOCOL_PATH))
    assert named.returncode == 2 and "already exists with protocol" in named.stderr
