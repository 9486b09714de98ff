"""Pages say things in words: metric names with units, places of the map, favicon present."""

from __future__ import annotations

from typing import Any

import pytest

from study_app.api._render import metric_label


@pytest.mark.parametrize(
    ("name", "words"),
    [
        ("min_clearance_m", "minimum clearance (m)"),
        ("rotation_start_t_cross_s", "rotation start t_cross (s)"),
        ("robot_speed_at_crossing_mps", "robot speed at crossing (m/s)"),
        ("max_heading_deg", "maximum heading (degrees)"),
        ("condition_shown", "condition shown"),
    ],
)
def test_metric_labels(name: str, words: str) -> None:
    assert metric_label(name) == words


def test_the_favicon_is_served(fast_client: Any) -> None:
    icon = fast_client.get("/favicon.ico")
    assert icon.status_code == 200 and icon.headers["content-type"].startswith("image/svg")
