"""``study-app protocol check|schema``."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from study_app.cli.main import app
from study_app.settings import DEFAULT_PROTOCOL_PATH


def test_check_summarises_a_good_protocol() -> None:
    result = CliRunner().invoke(app, ["protocol", "check", str(DEFAULT_PROTOCOL_PATH), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert list(summary["conditions"]) == [
        "rotation=on,slide=on",
        "rotation=on,slide=off",
        "rotation=off,slide=on",
        "rotation=off,slide=off",
    ]
    assert summary["conditions"]["rotation=off,slide=on"] == {"rotation": "off", "slide": "on"}
    assert len(summary["orders"]) == 4
    assert [t["aisle"] for t in summary["tasks"]] == ["left", "right", "left"]
    assert summary["measures"] == ["warmth", "likeability"]
    assert len(summary["sha256"]) == 64


def test_check_names_every_problem_and_exits_2(tmp_path: Path) -> None:
    text = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(
        text.replace("scale_points = 7", "scale_points = 70").replace("target_n = 24", "n = 24"),
        encoding="utf-8",
    )
    result = CliRunner().invoke(app, ["protocol", "check", str(bad)])
    assert result.exit_code == 2
    assert "questionnaire.scale_points" in result.stderr
    assert "study.n: unknown key" in result.stderr
    assert "study.target_n: required key is missing" in result.stderr


def test_check_warns_when_the_orders_cannot_be_used_equally(tmp_path: Path) -> None:
    text = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")
    odd = tmp_path / "odd.toml"
    odd.write_text(text.replace("target_n = 24", "target_n = 23"), encoding="utf-8")
    result = CliRunner().invoke(app, ["protocol", "check", str(odd)])
    assert result.exit_code == 0
    assert "not a multiple of the 4 orders" in result.stderr


def test_schema_lists_the_robot_parameters_with_units() -> None:
    result = CliRunner().invoke(app, ["protocol", "schema"])
    assert result.exit_code == 0
    schema = json.loads(result.stdout)
    planner = schema["$defs"]["PlannerParams"]["properties"]
    assert planner["t_cross_threshold_s"]["default"] == 1.8
    assert "1.8 s" in planner["t_cross_threshold_s"]["description"]
    assert schema["additionalProperties"] is False


def test_check_shows_a_between_design_with_its_groups_and_overrides() -> None:
    from study_app.resources import protocols_dir

    path = protocols_dir() / "examples" / "step_distance_between.toml"
    result = CliRunner().invoke(app, ["protocol", "check", str(path), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert [(f["id"], f["kind"]) for f in summary["design"]] == [
        ("step_distance", "between"),
        ("rotation", "within"),
    ]
    assert summary["groups"] == [
        {
            "label": "step_distance=far",
            "levels": {"step_distance": "far"},
            "overrides": {"planner.step_start_distance_m": 4.0},
        },
        {
            "label": "step_distance=near",
            "levels": {"step_distance": "near"},
            "overrides": {"planner.step_start_distance_m": 2.5},
        },
    ]
    assert summary["condition_overrides"]["rotation=off"] == {"planner.rotation_enabled": False}
    assert summary["balanced_block"] == 4
    text = CliRunner().invoke(app, ["protocol", "check", str(path)])
    assert "groups     2 (one per participant)" in text.stdout


def test_check_names_a_bad_override_with_its_line_and_exits_2(tmp_path: Path) -> None:
    text = DEFAULT_PROTOCOL_PATH.read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text(
        text.replace('"planner.slide_enabled" = false', '"planner.slid_enabled" = false')
    )
    result = CliRunner().invoke(app, ["protocol", "check", str(bad)])
    assert result.exit_code == 2
    line = next(
        n for n, row in enumerate(bad.read_text().splitlines(), start=1) if "slid_enabled" in row
    )
    assert f"line {line}: factors[1].robot.off (slide=off): 'planner.slid_enabled'" in result.stderr
