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


def test_factors_are_data_not_names_the_code_knows() -> None:
    # Another id for a factor is just another factor: what it does is its robot table.
    text = PAPER_TEXT.replace('id = "slide"', 'id = "glide"', 1)
    renamed = parse_protocol(text.replace('effect = "slide"', 'effect = "glide"')).protocol
    assert [f.id for f in renamed.factors] == ["rotation", "glide"]
    assert renamed.factors[1].robot["off"] == {"planner.slide_enabled": False}
    # A level the robot table does not cover is refused, naming the level.
    third = PAPER_TEXT.replace(
        'levels = ["on", "off"]\nlevel_labels = { on = "keeps',
        'levels = ["on", "off", "half"]\nlevel_labels = { on = "keeps',
        1,
    )
    with pytest.raises(ProtocolError, match=r"factors.robot of 'slide' .* not for \['half'\]"):
        parse_protocol(third, source="bad.toml")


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
